"""The paper's experiments as functions: build the case, run it, return its diagnostics.

Drivers (drivers/*.py) add the command line, output files and figures; tests
call these functions directly.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from pdem import __version__, cases
from pdem.bonds import freeze
from pdem.config import Config, dump
from pdem.output import OutputFile
from pdem.simulation import Simulation, TimeInterval


def run(cfg: Config, *, output: Path | None = None, overwrite: bool = False,
        progress: bool = False, driver: str = "pdem", comm=None,
        on_record: Callable[[dict], None] | None = None) -> list[dict]:
    """Run the case that cfg describes (no forcing beyond what cfg sets) to time.t_end.

    Diagnostics are recorded every time.diagnostics_interval and returned (the same
    on every rank); with `output`, they and floe snapshots (every
    output.snapshot_interval) are written to that HDF5 file. With a communicator of
    more than one rank the basin is decomposed (pdem.parallel.setup.decompose).
    on_record(record) is called with every diagnostics record (e.g. to log progress).
    """
    from pdem.forcing import flow_from_config

    floes = cases.initial_floes(cfg)
    n_floes = floes.n
    b = cfg.bond
    bonds = (freeze(floes, b.freeze_tolerance, b.weibull_modulus, cfg.domain.seed)
             if b.enabled else None)
    exchange = None
    if comm is not None:
        from pdem.parallel.setup import check_launch

        check_launch(comm)
    if comm is not None and comm.Get_size() > 1:
        from pdem.parallel.setup import decompose

        floes, exchange = decompose(floes, cfg, comm)
    sim = Simulation(floes, cfg, walls=cases.basin_walls(cfg),
                     wind=flow_from_config(cfg.wind, cfg.domain.size, cfg.geo, "wind"),
                     current=flow_from_config(cfg.current, cfg.domain.size, cfg.geo, "current"),
                     comm=comm,
                     exchange=exchange, bonds=bonds)
    records: list[dict] = []
    every = TimeInterval(cfg.time.diagnostics_interval)

    def report(_sim: Simulation) -> None:  # after the record of the same moment
        if on_record is not None and records:
            on_record(records[-1])

    if output is None:
        sim.add_callback(lambda s: records.append(s.diagnostics()), every)
        sim.add_callback(report, every)
        sim.run(progress=progress)
        return records
    attrs = {"config": dump(cfg), "pdem_version": __version__, "driver": driver}
    with OutputFile(output, n_floes=n_floes, comm=comm, overwrite=overwrite, attrs=attrs) as out:
        sim.add_output(out, snapshots=TimeInterval(cfg.output.snapshot_interval),
                       diagnostics=every, keep=records)
        sim.add_callback(report, every)
        sim.run(progress=progress)
    return records
