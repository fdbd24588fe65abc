#!/usr/bin/env python3
"""The performance model of one run over many ranks (docs/performance.md, "A performance
model past this machine"): projected ms per step and wall time to stage V on 1, 8, 64 and 512
nodes, for itzdem as src/engine/split.rs splits a run today and for LAMMPS.

    python3 benches/ranks_model.py

Measured inputs (machine B, docs/performance.md) and assumed ones (the cluster) are the
constants below; change them to project another machine. Standard library only.
"""

# Measured on machine B.
NS_PER_PARTICLE_STEP = 41.0  # one thread, full-scale bench
THREAD_EFFICIENCY = 0.86  # 10.61 ms on one thread against 6.2 ms on two
REBUILD_MS_ONE_CORE = 80.0  # a full-scale neighbour rebuild on one core
# Measured on machine C: the share of a rebuild every rank still does for the whole specimen
# or beyond its own chunks (binning the particles within reach, platen contacts, the runs and
# slots' index over every particle, the rebuild references), its exchanges left out (they are
# the bytes below); the contact search and merge of its own chunks, the rest, divides by the
# ranks. Median of three rounds, 0.060-0.084.
REBUILD_SERIAL = 0.076
REBUILD_EVERY = 460  # steps per rebuild at 0.01 m/s (451 rebuilds in 207,295 steps)
# What every rank receives at a rebuild: every chunk's contact count and cross-slot count (an
# f64 each per chunk of 2,048 particles), every rank's (destination, count) of the cross slots
# it sends (assumed: 8 destinations, a rank's neighbours), and the positions (16 bytes each) of
# the chunks of 2,048 particles within reach of its own or of a platen. Measured at full
# scale: 18 of the 127 chunks are near a platen (their count grows as sqrt(n), with the
# platens' length in particles), and a rank of 2 or 4 read 15-32 chunks in all. Assumed: the
# chunks around a rank's own patch, 4 sqrt(own chunks) + 4. The slots and the chunks that
# change hands go to neighbours only, about a halo's bytes, left out. At a log frame every
# rank receives every particle's state (11 values) and rank 0 alone each contact's bond and
# its three forces (4 values), so rank 0's node link carries the most.
COUNT_BYTES_PER_CHUNK = 2 * 8.0
SLOT_COUNT_BYTES_PER_RANK = 8 * 2 * 8.0
PARTICLE_CHUNK = 2048
PLATEN_CHUNKS_FULL_SCALE = 18
FRAME_PARTICLE_BYTES = 88.0
FRAME_CONTACT_BYTES = 32.0
LAMMPS_OVER_ITZDEM = 15.0  # benches/peers, time per particle-step
# Assumed cluster.
CORES_PER_NODE = 128
THREADS_PER_RANK = 8
NODE_BANDWIDTH = 25e9  # B/s, InfiniBand
ALLTOALL_US_PER_RANK = 0.5  # a gather of the stress sample's partials, per rank
P2P_US = 2.0  # one exchange with the neighbouring ranks, its messages in flight together
P2P_PER_STEP = 2  # the cross slots; the halo
COLLECTIVE_US_PER_STAGE = 1.0  # a gather or reduction of a few values, log2(ranks) stages
# The gather of the platen particles and the reduction every step, and on the steps with a
# break (at most 10,372 cracks in 207,295 steps) the two of the breaks' gather.
COLLECTIVES_PER_STEP = 2 + 2 * 0.05
# Measured: 25,584 bytes over 333 particles, which counts rank 0's platen particles too (the
# model adds them again below).
HALO_BYTES_PER_BOUNDARY_PARTICLE = 77.0
SHARED_BYTES_PER_PARTICLE = 40.0  # x, y, vx, vy, omega of each platen particle, gathered
LAMMPS_EFFICIENCY = 0.8
LAMMPS_HALO_US = 20.0

CONTACTS_PER_PARTICLE = 2.3
SPECIMENS = [
    # name, particles, steps to stage V, steps between stress samples, between particle
    # frames, platen particles (555 at full scale; nine times as many at a nine times smaller
    # diameter)
    ("full scale", 258_811, 207_296, 100, 4_000, 555),  # pipelines/paper-fast.toml
    ("fine", 21_034_366, round(207_296 * 9.1), 900, 200_000, 9 * 555),  # paper-fine.toml
]
NODES = [1, 8, 64, 512]


def sample_values(n):
    """Values every rank receives in a stress sample's two gathers: for each of its three sums
    (the kinetic energy and the forces over the particles, the forces over the contacts) a
    partial sum and a count per chunk of 2,048 particles (a rank holds whole chunks)."""
    return 3 * 2 * n / PARTICLE_CHUNK


