"""Checkpoint size and write time, and what checkpointing costs a long run.

Cases (one rank): the main job's frozen 1,000-floe cover after 200 s (bonds, a
few contacts), and the packed 16,000-floe field of benchmarks/step.py after a
few steps (many contacts, no bonds). For each: the checkpoint's size on disk and
the median time of `--repeat` writes (pdem.checkpoint.write_checkpoint, with
its flush, fsync and rename), per 1,000 floes; and the overhead of writing one
every 10 minutes of wall time (output.checkpoint_wall_interval = 600) as a
share of the run: write time / 600 s.

    .venv/bin/python benchmarks/checkpoint.py [--repeat 5]
"""

import argparse
import statistics
import tempfile
import time
from pathlib import Path

from fields import packed_floes

from pdem import cases, config
from pdem.bonds import freeze
from pdem.checkpoint import read_checkpoint
from pdem.forcing import flow_from_config
from pdem.simulation import Simulation


def shear_cover() -> Simulation:
    cfg = config.preset("shear")
    floes = cases.initial_floes(cfg)
    bonds = freeze(floes, cfg.bond.freeze_tolerance)
    sim = Simulation(floes, cfg, walls=cases.basin_walls(cfg),
                     wind=flow_from_config(cfg.wind, cfg.domain.size), bonds=bonds)
    sim.run(200.0, progress=False)
    return sim


def packed(n: int) -> Simulation:
    side = (n * 10e6) ** 0.5
    cfg = config.apply_overrides(config.preset("ridging"), [f"domain.size=[{side},{side}]",
                                                             "time.dt=1e-4"])
    sim = Simulation(packed_floes(n), cfg, walls=cases.basin_walls(cfg))
    for _ in range(3):
        sim.step()
    return sim


def measure(label: str, sim: Simulation, repeat: int) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        sim.enable_checkpoints(Path(tmp) / "run.h5", keep=1, signals=False)
        times = []
        for _ in range(repeat):
            t0 = time.perf_counter()
            path = sim.write_checkpoint()
            times.append(time.perf_counter() - t0)
        size = path.stat().st_size
        t0 = time.perf_counter()
        read_checkpoint(path)
        t_read = time.perf_counter() - t0
    n = sim.floes.n
    w = statistics.median(times)
    contacts = sim.mechanics.pairs.n + sim.mechanics.wall_pairs.n
    bonds = sim.bonds.table.n if sim.bonds is not None else 0
    print(f"{label}: {n} floes, {contacts} contacts, {bonds} intact bonds: "
          f"{size / 1e6:.2f} MB ({size / n * 1000 / 1e6:.3f} MB per 1,000 floes), write "
          f"{1e3 * w:.0f} ms ({1e3 * w / n * 1000:.1f} ms per 1,000 floes), read "
          f"{1e3 * t_read:.0f} ms; every 10 min of wall time: {100 * w / 600:.3f} % of the run")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeat", type=int, default=5)
    args = p.parse_args()
    measure("shear cover at 200 s", shear_cover(), args.repeat)
    measure("packed field", packed(16000), args.repeat)


if __name__ == "__main__":
    main()
