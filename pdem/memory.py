"""How much memory a run will need, and a refusal before it takes more than a node has.

On several ranks a plain Voronoi field (pdem.cases.builds_in_parts: no land, bonds
or grains) is built in parts: each rank tessellates its x slab and margins
(pdem.cases.initial_part), about n / P floes and a band, and holds 40 bytes a floe of
the whole field (the seed points, then the gathered centroids). Any other field is
built whole on every rank (pdem.cases.initial_floes and pdem.bonds.freeze in
pdem.experiments.run), which only then keeps its own part
(pdem.parallel.setup.decompose), so the set-up peak of every rank grows with
the whole ``domain.n_floes``; after it a rank lives on its owned floes and
their ghosts (n_floes / ranks plus a halo), plus the bond network, which every
rank keeps whole. :func:`estimate` puts numbers on both, :func:`check` compares
the set-up peak of all the ranks of a node with what the node can give
(:func:`available_bytes`, or ``parallel.memory_limit``) and raises
:class:`MemoryLimitError` on every rank alike, before anything is allocated,
when it does not fit (unless ``parallel.memory_check = false``).

The coefficients were measured with ``benchmarks/memory.py`` (a fresh process
per row, an empty Numba cache so that the kernel compiler's memory counts; the
preset's 100 km basin with ``domain.n_floes`` = n; shear with its frozen bonds,
~3 per floe, ridging without; MiB from /proc/self/status), last on 2026-12-21 at
29714b1 (after issue 18's memory work; the 2-rank rows build the whole field, as
the benchmark does, while the estimate for ridging assumes the part-wise set-up):

=======  =======  ======  ======  ======  ======  =====  ============
preset    floes    base   set-up   peak    live   ranks  estimate
=======  =======  ======  ======  ======  ======  =====  ============
shear       2000     172     246     376     375      1   486 (1.29x)
shear      16000     172     303     420     419      1   565 (1.35x)
shear      65536     172     527     697     566      1   842 (1.21x)
shear     262144     172    1400    1400    1184      1  1944 (1.39x)
ridging     2000     172     240     360     359      1   478 (1.33x)
ridging    16000     172     253     367     367      1   498 (1.36x)
ridging    65536     172     305     400     399      1   569 (1.42x)
ridging   262144     172     514     530     530      1   850 (1.60x)
shear      65536       -       -     526     502      2   842 (1.60x)
shear     262144       -       -    1397     930      2  1944 (1.39x)
ridging    65536       -       -     387     385      2   537 parts
ridging   262144       -       -     529     476      2   698 parts
=======  =======  ======  ======  ======  ======  =====  ============

base: VmRSS after importing pdem, numpy, numba, mpi4py, h5py, shapely; set-up:
VmHWM after the whole field and its bonds; peak: VmHWM (= ru_maxrss) after the
Simulation and 2 steps; live: VmRSS after the steps and malloc_trim; with 2 ranks
(mpirun on one node) the largest rank's figures; estimate: peak_per_rank (MiB)
and its ratio to the measured peak. Least-squares lines (1 rank): set-up = 235
MiB + 4658 B/floe (shear), 236 MiB + 1111 B/floe (ridging); peak = 385 MiB +
4108 B/floe, 357 MiB + 691 B/floe; live = 367 MiB + 3263 B/floe, 357 MiB + 693
B/floe (2 ranks, ridging: about 900 B a local floe). The coefficients below round
those up (before issue 18's memory work ridging took 2151, 1806 and 1314 B/floe);
MARGIN = 1.25 multiplies the sum. docs/parallel.md §Memory has the model.
"""

from __future__ import annotations

import math
import os
import socket
import sys
from pathlib import Path

from pdem.config import Config

__all__ = ["MemoryLimitError", "available", "available_bytes", "check", "estimate"]

GB = 1e9

#: Bytes a rank holds before its first floe: the interpreter, numpy, numba and the
#: kernels it compiles, mpi4py, h5py, shapely (the peak at 2,000 floes, rounded up).
OVERHEAD = 380 * 2**20
#: Bytes per floe of the whole field at the set-up peak (every rank builds it all):
#: the Voronoi tessellation (shapely), the FloeSet and, with bonds, their freezing;
#: keyed by bond.enabled.
SETUP_PER_FLOE = {False: 1200, True: 4700}
#: Bytes per floe of the whole field still held when the Simulation is built: the
#: global FloeSet (~210 B) and the bond network (~3 bonds per floe of 21 float64
#: columns and two int64 gids, ~2 vertices per floe: ~590 B).
KEEP_PER_FLOE = {False: 300, True: 900}
#: Bytes per local floe (owned + ghosts) of a running rank: its FloeSet, the contact
#: and bond tables, forces, work arrays (the live memory after the steps, less the above).
RUN_PER_FLOE = {False: 900, True: 2900}
#: Bytes per floe of the whole field that every running rank keeps: the bond
#: network and the centroids gathered on rebalance steps (24 B).
GLOBAL_PER_FLOE = {False: 24, True: 650}
#: Bytes per floe of the whole field that a rank building its part holds: the n seed
#: points (16 B) and the gathered centroids (24 B; pdem.parallel.setup.decompose_parts).
PART_PER_FLOE = 40
#: Safety factor on every estimate.
MARGIN = 1.25
#: cgroup limits at or above this are "no limit" (v1 writes 2^63 rounded to a page).
_UNLIMITED = 2**60