def itzdem_ms(n, nodes, sample_every, frame_every, platen):
    ranks = nodes * CORES_PER_NODE // THREADS_PER_RANK
    ranks_per_node = CORES_PER_NODE // THREADS_PER_RANK
    cores = nodes * CORES_PER_NODE
    compute = NS_PER_PARTICLE_STEP * 1e-6 * n / (cores * THREAD_EFFICIENCY)
    # Point-to-point exchanges with the neighbours (none on one rank), and the collectives.
    # A rank's particles along the space-filling curve form a compact patch with about
    # 4 sqrt(n / ranks) particles on its boundary; every rank of a node receives its halo and
    # all the shared particles through the node's link.
    stages = (ranks - 1).bit_length()
    split = ranks > 1
    latency = (P2P_PER_STEP * P2P_US * split
               + COLLECTIVES_PER_STEP * stages * COLLECTIVE_US_PER_STAGE)
    boundary = 4 * (n / ranks) ** 0.5 if split else 0.0
    halo = (HALO_BYTES_PER_BOUNDARY_PARTICLE * boundary
            + SHARED_BYTES_PER_PARTICLE * platen * split)
    collectives = latency * 1e-3 + 1e3 * ranks_per_node * halo / NODE_BANDWIDTH
    # Every rank finds its own chunks' contacts and does the rest of the rebuild for all.
    share = REBUILD_SERIAL + (1.0 - REBUILD_SERIAL) / ranks
    rebuild_ms = (REBUILD_MS_ONE_CORE * share * n / 258_811
                  / (THREADS_PER_RANK * THREAD_EFFICIENCY))
    rebuild = rebuild_ms / REBUILD_EVERY
    # Every rank of a node receives every chunk's counts, the ranks' slot counts and the
    # positions within reach through the node's link at each rebuild, and every particle's
    # state before each log frame (rank 0 every contact's bond forces too); a stress sample
    # gathers its sums' partials (two more collectives, one per call).
    link_ms = 1e3 * ranks_per_node * n / NODE_BANDWIDTH
    chunks = n / PARTICLE_CHUNK
    own = chunks / ranks
    read = (min(chunks - own, PLATEN_CHUNKS_FULL_SCALE * (n / 258_811) ** 0.5
                + 4 * own ** 0.5 + 4) if split else 0.0)
    # and every chunk's box (5 values).
    rebuild_bytes = ((COUNT_BYTES_PER_CHUNK + 40.0) / PARTICLE_CHUNK
                     + SLOT_COUNT_BYTES_PER_RANK * ranks / n) * split \
        + 16.0 * read * PARTICLE_CHUNK / n
    sample_ms = 1e3 * ranks_per_node * 8 * sample_values(n) / NODE_BANDWIDTH
    sample_ms += 2 * ALLTOALL_US_PER_RANK * ranks * 1e-3
    frame_ms = 1e3 * n * (ranks_per_node * FRAME_PARTICLE_BYTES
                          + CONTACTS_PER_PARTICLE * FRAME_CONTACT_BYTES) / NODE_BANDWIDTH
    sync = (link_ms * rebuild_bytes / REBUILD_EVERY + frame_ms / frame_every
            + sample_ms / sample_every)
    return compute, collectives, rebuild, sync


def lammps_ms(n, nodes):
    cores = nodes * CORES_PER_NODE
    per = LAMMPS_OVER_ITZDEM * NS_PER_PARTICLE_STEP * 1e-6 * n / (cores * LAMMPS_EFFICIENCY)
    return per + LAMMPS_HALO_US * 1e-3


def span(ms, steps):
    s = ms * 1e-3 * steps
    return f"{s / 3600:.1f} h" if s >= 3600 else f"{s / 60:.1f} min"


def main():
    print("| specimen | nodes | itzdem ms per step (compute / collectives / rebuild /"
          " synchronisation and samples) | itzdem to stage V | LAMMPS to stage V |")
    print("|---|---|---|---|---|")
    for name, n, steps, every, frames, platen in SPECIMENS:
        for k, nodes in enumerate(NODES):
            parts = itzdem_ms(n, nodes, every, frames, platen)
            total = sum(parts)
            detail = " / ".join(f"{p:.3g}" for p in parts)
            label = f"{name}, {n:,}" if k == 0 else ""
            print(f"| {label} | {nodes} | {total:.3g} ({detail}) | {span(total, steps)}"
                  f" | {span(lammps_ms(n, nodes), steps)} |")


if __name__ == "__main__":
    main()
