"""Cartesian block decomposition of the basin into per-rank subdomains.

The basin ``bounds = (xmin, ymin, xmax, ymax)`` (m) is cut into a grid of
``dims = (px, py)`` rectangular subdomains by ``x_cuts`` (px + 1 increasing
positions, ``xmin`` first, ``xmax`` last) and ``y_cuts``. Two kinds of grid:

* a *tensor* grid: ``y_cuts`` is py + 1 positions shared by every column, so each
  rank has at most 8 neighbours (its 3 x 3 stencil);
* a *jagged* grid: ``y_cuts`` is px tuples of py + 1 positions, column ``ix``
  cut by its own ``y_cuts[ix]`` (x cuts first, then each column at its own
  quantiles: :meth:`Decomposition.balanced` with ``jagged=True``, what
  :func:`choose_decomposition` and :func:`rebalance` use). Rows no longer line up,
  so a rank's neighbours across x are every box of the next column within the
  halo in y (:meth:`Decomposition.neighbours`), possibly more than 3 a side.

A halo exchange touches only the neighbours.

Conventions (every rank computes the same answers from the same inputs):

* Rank ``r`` sits at grid coordinates ``(ix, iy) = (r % px, r // px)``, i.e.
  ranks run along x first: ``r = ix + px * iy``.
* A floe is *owned* by the subdomain that contains its centroid. A centroid
  exactly on an interior cut belongs to the upper subdomain (the one on the
  greater-x / greater-y side); one on ``xmax`` / ``ymax`` belongs to the last
  subdomain. A centroid outside the basin belongs to the nearest edge
  subdomain, i.e. the coordinate is clamped onto the basin first. The region a
  rank owns is therefore its box, extended without limit across every side
  that lies on the basin boundary.
* A floe is a *ghost* on rank ``r`` where rank ``r`` does not own it and its
  centroid lies within ``halo`` metres (Euclidean distance, inclusive) of the
  region ``r`` owns. For a centroid inside the basin that region is just
  ``box(r)``, so the test is the distance to the rectangle. With
  ``halo = 2 R_max + skin`` every floe that can touch an owned floe is present.
* Subdomains must be at least ``halo`` wide along every axis that is cut, so a
  ghost always comes from a neighbour: one of the 8 of a tensor grid, on a
  jagged grid the rank above and below and the boxes of the columns either side
  within ``halo`` in y (:func:`validate`).
* A periodic axis (``periodic = (px_periodic, py_periodic)``, domain.periodic)
  wraps the grid: the first and last slabs along it are neighbours (with one slab
  a rank is its own neighbour there, which needs no message), its basin sides are
  not open, and distances for ghosts are taken through the seam as well (a floe
  near x = 0 is a ghost of the rank whose box ends at x = Lx). The floes travel
  as they are, at their wrapped positions; the pair kernels bring a floe across
  the seam into its partner's frame (pdem.periodic).
* :func:`choose_decomposition` picks the grid: MPI_Dims_create's choice when
  its balanced cuts are all at least one halo wide, else the most square other
  factorization ``px * py = P`` (allowed by the fixed entries of
  ``parallel.dims``) that fits; when none does, :class:`DecompositionError`
  says why and the largest rank count that can work (:func:`max_ranks`).

Everything here is plain numpy. Only :func:`choose_dims` (MPI_Dims_create) and
:func:`allgather_centroids` (which takes a communicator) touch mpi4py, and both
import it lazily; a decomposition can be built and tested without MPI.

Problems that come from the configuration or the rank count (``parallel.dims``
that does not match the ranks, a halo wider than a subdomain, more ranks than
floes) raise :class:`DecompositionError`, a ``ValueError`` whose message is one
line naming the setting and what to change; bad arguments raise plain
``ValueError``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np

from pdem.kernels.halo import ghost_rows, owners

__all__ = [
    "Decomposition",
    "DecompositionError",
    "allgather_centroids",
    "choose_decomposition",
    "choose_dims",
    "factorizations",
    "format_rebalance",
    "max_ranks",
    "rebalance",
    "validate",
]


class DecompositionError(ValueError):
    """The basin cannot be split as the configuration and the rank count ask.

    Raised for ``parallel.dims`` that does not match the rank count, a halo wider
    than a subdomain, or more ranks than floes; the message is one line that names
    the setting, the rank count and what to change. A ``ValueError``, so callers
    that catch that still do; every rank raises it alike (it depends only on the
    global inputs).
    """


def _dims_str(dims: Sequence[int]) -> str:
    return "(" + ", ".join(str(int(d)) for d in dims) + ")"


def _ranks(n: int) -> str:
    return f"{n} rank" if n == 1 else f"{n} ranks"


def _km(metres: float) -> str:
    return f"{metres / 1e3:.4g} km"


def choose_dims(n_ranks: int, dims: Sequence[int] = (0, 0)) -> tuple[int, int]:
    """Grid shape ``(px, py)`` for ``n_ranks`` ranks, as MPI_Dims_create gives it.

    A zero entry of ``dims`` is free and chosen by MPI (as square as possible,
    non-increasing, so ``px >= py``: 2 ranks give ``(2, 1)``, 6 give ``(3, 2)``,
    8 give ``(4, 2)``); a positive entry is kept. Raises
    :class:`DecompositionError` when the fixed entries cannot multiply to
    ``n_ranks`` (``ValueError`` for arguments of the wrong form).
    """
    n_ranks = int(n_ranks)
    dims = [int(d) for d in dims]
    if n_ranks < 1:
        raise ValueError(f"n_ranks must be >= 1, got {n_ranks}")
    if len(dims) != 2 or any(d < 0 for d in dims):
        raise ValueError(f"dims must be two non-negative integers (0 = free), got {dims}")
    fixed = int(np.prod([d for d in dims if d > 0]))
    if 0 not in dims and fixed != n_ranks:
        raise DecompositionError(
            f"parallel.dims = {_dims_str(dims)} makes {fixed} subdomains but there are "
            f"{_ranks(n_ranks)}: set parallel.dims to two numbers whose product is "
            f"{n_ranks} (e.g. {_dims_str(_free_dims(n_ranks))}), or to (0, 0) to let pdem "
            f"choose, or run on {_ranks(fixed)}"
        )
    if n_ranks % fixed:
        axis = "x" if dims[0] else "y"
        raise DecompositionError(
            f"parallel.dims = {_dims_str(dims)} fixes {fixed} ranks along {axis}, which "
            f"does not divide the {_ranks(n_ranks)}: set the fixed entry to a divisor of "
            f"{n_ranks}, or parallel.dims to (0, 0) to let pdem choose, or run on a "
            f"multiple of {fixed} ranks"
        )
    from mpi4py import MPI

    px, py = MPI.Compute_dims(n_ranks, dims)
    return int(px), int(py)


def _free_dims(n_ranks: int) -> tuple[int, int]:
    """The most square (px, py), px >= py, with px * py = n_ranks (pure Python)."""
    py = max(d for d in range(1, int(n_ranks**0.5) + 1) if n_ranks % d == 0)
    return n_ranks // py, py


def factorizations(n_ranks: int, dims: Sequence[int] = (0, 0)) -> list[tuple[int, int]]:
    """Every grid ``(px, py)`` with ``px * py = n_ranks`` that keeps the positive
    entries of ``dims``, in the order :func:`choose_decomposition` tries them.

    First MPI_Dims_create's choice (:func:`choose_dims`), then the others, most
    square first (smallest ``|px - py|``), ``px > py`` before ``px < py``. The
    order depends only on the arguments, so every rank tries the same grids.
    Raises :class:`DecompositionError` like :func:`choose_dims`.
    """
    first = choose_dims(n_ranks, dims)
    n_ranks = int(n_ranks)
    fx, fy = (int(d) for d in dims)
    rest = [
        (px, n_ranks // px)
        for px in range(1, n_ranks + 1)
        if n_ranks % px == 0
        and (fx == 0 or px == fx)
        and (fy == 0 or n_ranks // px == fy)
        and (px, n_ranks // px) != first
    ]
    rest.sort(key=lambda d: (abs(d[0] - d[1]), -d[0]))
    return [first, *rest]


def _check_bounds(bounds: Sequence[float]) -> tuple[float, float, float, float]:
    b = tuple(float(v) for v in bounds)
    if len(b) != 4 or not all(np.isfinite(b)) or not (b[0] < b[2] and b[1] < b[3]):
        raise ValueError(f"bounds must be finite (xmin, ymin, xmax, ymax) with min < max: {b}")
    return b  # type: ignore[return-value]


def _check_dims(dims: Sequence[int]) -> tuple[int, int]:
    d = tuple(int(v) for v in dims)
    if len(d) != 2 or min(d) < 1:
        raise ValueError(f"dims must be two positive integers (px, py), got {tuple(dims)}")
    return d  # type: ignore[return-value]


def _pair(x: Any, y: Any) -> tuple[np.ndarray, np.ndarray]:
    """x, y as float64 1-d arrays of one length (finiteness: the kernels' count)."""
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    if x.shape != y.shape or x.ndim != 1:
        raise ValueError(f"x and y must be 1-d arrays of one length, got {x.shape}, {y.shape}")
    return x, y


def _not_finite() -> None:
    raise ValueError("a floe centroid is not finite (NaN or inf); it has no owner")


def _halo(halo: float) -> float:
    halo = float(halo)
    if not (np.isfinite(halo) and halo >= 0.0):
        raise ValueError(f"halo must be finite and >= 0, got {halo}")
    return halo


def _points(x: Any, y: Any) -> tuple[np.ndarray, np.ndarray]:
    """_pair, and every centroid finite."""
    x, y = _pair(x, y)
    if not (np.isfinite(x).all() and np.isfinite(y).all()):
        _not_finite()
    return x, y


def _weights(weights: Any, n: int) -> np.ndarray:
    if weights is None:
        return np.ones(n)
    w = np.asarray(weights, dtype=np.float64)
    if w.shape != (n,) or not np.isfinite(w).all() or (w < 0).any():
        raise ValueError(f"weights must be {n} finite non-negative values")
    return w


def _quantile_cuts(v: np.ndarray, w: np.ndarray, lo: float, hi: float, n: int) -> np.ndarray | None:
    """The ``n - 1`` interior cuts splitting weight ``w`` at positions ``v`` into ``n`` slabs.

    Each cut is the midpoint of the gap between two consecutive distinct values
    whose cumulative weight is nearest to ``j * W / n`` (ties to the lower gap),
    with the gaps forced distinct so cuts strictly increase. Sorting by
    (value, weight) makes the result independent of the input order. Returns
    ``None`` when it cannot be done (fewer distinct values than slabs, or no
    weight).
    """
    v = np.clip(v, lo, hi)  # outside the basin = on its edge (nearest edge subdomain)
    order = np.lexsort((w, v))
    v, cw = v[order], np.cumsum(w[order])
    if v.size == 0 or cw[-1] <= 0.0:
        return None
    last = np.flatnonzero(np.diff(v) > 0)  # index of the last element of each group but the last
    n_gaps = last.size  # one gap between each pair of consecutive distinct values
    if n_gaps < n - 1:
        return None
    left = cw[last]  # weight left of each gap
    total = cw[-1]
    cuts = np.empty(n - 1)
    prev = -1
    for j in range(1, n):
        t = j * total / n
        k = int(np.searchsorted(left, t, side="left"))  # first gap with left >= t
        if k > 0 and (k == n_gaps or t - left[k - 1] <= left[k] - t):
            k -= 1
        k = min(max(k, prev + 1), n_gaps - (n - j))
        a, b = v[last[k]], v[last[k] + 1]
        cuts[j - 1] = a + 0.5 * (b - a)
        prev = k
    return cuts


def _spread(inner: np.ndarray, lo: float, hi: float, min_width: float, axis: str) -> np.ndarray:
    """Move interior cuts as little as a forward/backward pass needs for slabs >= min_width."""
    n = inner.size + 1
    if min_width <= 0.0 or n == 1:  # an uncut axis has no neighbour across it
        return inner
    if n * min_width > hi - lo:
        raise DecompositionError(
            f"{n} subdomains along {axis} of a {hi - lo:.6g} m basin cannot each be "
            f"{min_width:.6g} m wide: the halo is wider than a subdomain; use fewer "
            f"ranks along {axis} or a smaller skin"
        )
    c = np.concatenate(([lo], inner, [hi]))
    for j in range(1, n):  # forward: each slab at least min_width after the previous cut
        c[j] = max(c[j], c[j - 1] + min_width)
        while c[j] - c[j - 1] < min_width:
            c[j] = np.nextafter(c[j], np.inf)
    for j in range(n - 1, 0, -1):  # backward: room for the slabs above
        c[j] = min(c[j], c[j + 1] - min_width)
        while c[j + 1] - c[j] < min_width:
            c[j] = np.nextafter(c[j], -np.inf)
    if (np.diff(c) < min_width).any():
        raise DecompositionError(
            f"{n} subdomains along {axis} only just fit the basin ({hi - lo:.6g} m) at a "
            f"minimum width of {min_width:.6g} m; use fewer ranks along {axis} or a smaller skin"
        )
    return c[1:-1]


def _checked_cuts(name: str, cuts: Any, n: int, lo: float, hi: float) -> tuple[float, ...]:
    c = tuple(float(v) for v in cuts)
    if len(c) != n + 1:
        raise ValueError(f"{name} needs {n + 1} values for {n} slabs, got {len(c)}")
    if c[0] != lo or c[-1] != hi:
        raise ValueError(f"{name} must start at {lo} and end at {hi}: {c}")
    if not (np.diff(c) > 0).all():
        raise ValueError(f"{name} must be strictly increasing: {c}")
    return c


@dataclass(frozen=True)
class Decomposition:
    """A block grid over the basin; see the module docstring for conventions.

    ``bounds`` (xmin, ymin, xmax, ymax) in m, ``dims`` (px, py), ``x_cuts``
    (px + 1 floats, strictly increasing, xmin ... xmax) and ``y_cuts``: py + 1
    floats shared by every column (a tensor grid), or px tuples of py + 1 floats,
    column ``ix`` cut by ``y_cuts[ix]`` (a jagged grid; columns that are all the
    same are stored as one tuple, so a grid has one form and ``==`` compares bit
    for bit). Cuts are stored as tuples so a decomposition is immutable.
    """

    bounds: tuple[float, float, float, float]
    dims: tuple[int, int]
    x_cuts: tuple[float, ...]
    y_cuts: tuple[float, ...] | tuple[tuple[float, ...], ...]
    periodic: tuple[bool, bool] = (False, False)

    def __post_init__(self) -> None:
        b = _check_bounds(self.bounds)
        d = _check_dims(self.dims)
        xc = _checked_cuts("x_cuts", self.x_cuts, d[0], b[0], b[2])
        given = tuple(self.y_cuts)
        if given and all(isinstance(c, tuple | list | np.ndarray) for c in given):
            if len(given) != d[0]:
                raise ValueError(f"jagged y_cuts needs one tuple of cuts per column "
                                 f"({d[0]}), got {len(given)}")
            cols = tuple(_checked_cuts(f"y_cuts[{i}]", c, d[1], b[1], b[3])
                         for i, c in enumerate(given))
            yc: Any = cols[0] if len(set(cols)) == 1 else cols
        else:
            yc = _checked_cuts("y_cuts", given, d[1], b[1], b[3])
        object.__setattr__(self, "bounds", b)
        object.__setattr__(self, "dims", d)
        object.__setattr__(self, "x_cuts", xc)
        object.__setattr__(self, "y_cuts", yc)
        per = tuple(bool(v) for v in self.periodic)
        if len(per) != 2:
            raise ValueError(f"periodic must be two flags (x, y), got {self.periodic!r}")
        object.__setattr__(self, "periodic", per)

    @property
    def jagged(self) -> bool:
        """Whether the columns have y cuts of their own (else one set for all)."""
        return bool(self.y_cuts) and isinstance(self.y_cuts[0], tuple)

    def column_y_cuts(self, ix: int) -> tuple[float, ...]:
        """The py + 1 y cuts (m) of column ``ix``."""
        if not 0 <= int(ix) < self.dims[0]:
            raise ValueError(f"column {ix} outside 0..{self.dims[0] - 1}")
        return self.y_cuts[int(ix)] if self.jagged else self.y_cuts  # type: ignore[return-value]

    # ---- construction -------------------------------------------------------------
    @classmethod
    def uniform(cls, bounds: Sequence[float], dims: Sequence[int],
                periodic: Sequence[bool] = (False, False)) -> Decomposition:
        """Equal-width cuts."""
        b, (px, py) = _check_bounds(bounds), _check_dims(dims)
        return cls(
            b,
            (px, py),
            tuple(np.linspace(b[0], b[2], px + 1)),
            tuple(np.linspace(b[1], b[3], py + 1)),
            tuple(periodic),
        )

    @classmethod
    def balanced(
        cls,
        bounds: Sequence[float],
        dims: Sequence[int],
        x: Any,
        y: Any,
        weights: Any = None,
        previous: Decomposition | None = None,
        min_width: float = 0.0,
        periodic: Sequence[bool] | None = None,
        jagged: bool = False,
    ) -> Decomposition:
        """Cuts at weighted quantiles of the global centroid distribution.

        ``x_cuts`` split the x marginal of ``weights`` (default 1 per floe, i.e.
        floe counts; pass a cost per floe to balance cost) into px equal-weight
        slabs. ``y_cuts``: with ``jagged=False`` the y marginal of the whole field
        into py slabs (a tensor grid, cuts per axis); with ``jagged=True`` each
        column's own floes (those whose x falls in it, by the ownership rule) into
        py slabs (a jagged grid; the same as the tensor grid where px or py is 1).
        Every slab is at least ``min_width`` (m, e.g. the halo) wide, or
        :class:`DecompositionError` says the halo is wider than a subdomain. A cut
        lies midway between two distinct centroid coordinates, so no floe sits on
        it (unless ``min_width`` had to move it).

        Deterministic: the same global arrays give the same cuts bit for bit on
        every rank, whatever their order. The caller must pass the *global*
        arrays, identical on every rank (e.g. from :func:`allgather_centroids`).
        Where an axis (or a column) cannot be balanced (fewer distinct coordinates
        than slabs, or zero total weight) its cuts are kept from ``previous`` (the
        decomposition in force, same bounds and dims; its column of the same index)
        or else made uniform. ``periodic`` (x, y flags): the periodic axes; default
        those of ``previous``, else none.
        """
        b, d = _check_bounds(bounds), _check_dims(dims)
        x, y = _points(x, y)
        w = _weights(weights, x.size)
        min_width = float(min_width)
        if previous is not None and (previous.bounds != b or previous.dims != d):
            raise ValueError("previous decomposition has other bounds or dims")
        if periodic is None:
            periodic = previous.periodic if previous is not None else (False, False)
        periodic = tuple(bool(v) for v in periodic)
        uniform = cls.uniform(b, d, periodic)
        fallback = previous if previous is not None else uniform

        def axis_cuts(axis, v, wv, n, lo, hi, old):
            inner = _quantile_cuts(v, wv, lo, hi, n) if n > 1 else np.empty(0)
            if inner is None:
                inner = np.asarray(old[1:-1])
            inner = _spread(inner, lo, hi, min_width, axis)
            return (lo, *inner.tolist(), hi)

        xc = axis_cuts("x", x, w, d[0], b[0], b[2], fallback.x_cuts)
        if not jagged or d[0] == 1 or d[1] == 1:
            old = uniform.y_cuts if fallback.jagged else fallback.y_cuts
            return cls(b, d, xc, axis_cuts("y", y, w, d[1], b[1], b[3], old), periodic)
        column = np.searchsorted(np.asarray(xc[1:-1]), x, side="right")
        cols = []
        for ix in range(d[0]):
            sel = column == ix
            cols.append(axis_cuts(f"y (column {ix})", y[sel], w[sel], d[1], b[1], b[3],
                                  fallback.column_y_cuts(ix)))
        return cls(b, d, xc, tuple(cols), periodic)

    # ---- grid ---------------------------------------------------------------------
    @property
    def n_ranks(self) -> int:
        """Number of subdomains, px * py."""
        return self.dims[0] * self.dims[1]

    def coords(self, rank: int) -> tuple[int, int]:
        """Grid coordinates ``(ix, iy) = (rank % px, rank // px)``."""
        rank = int(rank)
        if not 0 <= rank < self.n_ranks:
            raise ValueError(f"rank {rank} outside 0..{self.n_ranks - 1}")
        return rank % self.dims[0], rank // self.dims[0]

    def rank_of(self, ix: int, iy: int) -> int:
        """Rank at grid coordinates ``(ix, iy)``: ``ix + px * iy``."""
        px, py = self.dims
        if not (0 <= ix < px and 0 <= iy < py):
            raise ValueError(f"grid coordinates ({ix}, {iy}) outside {px} x {py}")
        return int(ix) + px * int(iy)

    def box(self, rank: int) -> tuple[float, float, float, float]:
        """Subdomain rectangle ``(x0, y0, x1, y1)`` of ``rank``."""
        ix, iy = self.coords(rank)
        yc = self.column_y_cuts(ix)
        return self.x_cuts[ix], yc[iy], self.x_cuts[ix + 1], yc[iy + 1]

    def neighbours(self, rank: int, halo: float | None = None) -> list[int]:
        """The ranks a floe of ``rank`` can be a ghost of or migrate to, sorted, not
        itself; along a periodic axis the grid wraps (the first and last slabs are
        neighbours).

        Tensor grid: the up to 8 ranks of its 3 x 3 stencil (``halo`` is not used).
        Jagged grid: the ranks above and below in its column and every box of the
        columns either side whose y range comes within ``halo`` (m) of its own
        (through the seam of a periodic y too); ``halo`` None takes the smallest box
        height, the widest halo :func:`validate` allows, so the list holds for any
        halo that fits. The relation is symmetric, as the exchange needs."""
        ix, iy = self.coords(rank)
        px, py = self.dims
        if self.jagged:
            return self._jagged_neighbours(ix, iy, halo)
        if not any(self.periodic):
            return sorted(
                self.rank_of(i, j)
                for j in range(max(iy - 1, 0), min(iy + 2, py))
                for i in range(max(ix - 1, 0), min(ix + 2, px))
                if (i, j) != (ix, iy)
            )
        out = set()
        for dj in (-1, 0, 1):
            for di in (-1, 0, 1):
                i, j = ix + di, iy + dj
                if self.periodic[0]:
                    i %= px
                if self.periodic[1]:
                    j %= py
                if 0 <= i < px and 0 <= j < py and (i, j) != (ix, iy):
                    out.add(self.rank_of(i, j))
        return sorted(out)

    def _jagged_neighbours(self, ix: int, iy: int, halo: float | None) -> list[int]:
        px, py = self.dims
        if halo is None:
            halo = min(float(np.diff(self.column_y_cuts(i)).min()) for i in range(px))
        halo = float(halo)
        out = set()
        for dj in (-1, 1):  # the same column: boxes at least one halo tall
            j = iy + dj
            if self.periodic[1]:
                j %= py
            if 0 <= j < py and j != iy:
                out.add(self.rank_of(ix, j))
        own = self.column_y_cuts(ix)
        lo, hi = own[iy], own[iy + 1]
        ly = self.bounds[3] - self.bounds[1]
        shifts = (0.0, -ly, ly) if self.periodic[1] else (0.0,)
        for di in (-1, 1):  # the columns either side: at least one halo wide
            i = ix + di
            if self.periodic[0]:
                i %= px
            if not 0 <= i < px or i == ix:
                continue
            yc = self.column_y_cuts(i)
            for j in range(py):
                gap = min(max(yc[j] + s - hi, lo - (yc[j + 1] + s), 0.0) for s in shifts)
                if gap <= halo:
                    out.add(self.rank_of(i, j))
        return sorted(out)

    def region(self, rank: int) -> tuple[float, float, float, float]:
        """The region ``rank`` owns, (x0, y0, x1, y1) (m): its box, open (infinite)
        across every side on the basin boundary of an axis that is not periodic."""
        ix, iy = self.coords(rank)
        px, py = self.dims
        x0, y0, x1, y1 = self.box(rank)
        if not self.periodic[0]:
            x0 = -np.inf if ix == 0 else x0
            x1 = np.inf if ix == px - 1 else x1
        if not self.periodic[1]:
            y0 = -np.inf if iy == 0 else y0
            y1 = np.inf if iy == py - 1 else y1
        return x0, y0, x1, y1

    # ---- floes --------------------------------------------------------------------
    @cached_property
    def _inner_cuts(self) -> tuple[np.ndarray, np.ndarray]:
        """The inner x cuts (px - 1) and each column's inner y cuts (px, py - 1), m."""
        px, py = self.dims
        y_inner = np.array([self.column_y_cuts(i)[1:-1] for i in range(px)],
                           dtype=np.float64).reshape(px, py - 1)
        return np.asarray(self.x_cuts[1:-1], dtype=np.float64), y_inner

    def owner(self, x: Any, y: Any, out: np.ndarray | None = None) -> np.ndarray:
        """Owning rank (int64) of each centroid; on a cut -> upper, outside -> nearest
        edge (pdem.kernels.halo.owners); into ``out`` (int64, at least as long) when
        given."""
        x, y = _pair(x, y)
        n = x.size
        if out is None:
            out = np.empty(n, dtype=np.int64)
        x_inner, y_inner = self._inner_cuts
        if owners(x, y, n, x_inner, y_inner, self.dims[0], out):
            _not_finite()
        return out[:n]

    @cached_property
    def _box_cache(self) -> dict[tuple[int, ...], tuple[np.ndarray, np.ndarray]]:
        """_halo_boxes by tuple of ranks (a decomposition is immutable)."""
        return {}

    def _halo_boxes(self, ranks: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
        """The regions of ``ranks`` (k, 4) and the periods (2,) (m, 0: not periodic)."""
        boxes = np.array([self.region(r) for r in ranks], dtype=np.float64).reshape(-1, 4)
        periods = np.array([self.bounds[a + 2] - self.bounds[a] if self.periodic[a] else 0.0
                            for a in (0, 1)])
        return boxes, periods

    def ghost_rows(self, ranks: Sequence[int], x: Any, y: Any, halo: float,
                   owner: np.ndarray, counts: np.ndarray, rows: np.ndarray) -> list[np.ndarray]:
        """For each rank of ``ranks``, the indices (in order) of the floes that
        :meth:`ghost_mask` selects for it: ``np.flatnonzero(ghost_mask(r, x, y, halo))``,
        for all ranks in one pass (pdem.kernels.halo.ghost_rows). owner: each floe's
        owner (:meth:`owner`); counts (len(ranks),) and rows (len(ranks), >= n) int64
        work arrays; the results are views of rows."""
        halo = _halo(halo)
        x, y = _pair(x, y)
        key = tuple(ranks)
        if key not in self._box_cache:
            self._box_cache[key] = self._halo_boxes(key)
        boxes, periods = self._box_cache[key]
        ghost_rows(x, y, x.size, owner, np.asarray(key, dtype=np.int64), boxes, periods, halo,
                   counts, rows)
        return [rows[k, : counts[k]] for k in range(len(key))]

    def ghost_mask(self, rank: int, x: Any, y: Any, halo: float) -> np.ndarray:
        """True for floes not owned by ``rank`` whose centroid is within ``halo`` of its box.

        Distance is Euclidean to the rectangle (0 inside), ``<= halo`` counts;
        a side on the basin boundary is taken as open, matching ownership of
        centroids outside the basin (identical to the box for centroids inside).
        Along a periodic axis the distance is the shortest through the seam too (the
        floe's images one period either way). The same on a jagged grid (the box is
        the rank's box in its column).
        """
        halo = _halo(halo)
        x, y = _pair(x, y)
        n = x.size
        counts = np.zeros(1, dtype=np.int64)
        rows = np.empty((1, n), dtype=np.int64)
        boxes, periods = self._halo_boxes([rank])
        ghost_rows(x, y, n, self.owner(x, y), np.array([rank], dtype=np.int64), boxes,
                   periods, halo, counts, rows)
        mask = np.zeros(n, dtype=bool)
        mask[rows[0, : counts[0]]] = True
        return mask

    def counts(self, x: Any, y: Any) -> np.ndarray:
        """Owned floe count (int64) per rank."""
        return np.bincount(self.owner(x, y), minlength=self.n_ranks).astype(np.int64)

    def loads(self, x: Any, y: Any, weights: Any = None) -> np.ndarray:
        """Owned weight (float64) per rank; floe counts when ``weights`` is None."""
        x, y = _points(x, y)
        w = _weights(weights, x.size)
        return np.bincount(self.owner(x, y), weights=w, minlength=self.n_ranks)

    @staticmethod
    def imbalance(counts: Any) -> float:
        """Load imbalance ``max / mean - 1`` (0 = perfect; 0 when there is no load)."""
        c = np.asarray(counts, dtype=np.float64)
        if c.size == 0:
            raise ValueError("imbalance of no ranks")
        mean = c.mean()
        return float(c.max() / mean - 1.0) if mean > 0 else 0.0


def validate(decomposition: Decomposition, halo: float, n_floes: int | None = None) -> None:
    """Raise :class:`DecompositionError` where ``decomposition`` cannot run with this
    halo or floe count (``ValueError`` for a halo that is not a finite number >= 0).

    Every subdomain must be at least ``halo`` (= 2 R_max + skin) wide along each
    axis that is cut (px > 1 for x, py > 1 for y; an uncut axis has no
    neighbour across it), so all ghosts of a rank come from its neighbours
    (:meth:`Decomposition.neighbours`: the 8 of a tensor grid).
    With ``n_floes`` given there must be no more ranks than floes.
    """
    d = decomposition
    halo = float(halo)
    if not (np.isfinite(halo) and halo >= 0.0):
        raise ValueError(f"halo must be finite and >= 0, got {halo}")
    px, py = d.dims
    for rank in range(d.n_ranks):
        x0, y0, x1, y1 = d.box(rank)
        for axis, cut, width in (("x", px > 1, x1 - x0), ("y", py > 1, y1 - y0)):
            if cut and width < halo:
                raise DecompositionError(
                    f"rank {rank}: subdomain is {width:.6g} m wide in {axis}, narrower than "
                    f"the halo {halo:.6g} m (2 R_max + skin); use fewer ranks (or other "
                    f"dims) or a smaller skin"
                )
    if n_floes is not None and d.n_ranks > int(n_floes):
        raise DecompositionError(
            f"{d.n_ranks} ranks but only {int(n_floes)} floes: more ranks than the "
            f"decomposition can use; run on at most {int(n_floes)} ranks"
        )


def _fits(bounds: tuple[float, float, float, float], dims: tuple[int, int], halo: float) -> bool:
    """Whether ``dims`` slabs of at least ``halo`` fit along every cut axis (geometry only)."""
    lx, ly = bounds[2] - bounds[0], bounds[3] - bounds[1]
    return (dims[0] == 1 or dims[0] * halo <= lx) and (dims[1] == 1 or dims[1] * halo <= ly)


def _try(bounds, dims, x, y, weights, halo, periodic=(False, False)) -> Decomposition | None:
    """The balanced (jagged) decomposition on ``dims`` when all its cut slabs are >= halo,
    else None."""
    if not _fits(bounds, dims, halo):
        return None
    try:
        return Decomposition.balanced(bounds, dims, x, y, weights, min_width=halo,
                                      periodic=periodic, jagged=True)
    except DecompositionError:  # an exact fit lost to rounding
        return None


def max_ranks(
    bounds: Sequence[float],
    x: Any,
    y: Any,
    halo: float,
    below: int | None = None,
    weights: Any = None,
) -> int:
    """The largest rank count ``P' < below`` (any count when ``below`` is None) for
    which some grid ``px * py = P'`` has balanced cuts all at least ``halo`` wide
    and there are no more ranks than floes; 1 at least (one rank needs no halo).

    Deterministic (plain arithmetic on the global field), so the same on every rank.
    """
    b = _check_bounds(bounds)
    x, y = _points(x, y)
    halo = float(halo)
    if not (np.isfinite(halo) and halo >= 0.0):
        raise ValueError(f"halo must be finite and >= 0, got {halo}")
    w = _weights(weights, x.size)
    lx, ly = b[2] - b[0], b[3] - b[1]
    cap = []
    for length in (lx, ly):
        cap.append(int(length // halo) if halo > 0.0 else x.size)
    top = max(cap[0], 1) * max(cap[1], 1)  # no grid beyond this fits
    top = min(top, max(x.size, 1))
    if below is not None:
        top = min(top, int(below) - 1)
    for p in range(top, 1, -1):
        for dims in factorizations(p):
            if _try(b, dims, x, y, w, halo) is not None:
                return p
    return 1


def choose_decomposition(
    bounds: Sequence[float],
    n_ranks: int,
    x: Any,
    y: Any,
    halo: float,
    dims: Sequence[int] = (0, 0),
    weights: Any = None,
    *,
    halo_note: str = "",
    remedy: str = "a narrower halo (smaller floes or a smaller halo skin)",
    periodic: Sequence[bool] = (False, False),
) -> Decomposition:
    """The balanced decomposition of the global field over ``n_ranks`` ranks.

    ``dims`` is ``parallel.dims`` (0 = free). The grids of :func:`factorizations`
    are tried in order (MPI_Dims_create's choice first, then the most square other
    one) and the first whose balanced cuts (:meth:`Decomposition.balanced` with
    ``min_width = halo`` and ``jagged=True``: each column cut at its own y
    quantiles) are all at least one halo wide is returned. Raises
    :class:`DecompositionError` when ``dims`` does not match ``n_ranks``, when
    there are more ranks than floes, or when no grid fits: the message gives the
    halo (``halo_note``: how it is made, e.g. "2 R_max + skin"), the basin, the
    grids tried, the largest rank count that can work (:func:`max_ranks`) and
    what to change (``remedy``, besides fewer ranks). Deterministic: every rank
    passing the same global arrays gets the same decomposition or the same error.
    ``periodic`` (x, y flags): the periodic axes (domain.periodic), kept by the result.
    """
    b = _check_bounds(bounds)
    x, y = _points(x, y)
    w = _weights(weights, x.size)
    halo = float(halo)
    if not (np.isfinite(halo) and halo >= 0.0):
        raise ValueError(f"halo must be finite and >= 0, got {halo}")
    n_ranks = int(n_ranks)
    dims = tuple(int(d) for d in dims)
    grids = factorizations(n_ranks, dims)  # DecompositionError on a dims mismatch
    setting = f"parallel.dims = {_dims_str(dims)}"
    if n_ranks > x.size:
        best = max_ranks(b, x, y, halo, below=n_ranks, weights=w)
        raise DecompositionError(
            f"{_ranks(n_ranks)} but only {x.size} floes ({setting}): every rank must own "
            f"at least one floe, and at most {_ranks(best)} can work for this field; run "
            f"on at most {_ranks(best)}"
        )
    for grid in grids:
        dec = _try(b, grid, x, y, w, halo, tuple(bool(v) for v in periodic))
        if dec is not None:
            return dec
    lx, ly = b[2] - b[0], b[3] - b[1]
    how = f" ({halo_note})" if halo_note else ""
    tried = ", ".join(_dims_str(g) for g in grids)
    other = None
    if dims != (0, 0):
        other = next((g for g in factorizations(n_ranks)
                      if _try(b, g, x, y, w, halo) is not None), None)
    if other is not None:
        change = (f"set parallel.dims = (0, 0) (pdem then picks {_dims_str(other)}, which "
                  f"fits) or other dims with a product of {n_ranks}")
    else:
        best = max_ranks(b, x, y, halo, below=n_ranks, weights=w)
        most = "only 1 rank" if best == 1 else f"at most {best} ranks"
        change = (f"{most} can work for this field, so run on {most.removeprefix('only ')}"
                  + (f", or use {remedy}" if remedy else ""))
    raise DecompositionError(
        f"the {_km(lx)} x {_km(ly)} basin cannot be split over {_ranks(n_ranks)} with "
        f"{setting}: every subdomain must be at least one halo wide along each cut "
        f"axis, the halo is {_km(halo)}{how}, and no grid tried ({tried}) fits; {change}"
    )


def rebalance(
    decomposition: Decomposition,
    x: Any,
    y: Any,
    threshold: float,
    weights: Any = None,
    min_width: float = 0.0,
    jagged: bool = True,
) -> tuple[Decomposition, dict[str, Any]]:
    """Re-cut when the imbalance of owned load exceeds ``threshold``.

    Call it every N steps with the global centroids (and costs). The candidate
    is :meth:`Decomposition.balanced` (``jagged``: each column cut at its own y
    quantiles, the default; False: one set of y cuts for all). Returns the
    decomposition to use and a log record ``{"imbalance_before",
    "imbalance_after", "rebalanced", "threshold", "x_cuts", "y_cuts"}`` (the
    cuts of the returned decomposition; ``y_cuts`` a list of lists, one per
    column, on a jagged grid). New cuts are adopted only when they lower the
    imbalance; otherwise the old decomposition is kept.
    """
    d = decomposition
    before = Decomposition.imbalance(d.loads(x, y, weights))
    new, after = d, before
    if before > threshold:
        cand = Decomposition.balanced(
            d.bounds, d.dims, x, y, weights, previous=d, min_width=min_width, jagged=jagged
        )
        cand_imb = Decomposition.imbalance(cand.loads(x, y, weights))
        if cand_imb < before:
            new, after = cand, cand_imb
    record = {
        "imbalance_before": before,
        "imbalance_after": after,
        "rebalanced": new is not d,
        "threshold": float(threshold),
        "x_cuts": list(new.x_cuts),
        "y_cuts": [list(c) for c in new.y_cuts] if new.jagged else list(new.y_cuts),
    }
    return new, record


def format_rebalance(record: dict[str, Any]) -> str:
    """One log line for a :func:`rebalance` record (jagged y cuts column by column,
    separated by ``|``)."""
    what = "rebalanced" if record["rebalanced"] else "kept"
    thr = record.get("threshold")
    thr_s = f" (threshold {thr:.3f})" if thr is not None else ""
    cuts = " ".join(f"{c:.6g}" for c in record["x_cuts"])
    yc = record["y_cuts"]
    if yc and isinstance(yc[0], list | tuple):
        ycuts = " | ".join(" ".join(f"{c:.6g}" for c in col) for col in yc)
    else:
        ycuts = " ".join(f"{c:.6g}" for c in yc)
    return (
        f"load balance: imbalance {record['imbalance_before']:.3f} -> "
        f"{record['imbalance_after']:.3f}{thr_s}, {what}; x_cuts [{cuts}] y_cuts [{ycuts}]"
    )


def allgather_centroids(
    comm: Any, x: Any, y: Any, weights: Any = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Global (x, y, weights) of all ranks' owned floes, identical on every rank.

    Concatenated in rank order with ``Allgatherv``; the input to
    :meth:`Decomposition.balanced` and :func:`rebalance`. Weights default to 1.
    """
    x, y = _points(x, y)
    w = _weights(weights, x.size)
    local = np.ascontiguousarray(np.stack([x, y, w], axis=1))
    sizes = np.asarray(comm.allgather(local.size), dtype=np.int64)
    out = np.empty((int(sizes.sum()) // 3, 3))
    from mpi4py import MPI

    comm.Allgatherv([local, MPI.DOUBLE], [out, (sizes, np.cumsum(sizes) - sizes), MPI.DOUBLE])
    return out[:, 0].copy(), out[:, 1].copy(), out[:, 2].copy()