class MemoryLimitError(ValueError):
    """The run would need more memory than a node may use (raised before any allocation)."""


def _n_floes(cfg: Config) -> int:
    """The floes the config will build: two squares, n_floes Voronoi cells, or for a
    power-law seeded field (pdem.seeding) the ice area C Lx Ly over the law's mean
    area (an upper bound: land takes part of the basin); with grains.enabled, the
    grains (an upper bound too)."""
    d = cfg.domain
    if cfg.grains.enabled:  # breakable floes: the grains are the floes (pdem.grains), at
        # most one per floe plus the ice area over grain_size^2
        from dataclasses import replace

        c = 1.0 if d.concentration is None else d.concentration
        whole = _n_floes(replace(cfg, grains=replace(cfg.grains, enabled=False)))
        return whole + math.ceil(c * d.size[0] * d.size[1] / cfg.grains.grain_size ** 2)
    if d.layout == "two_squares":
        return 2
    if d.concentration is not None and d.size_law == "power_law":
        from pdem.fsd import power_law_mean

        mean = power_law_mean(d.fsd_exponent, d.min_floe_area, d.max_floe_area)
        return max(1, math.ceil(d.concentration * d.size[0] * d.size[1] / mean))
    return int(d.n_floes)


def _ghosts(cfg: Config, n: int, n_ranks: int) -> float:
    """Upper estimate of the ghosts of one rank: the floes within the halo
    (2 R_max + parallel.halo_skin, R_max taken as twice the root of the mean floe
    area) of its subdomain, at the field's mean density; at most n - n / n_ranks."""
    if n_ranks <= 1:
        return 0.0
    lx, ly = (float(s) for s in cfg.domain.size)
    try:
        from pdem.parallel.decomposition import choose_dims

        px, py = choose_dims(n_ranks, cfg.parallel.dims)
    except Exception:  # bad dims are reported by decompose; estimate with a square grid
        px = py = math.sqrt(n_ranks)
    halo = 2.0 * 2.0 * math.sqrt(lx * ly / n) + cfg.parallel.halo_skin
    w, h = lx / px, ly / py
    ring = min(w + 2 * halo, lx) * min(h + 2 * halo, ly) - w * h
    return min(n - n / n_ranks, n * ring / (lx * ly))


def _part_fraction(cfg: Config, n: int, n_ranks: int) -> float:
    """The share of the field's seeds one rank of n_ranks tessellates when it builds its
    part (pdem.geometry.voronoi_field's region): its x slab, PART_MARGIN mean widths on
    either side and a band of PART_MARGIN widths along the basin's boundary (at most 1)."""
    from pdem.geometry import PART_MARGIN

    lx, ly = (float(s) for s in cfg.domain.size)
    band = PART_MARGIN * math.sqrt(lx * ly / max(n, 1))
    return min(1.0, 1.0 / n_ranks + 2.0 * band / lx + 2.0 * band / ly)


