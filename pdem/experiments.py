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


def _same_case(cfg: Config, text: str, path) -> None:
    """A restart must continue the same case: only t_end, output and parallel may differ."""
    from pdem.checkpoint import CheckpointError
    from pdem.config import loads, to_dict

    mine, theirs = to_dict(cfg), to_dict(loads(text, f"{path}: config"))
    for d in (mine, theirs):
        d["time"].pop("t_end", None)
        d["time"].pop("output_interval", None)  # progress lines only
        d.pop("output", None)
        d.pop("parallel", None)
        d.pop("name", None)
    diff = [f"{sec}.{k}" for sec in mine if isinstance(mine[sec], dict)
            for k in mine[sec] if mine[sec][k] != theirs.get(sec, {}).get(k)]
    if diff:
        raise CheckpointError(f"{path}: written by a run with other parameters "
                              f"({', '.join(diff[:5])}); restart with the same config "
                              f"(only time.t_end, time.output_interval, output.* and "
                              f"parallel.* may change)", path=path)


def run(cfg: Config, *, output: Path | None = None, overwrite: bool = False,
        progress: bool = False, driver: str = "pdem", comm=None,
        on_record: Callable[[dict], None] | None = None,
        restart: str | Path | None = None) -> list[dict]:
    """Run the case that cfg describes (no forcing beyond what cfg sets) to time.t_end.

    Diagnostics are recorded every time.diagnostics_interval and returned (the same
    on every rank); with `output`, they and floe snapshots (every
    output.snapshot_interval) are written to that HDF5 file, and checkpoints beside
    it when output.checkpoint_interval or checkpoint_wall_interval is set. With a
    communicator of more than one rank the basin is decomposed
    (pdem.parallel.setup.decompose). on_record(record) is called with every
    diagnostics record (e.g. to log progress). restart: a checkpoint path, or
    "latest" (the newest checkpoint of `output`): the run continues from it,
    appending to `output`, with the same bits as an uninterrupted run.
    """
    from pdem.forcing import flow_from_config

    ckpt = None
    if restart is not None:
        from pdem.checkpoint import latest_checkpoint, read_checkpoint

        if output is None:
            raise ValueError("restart needs the run's output file")
        path = latest_checkpoint(output) if str(restart) == "latest" else Path(restart)
        ckpt = read_checkpoint(path)
        _same_case(cfg, ckpt.config_text, path)
        floes = ckpt.floes
        bonds = ckpt.network()
    else:
        floes = cases.initial_floes(cfg)
        b = cfg.bond
        bonds = (freeze(floes, b.freeze_tolerance, b.weibull_modulus, cfg.domain.seed)
                 if b.enabled else None)
    n_floes = floes.n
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
        if ckpt is not None:
            sim.restore(ckpt)
        sim.run(progress=progress)
        return records
    o = cfg.output  # checkpoints on the intervals set, and always on SIGTERM/SIGINT
    sim.enable_checkpoints(output, interval=o.checkpoint_interval,
                           wall_interval=o.checkpoint_wall_interval, keep=o.checkpoint_keep,
                           steps=o.checkpoint_steps)
    attrs = {"config": dump(cfg), "pdem_version": __version__, "driver": driver}
    with OutputFile(output, n_floes=n_floes, comm=comm, overwrite=overwrite, attrs=attrs,
                    resume_at=None if ckpt is None else ckpt.time) as out:
        if ckpt is not None:
            records.extend(_records(out))
        sim.add_output(out, snapshots=TimeInterval(cfg.output.snapshot_interval),
                       diagnostics=every, keep=records, static=ckpt is None)
        sim.add_callback(report, every)
        if ckpt is not None:
            sim.restore(ckpt)
        sim.run(progress=progress)
    return records


def _records(out: OutputFile) -> list[dict]:
    """The diagnostics rows already in a resumed output file, as records."""
    g = out._h5["diagnostics"]
    if "time" not in g:
        return []
    cols = {k: g[k][...] for k in g}
    n = len(cols["time"])
    return [{k: (int(v[i]) if v.dtype.kind == "i" else float(v[i])) for k, v in cols.items()}
            for i in range(n)]
