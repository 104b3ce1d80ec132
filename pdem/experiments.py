"""The paper's experiments as functions: build the case, run it, return its diagnostics.

Drivers (drivers/*.py) add the command line, output files and figures; tests
call these functions directly.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from pdem import __version__, cases, log
from pdem.bonds import freeze
from pdem.config import Config, dump
from pdem.output import OutputFile, diagnostics_records
from pdem.periodic import periods, wrap_floes
from pdem.simulation import Simulation, TimeInterval
from pdem.stiffness import describe as describe_stiffness

_log = log.get(__name__)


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
        restart: str | Path | None = None, land=None) -> list[dict]:
    """Run the case that cfg describes (no forcing beyond what cfg sets) to time.t_end.

    Diagnostics are recorded every time.diagnostics_interval and returned (the same
    on every rank); with `output`, they and floe snapshots (every
    output.snapshot_interval) are written to that HDF5 file, and checkpoints beside
    it when output.checkpoint_interval or checkpoint_wall_interval is set. With a
    communicator of more than one rank the basin is decomposed
    (pdem.parallel.setup.decompose), and a plain Voronoi field is built rank by rank
    (pdem.cases.builds_in_parts, parallel.field_parts; decompose_parts): the same
    floes and the same bits. on_record(record) is called with every
    diagnostics record (e.g. to log progress). restart: a checkpoint path, or
    "latest" (the newest checkpoint of the run that wrote `output`): the run
    continues from it, appending to `output`, with the same bits as an
    uninterrupted run. land: immovable land (pdem.land.Land, the same on every rank);
    a restart without it takes the checkpoint's land, and one with other land than the
    checkpoint's is refused.

    Before anything is built the run checks its memory need (pdem.memory), that h5py
    can write the output on the ranks of comm (pdem.installs.check_parallel_h5py) and,
    with an output, takes the output's lock and decides which run the files beside it
    belong to (pdem.runfiles, claim_output); every refusal is raised on every rank
    alike. A stop signal that arrived before the first step ends the run with
    RunInterrupted (pdem.stop).
    """
    from pdem import stop
    from pdem.forcing import flow_from_config
    from pdem.memory import check as check_memory
    from pdem.simulation import check_one_process

    check_one_process(comm, "pdem.experiments.run")
    check_memory(cfg, comm)
    if output is not None and comm is not None:
        from pdem.installs import check_parallel_h5py

        check_parallel_h5py(comm.Get_size(), output)
    stop.raise_if_pending(comm, "before the run was set up")
    from pdem import jit

    jit.notice()
    lock, run_id, ckpt_path = None, "", None
    if output is not None:
        lock, run_id, ckpt_path = claim_output(output, cfg, overwrite=overwrite,
                                               restart=restart, comm=comm)
    elif restart is not None:
        raise ValueError("restart needs the run's output file")
    try:
        return _run(cfg, output, overwrite, progress, driver, comm, on_record, run_id,
                    ckpt_path, flow_from_config, land)
    finally:
        if lock is not None:
            lock.release()


def claim_output(output: Path, cfg: Config, *, overwrite: bool, restart, comm=None):
    """Take `output`'s lock and decide, on rank 0 for all ranks, whose files are beside
    it: returns (lock or None, run id, checkpoint path or None), or raises the same
    error on every rank (OutputBusyError, OutputPathError, CheckpointError,
    FileExistsError) before anything is opened, truncated or deleted.

    A fresh run draws a new run id. It refuses (without --overwrite) an output that
    exists, an interrupted run's ``.partial``, checkpoints of another run and, with
    grid.enabled, the run-time grid file or its ``.partial`` (pdem.gridsource). A
    restart continues the run the output belongs to: its checkpoint must carry the
    output's run id, lie at or before time.t_end, and the restart must not shorten a
    finished output."""
    from pdem.runfiles import OutputLock, new_run_id

    rank0 = comm is None or comm.Get_rank() == 0
    lock, result = None, None
    if rank0:
        try:
            lock = OutputLock(output)
            run_id = "" if restart is not None else new_run_id()
            lock.acquire(run_id, "restart" if restart is not None else "write")
            if restart is not None:
                run_id, path = _claim_restart(Path(output), cfg, restart)
            else:
                _claim_fresh(Path(output), overwrite)
                if cfg.grid.enabled:  # the grid file beside it, before anything is made
                    from pdem.gridsource import check_fresh, grid_path

                    check_fresh(grid_path(cfg, output), overwrite)
                path = None
            result = (None, run_id, path)
        except Exception as e:  # every rank raises it below
            if lock is not None:
                lock.release()
                lock = None
            result = (e, None, None)
    if comm is not None and comm.Get_size() > 1:
        result = comm.bcast(result, root=0)
    error, run_id, path = result
    if error is not None:
        raise error
    return lock, run_id, path


def _claim_fresh(output: Path, overwrite: bool) -> None:
    from pdem.checkpoint import _checkpoints

    if overwrite:
        return
    if output.exists():
        raise FileExistsError(f"{output} exists; pass --overwrite to replace it")
    partial = output.with_name(output.name + ".partial")
    if partial.exists():
        raise FileExistsError(
            f"{partial} holds the output of an interrupted run: continue it with "
            f"--restart latest, or pass --overwrite to start afresh")
    old = _checkpoints(output)
    if old:
        raise FileExistsError(
            f"{len(old)} checkpoint(s) of an earlier run lie beside {output} (newest "
            f"{old[-1].name}): pass --overwrite to start afresh (they are deleted once "
            f"this run's output is complete)")


def _claim_restart(output: Path, cfg: Config, restart) -> tuple[str, Path]:
    from pdem.checkpoint import CheckpointError, latest_checkpoint
    from pdem.runfiles import output_end_time, output_run_id, run_id_of

    path = latest_checkpoint(output) if str(restart) == "latest" else Path(restart)
    if not path.is_file():
        raise CheckpointError(f"{path}: no such checkpoint", path=path)
    import h5py

    try:
        with h5py.File(path, "r", locking=False) as h:
            t_ckpt = float(h.attrs.get("time", np.nan))
            written_for = str(h.attrs.get("output", ""))
    except OSError as e:
        raise CheckpointError(f"{path}: not a readable HDF5 file ({e})", path=path) from e
    ckpt_id = run_id_of(path) or ""
    out_id, where = output_run_id(output)
    if where is None:
        hint = (f" (it was written by the run of {written_for}: restart with --output "
                f"{written_for})" if written_for and Path(written_for) != output else "")
        raise CheckpointError(f"restart: {output} has no output to continue: neither it nor "
                              f"{output.name}.partial exists{hint}", path=path)
    if out_id and ckpt_id != out_id:
        hint = f" ({written_for})" if written_for and Path(written_for) != output else ""
        raise CheckpointError(
            f"{path} was written by another run{hint} than the one that wrote {where}: "
            f"continue {output} with --restart latest, or start afresh with --overwrite",
            path=path)
    t_end = float(cfg.time.t_end)
    if t_end < t_ckpt * (1 - 1e-12):
        raise CheckpointError(f"restart: time.t_end = {t_end:g} s is before the time of the "
                              f"checkpoint {path} ({t_ckpt:g} s): pass a later --t-end",
                              path=path)
    if where == output and output_end_time(output) > t_end * (1 + 1e-12):
        raise CheckpointError(
            f"restart: {output} is complete to t = {output_end_time(output):g} s; continuing "
            f"from {path.name} to time.t_end = {t_end:g} s would shorten it: pass "
            f"--t-end {output_end_time(output):g} or later", path=path)
    return ckpt_id or out_id or "", path


def _run(cfg, output, overwrite, progress, driver, comm, on_record, run_id, ckpt_path,
         flow_from_config, land=None) -> list[dict]:
    ckpt = None
    part_of = 0  # > 0: this rank built its part of a field of that many floes
    if ckpt_path is not None:
        from pdem.checkpoint import read_checkpoint

        ckpt = read_checkpoint(ckpt_path)
        _same_case(cfg, ckpt.config_text, ckpt_path)
        floes = ckpt.floes
        bonds = ckpt.network()
        land = ckpt.land if land is None else land
        from pdem.simulation import check_land

        check_land(ckpt, land)  # before the output is reopened
    elif (comm is not None and comm.Get_size() > 1
          and cases.builds_in_parts(cfg, land)):  # each rank its part (same bits)
        floes = cases.initial_part(cfg, comm.Get_rank(), comm.Get_size())
        wrap_floes(floes, periods(cfg))  # domain.periodic: centroids in [0, L)
        bonds = None
        part_of = int(cfg.domain.n_floes)
    else:
        polygons = []
        if land is None and cfg.land.path:
            land, polygons, _ = cases.land_from_config(cfg)
        # a seeded field (domain.concentration) fills the ocean only; any other field
        # must already lie clear of the land
        seeded = cfg.domain.concentration is not None and cfg.domain.layout == "voronoi"
        # every rank builds the whole field; a seeded one shares its work near land
        floes = cases.initial_floes(cfg, land=polygons if seeded else None, comm=comm)
        wrap_floes(floes, periods(cfg))  # domain.periodic: centroids in [0, L)
        if cfg.land.initial_floes == "clip" and polygons:
            floes, clipped = cases.clip_to_ocean(floes, polygons, cfg.land.path)
            if clipped["clipped"] and (comm is None or comm.Get_rank() == 0):
                _log.info(f"{cfg.land.path}: land cut out of {clipped['clipped']} initial "
                          f"floes ({clipped['removed']} removed whole, "
                          f"{clipped['area_removed'] / 1e6:.4g} km^2 of ice; "
                          f"land.initial_floes = clip)")
        cases.check_clear_of_land(floes, polygons, cfg.land.path)
        b = cfg.bond
        if cfg.grains.enabled:  # breakable floes: every floe a cluster of bonded grains
            floes, bonds = _grains(cfg, floes)
        else:
            bonds = (freeze(floes, b.freeze_tolerance, b.weibull_modulus, cfg.domain.seed,
                            periods(cfg)) if b.enabled else None)
    # the whole field's floes (a part's field too), the removed ones too (thermo)
    n_floes = ckpt.n_floes if ckpt is not None else (part_of or floes.n)
    exchange = None
    if comm is not None:
        from pdem.parallel.setup import check_launch

        check_launch(comm)
    if part_of:
        from pdem.parallel.setup import decompose_parts

        floes, exchange = decompose_parts(floes, cfg, comm, part_of)
    elif comm is not None and comm.Get_size() > 1:
        from pdem.parallel.setup import decompose

        floes, exchange = decompose(floes, cfg, comm)
    sim = Simulation(floes, cfg, walls=cases.basin_walls(cfg),
                     wind=flow_from_config(cfg.wind, cfg.domain.size, cfg.geo, "wind"),
                     current=flow_from_config(cfg.current, cfg.domain.size, cfg.geo, "current"),
                     comm=comm,
                     exchange=exchange, bonds=bonds, land=land)
    records: list[dict] = []
    every = TimeInterval(cfg.time.diagnostics_interval)

    def report(_sim: Simulation) -> None:  # after the record of the same moment
        if on_record is not None and records:
            on_record(records[-1])

    if output is None:
        sim.add_callback(lambda s: records.append(s.diagnostics()), every)
        sim.add_callback(report, every)
        with _attach_grid(sim, cfg, None, overwrite, ckpt):
            if ckpt is not None:
                sim.restore(ckpt)
            sim.run(progress=progress)
        return records
    o = cfg.output  # checkpoints on the intervals set, and always on SIGTERM/SIGINT
    sim.enable_checkpoints(output, interval=o.checkpoint_interval,
                           wall_interval=o.checkpoint_wall_interval, keep=o.checkpoint_keep,
                           steps=o.checkpoint_steps, run_id=run_id,
                           resumed_from=None if ckpt is None else ckpt.path)
    attrs = {"config": dump(cfg), "pdem_version": __version__, "driver": driver,
             "run_id": run_id}
    soft = describe_stiffness(cfg)
    if soft:  # contact.allowed_overlap: the values the field stiffness rule derived
        attrs["stiffness"] = soft
    plane = None
    if cfg.output.lonlat:  # where the model plane lies (lon/lat, CF grid mapping)
        from pdem.geo import ModelPlane

        plane = ModelPlane.from_config(cfg.geo)
    with OutputFile(output, n_floes=n_floes, comm=comm, overwrite=overwrite, attrs=attrs,
                    resume_at=None if ckpt is None else ckpt.time,
                    start_date=cfg.geo.start_date, plane=plane) as out:
        if ckpt is not None:
            records.extend(diagnostics_records(out._h5["diagnostics"]))
        sim.add_output(out, snapshots=TimeInterval(cfg.output.snapshot_interval),
                       diagnostics=every, keep=records, static=ckpt is None)
        sim.add_callback(report, every)
        with _attach_grid(sim, cfg, output, overwrite, ckpt):
            if ckpt is not None:
                sim.restore(ckpt)
            sim.run(progress=progress)
    if comm is None or comm.Get_rank() == 0:  # the replaced output's checkpoints go now
        from pdem.checkpoint import foreign_checkpoints

        for old in foreign_checkpoints(output, run_id) if run_id else []:
            old.unlink(missing_ok=True)
    return records


def _grains(cfg: Config, floes):
    """grains.enabled: the floes cut into bonded grains (pdem.grains; docs/lifecycle.md),
    centroids wrapped along periodic axes, and their bonds."""
    from pdem.grains import grain_bonds, grain_floes

    g = cfg.grains
    source = cfg.domain.floe_file if cfg.domain.layout == "file" else \
        f"domain.layout = {cfg.domain.layout!r}"
    grains = grain_floes(floes, g.grain_size, seed=g.seed, jitter=g.jitter,
                         max_grains=g.max_grains, source=f"grains of {source}")
    wrap_floes(grains, periods(cfg))
    return grains, grain_bonds(grains, cfg)


def _attach_grid(sim: Simulation, cfg: Config, output, overwrite: bool, ckpt):
    """With grid.enabled, grid the floes while the run goes (pdem.gridsource.attach):
    a context manager to run the simulation in, that renames the grid file's
    ``.partial`` when the run ends and keeps it when the run stops on an exception
    (as the output file does); without it, one that does nothing."""
    if not cfg.grid.enabled:
        from contextlib import nullcontext

        return nullcontext()
    from pdem.gridsource import attach

    return attach(sim, cfg, output, overwrite=overwrite,
                  resume_at=None if ckpt is None else ckpt.time)
