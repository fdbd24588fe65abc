"""Read itzdem run logs (MCAP with protobuf messages) into pandas and numpy.

    import itzdem
    run = itzdem.open("out/tiny")          # a run folder, or a run.mcap file
    run.stress, run.cracks                 # DataFrames, SI units in the column names
    run.particles, run.bonds, run.aggregates
    run.particle_frame(step=run.particle_steps[-1])   # dict of numpy arrays, one chunk read
"""
from .run import CLASS_NAMES, Run, open, segment_paths

__all__ = ["CLASS_NAMES", "Run", "open", "segment_paths"]
__version__ = "0.1.0"