def estimate(cfg: Config, n_ranks: int, ranks_on_node: int) -> dict:
    """Estimated memory (bytes) of the run cfg describes on n_ranks ranks,
    ranks_on_node of them on one node; arithmetic only (nothing is allocated).

    Returns a dict: n_floes, n_ranks, ranks_on_node, local_floes (owned + ghosts
    of one rank), peak_per_rank (the set-up peak: the larger of building the whole
    field, or with in_parts the rank's part and 40 B a floe of the whole field, and
    holding it while the Simulation of the local floes is built and steps),
    steady_per_rank (the time loop), peak_per_node = ranks_on_node * peak_per_rank,
    steady_per_node, margin, in_parts (pdem.cases.builds_in_parts on several ranks);
    every byte count includes the safety factor MARGIN.
    """
    n_ranks, ranks_on_node = int(n_ranks), int(ranks_on_node)
    if n_ranks < 1 or not 1 <= ranks_on_node <= n_ranks:
        raise ValueError(f"need 1 <= ranks_on_node <= n_ranks, got {ranks_on_node}, {n_ranks}")
    n = _n_floes(cfg)
    bonded = bool(cfg.bond.enabled or cfg.grains.enabled)
    local = n / n_ranks + _ghosts(cfg, n, n_ranks)
    run = RUN_PER_FLOE[bonded] * local
    from pdem.cases import builds_in_parts

    in_parts = n_ranks > 1 and builds_in_parts(cfg)
    if in_parts:  # each rank tessellates its slab and margins
        whole = PART_PER_FLOE * n
        peak = MARGIN * (OVERHEAD + whole + max(SETUP_PER_FLOE[False] * n
                                                * _part_fraction(cfg, n, n_ranks), run))
    else:
        peak = MARGIN * (OVERHEAD + max(SETUP_PER_FLOE[bonded] * n,
                                        KEEP_PER_FLOE[bonded] * n + run))
    steady = MARGIN * (OVERHEAD + GLOBAL_PER_FLOE[bonded] * n + run)
    return {"n_floes": n, "n_ranks": n_ranks, "ranks_on_node": ranks_on_node,
            "local_floes": math.ceil(local), "peak_per_rank": int(peak),
            "steady_per_rank": int(steady), "peak_per_node": int(peak) * ranks_on_node,
            "steady_per_node": int(steady) * ranks_on_node, "margin": MARGIN,
            "in_parts": in_parts}


# ------------------------------------------------------------------ what a node has


def _read(path: Path) -> str | None:
    try:
        return path.read_text()
    except (OSError, UnicodeDecodeError):
        return None


def _int(text: str | None) -> int | None:
    if text is None:
        return None
    try:
        return int(text.strip())
    except ValueError:
        return None


def _meminfo(path: Path) -> int | None:
    """MemAvailable (bytes) of a /proc/meminfo text."""
    text = _read(path)
    for line in (text or "").splitlines():
        key, _, val = line.partition(":")
        if key.strip() == "MemAvailable":
            parts = val.split()
            try:
                kib = int(parts[0])
            except (IndexError, ValueError):
                return None
            return kib * 1024 if len(parts) < 2 or parts[1].lower() == "kb" else kib
    return None


def _stat(path: Path, key: str) -> int:
    for line in (_read(path) or "").splitlines():
        k, _, v = line.partition(" ")
        if k == key:
            return _int(v) or 0
    return 0


def _ancestors(root: Path, rel: str) -> list[Path]:
    """root/rel and its parents up to root (the limits of all of them apply)."""
    parts = [p for p in rel.strip().split("/") if p and p != ".."]
    return [root.joinpath(*parts[:k]) for k in range(len(parts), -1, -1)]


def _cgroup(root: Path, proc_cgroup: Path) -> tuple[int, str] | None:
    """The smallest headroom (limit - usage + inactive file cache, bytes) of the
    cgroups (v2, or v1's memory controller) this process and its ancestors are in."""
    v2 = v1 = None
    for line in (_read(proc_cgroup) or "").splitlines():
        hid, _, rest = line.partition(":")
        ctrl, _, rel = rest.partition(":")
        if hid == "0" and ctrl == "":
            v2 = rel
        elif "memory" in ctrl.split(","):
            v1 = rel
    best: tuple[int, str] | None = None
    candidates = []
    # v2: the unified hierarchy at root (or root/unified on a hybrid host)
    for base in (root, root / "unified"):
        for d in _ancestors(base, v2 or "/"):
            candidates.append((d, "memory.max", "memory.current", "inactive_file", "v2"))
    for d in _ancestors(root / "memory", v1 or "/"):
        candidates.append((d, "memory.limit_in_bytes", "memory.usage_in_bytes",
                           "total_inactive_file", "v1"))
    for d, lim_name, use_name, cache_key, ver in candidates:
        limit = _int(_read(d / lim_name))  # "max" (v2, no limit) gives None
        if limit is None or limit >= _UNLIMITED:
            continue
        usage = _int(_read(d / use_name)) or 0
        free = max(0, limit - usage + _stat(d / "memory.stat", cache_key))
        if best is None or free < best[0]:
            best = (free, f"cgroup {ver} limit {d / lim_name} minus its usage")
    return best


