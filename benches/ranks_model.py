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
REBUILD_EVERY = 460  # steps per rebuild at 0.01 m/s (451 rebuilds in 207,295 steps)
SYNC_BYTES_PER_PARTICLE = 146.0  # 9 values per particle, 4 per contact, 2.3 contacts each
LAMMPS_OVER_ITZDEM = 15.0  # benches/peers, time per particle-step
# Assumed cluster.
CORES_PER_NODE = 128
THREADS_PER_RANK = 8
NODE_BANDWIDTH = 25e9  # B/s, InfiniBand
ALLTOALL_US_PER_RANK = 0.5  # an all-to-all over every rank, per rank
ALLTOALLS_PER_STEP = 2  # the cross slots; the halo with the breaks and the reduction
LAMMPS_EFFICIENCY = 0.8
LAMMPS_HALO_US = 20.0

SPECIMENS = [
    # name, particles, steps to stage V, steps between stress samples (a synchronisation each)
    ("full scale", 258_811, 207_296, 100),  # pipelines/paper-fast.toml
    ("fine", 21_034_366, round(207_296 * 9.1), 900),  # pipelines/paper-fine.toml
]
NODES = [1, 8, 64, 512]


def itzdem_ms(n, nodes, sample_every):
    ranks = nodes * CORES_PER_NODE // THREADS_PER_RANK
    cores = nodes * CORES_PER_NODE
    compute = NS_PER_PARTICLE_STEP * 1e-6 * n / (cores * THREAD_EFFICIENCY)
    collectives = ALLTOALLS_PER_STEP * ALLTOALL_US_PER_RANK * ranks * 1e-3
    # Every rank rebuilds the whole list on its own threads.
    rebuild_ms = REBUILD_MS_ONE_CORE * n / 258_811 / (THREADS_PER_RANK * THREAD_EFFICIENCY)
    rebuild = rebuild_ms / REBUILD_EVERY
    # Every rank of a node receives the whole state through the node's link, before each
    # rebuild and each stress sample.
    ranks_per_node = CORES_PER_NODE // THREADS_PER_RANK
    sync_ms = 1e3 * ranks_per_node * SYNC_BYTES_PER_PARTICLE * n / NODE_BANDWIDTH
    sync = sync_ms * (1.0 / REBUILD_EVERY + 1.0 / sample_every)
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
          " synchronisation) | itzdem to stage V | LAMMPS to stage V |")
    print("|---|---|---|---|---|")
    for name, n, steps, every in SPECIMENS:
        for k, nodes in enumerate(NODES):
            parts = itzdem_ms(n, nodes, every)
            total = sum(parts)
            detail = " / ".join(f"{p:.3g}" for p in parts)
            label = f"{name}, {n:,}" if k == 0 else ""
            print(f"| {label} | {nodes} | {total:.3g} ({detail}) | {span(total, steps)}"
                  f" | {span(lammps_ms(n, nodes), steps)} |")


if __name__ == "__main__":
    main()