def available(*, meminfo: str | os.PathLike = "/proc/meminfo",
              cgroup_root: str | os.PathLike = "/sys/fs/cgroup",
              proc_cgroup: str | os.PathLike = "/proc/self/cgroup") -> tuple[int, str]:
    """(bytes, where the number came from) this node can give a new run now.

    MemAvailable of `meminfo`, lowered to the headroom of the memory cgroup this
    process is in when one sets a limit: cgroup v2 memory.max minus memory.current
    (under `cgroup_root`, or its ``unified`` mount on a hybrid host), or v1
    memory/memory.limit_in_bytes minus memory.usage_in_bytes, for the process's
    cgroup (from `proc_cgroup`) and each of its ancestors, the reclaimable
    inactive file cache of memory.stat added back. Without /proc/meminfo: the free
    physical memory from os.sysconf (SC_AVPHYS_PAGES, else SC_PHYS_PAGES); with
    none of these readable: (sys.maxsize, "unknown").
    """
    mem = _meminfo(Path(meminfo))
    best = None if mem is None else (mem, f"MemAvailable in {meminfo}")
    if best is None:
        for name in ("SC_AVPHYS_PAGES", "SC_PHYS_PAGES"):
            try:
                pages, size = os.sysconf(name), os.sysconf("SC_PAGE_SIZE")
            except (ValueError, OSError, AttributeError):
                continue
            if pages > 0 and size > 0:
                best = (pages * size, f"os.sysconf({name!r})")
                break
    cg = _cgroup(Path(cgroup_root), Path(proc_cgroup))
    if cg is not None and (best is None or cg[0] < best[0]):
        best = cg
    return best if best is not None else (sys.maxsize, "unknown")


def available_bytes(**paths) -> int:
    """Bytes this node can give a new run now (see :func:`available`; paths injectable)."""
    return available(**paths)[0]


# ----------------------------------------------------------------------- the check


def _gb(b: float) -> str:
    return f"{b / GB:,.1f} GB" if b >= 10 * GB else f"{b / GB:.2f} GB"


def check(cfg: Config, comm=None) -> dict:
    """Refuse (MemoryLimitError, on every rank alike) a run that would not fit.

    Collective when comm has several ranks: the ranks on each node are counted
    (comm.Split_type(MPI.COMM_TYPE_SHARED)), the node's set-up peak (ranks on the
    node x estimate()'s peak_per_rank) is compared with parallel.memory_limit, or
    when unset with what the node has (available(), read once per node), and the
    verdict of the fullest node is shared (allgather) so every rank raises the same
    message. With parallel.memory_check = false nothing is refused. Only the ranks
    of comm are counted: runs side by side on other communicators of the same node
    (an ensemble) are not. Returns estimate()'s dict with limit (bytes) and
    limit_source added.
    """
    size = 1 if comm is None else comm.Get_size()
    node = None
    on_node = 1
    if size > 1:
        from mpi4py import MPI

        node = comm.Split_type(MPI.COMM_TYPE_SHARED, key=comm.Get_rank())
        on_node = node.Get_size()
    try:
        est = estimate(cfg, size, on_node)
        p = cfg.parallel
        if p.memory_limit:
            limit, source = int(p.memory_limit), "parallel.memory_limit"
        else:
            got = available() if node is None or node.Get_rank() == 0 else None
            limit, source = got if node is None else node.bcast(got, root=0)
        est["limit"], est["limit_source"] = limit, source
        if not p.memory_check:
            return est
        mine = (est["peak_per_node"] / max(limit, 1), est["peak_per_node"], on_node, limit,
                source, socket.gethostname())
        worst = max(comm.allgather(mine)) if size > 1 else mine
        ratio, need, ranks_there, have, where, host = worst
        if ratio > 1.0 and where != "unknown":
            raise MemoryLimitError(_message(est, need, ranks_there, have, where,
                                            host if size > 1 else None))
        return est
    finally:
        if node is not None:
            node.Free()


def _message(est: dict, need: int, ranks: int, have: int, where: str, host: str | None) -> str:
    per_rank = need / ranks
    fit = int(have // per_rank)
    on = f" on node {host}" if host else " on this node"
    if est.get("in_parts"):  # each rank builds its part: more ranks lower its peak
        how = (f"use fewer floes (domain.n_floes), or more ranks over more nodes (each rank "
               f"builds its 1/P of the field), at most {fit} per node at this estimate"
               if fit >= 1 else "use fewer floes (domain.n_floes) or more ranks over more "
               "nodes (each rank builds its 1/P of the field)")
    elif fit >= 1:
        how = (f"use fewer floes (domain.n_floes) or at most {fit} rank{'s' if fit > 1 else ''} "
               f"per node (spread the ranks over more nodes: more ranks do not lower a "
               f"rank's set-up peak, as every rank builds the whole field)")
    else:
        how = ("use fewer floes (domain.n_floes; not even one rank fits on a node, as every "
               "rank builds the whole field, so more ranks or nodes do not help)")
    return (f"the run of {est['n_floes']:,} floes needs an estimated {_gb(per_rank)} per rank "
            f"and {_gb(need)} per node ({ranks} rank{'s' if ranks > 1 else ''}{on}, set-up "
            f"peak with a {est['margin']:g}x margin) but the node has {_gb(have)} ({where}): "
            f"{how}, or override with --set parallel.memory_check=false or --set "
            f"parallel.memory_limit=<bytes>")
