"""Floe exchange between ranks: initial scatter, migration, ghost halo.

Each rank *owns* the floes whose centroids lie in its subdomain
(:meth:`Decomposition.owner`) and holds as *ghosts* every other floe within
``halo`` metres of its box (:meth:`Decomposition.ghost_mask`). Local arrays are
always sorted by global id (gid). Per-step operations (:meth:`FloeExchange.migrate`,
:meth:`FloeExchange.ghosts`) only talk to the neighbours of a rank (the up to 8 of a
tensor grid, :meth:`Decomposition.neighbours`):
one float64 message per neighbour each way, ``[flag, payload...]`` (the payload
possibly empty), sent with ``Isend`` and received after a ``Probe`` gives its
length, on a private duplicate of the communicator. The time loop skips the
migration on the steps where no rank has a floe leaving (the flag rides on the
step's one reduction, pdem.simulation). Results do not depend on message timing: received
parts are merged in neighbour-rank order and then sorted by gid.

Wire format (:func:`pack_floes`): one float64 array

    [n, V, PER_FLOE fields (each n values, in PER_FLOE order: pdem.fields),
     vertex counts (n), body vertices (2V, x y interleaved)]

The int64 fields (gid, floe_id) and the counts travel as float64, which is exact
for magnitudes below 2**53; :func:`pack_floes` raises ``ValueError`` otherwise.
Float fields are copied, so a round trip is bitwise.

Pair state on migration (rule): rows of a :class:`~pdem.pairs.ContactTable`
that involve a migrating floe travel with it to its new owner and are merged
into the receiver's table of the same index (kept sorted by (key_a, key_b); a
row the receiver already holds is kept as is, the copies being identical by
design). The sender keeps all its rows: rows that no longer involve a floe it
owns are pruned by its next contact step, which rebuilds the table from the
contacts it finds. For a wall table (key_b = wall index) only key_a is a floe gid.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from mpi4py import MPI

from pdem.fields import STATE
from pdem.floes import _INT, PER_FLOE, FloeSet
from pdem.pairs import ContactTable
from pdem.parallel.decomposition import Decomposition, validate

__all__ = [
    "FloeExchange",
    "concat_floes",
    "empty_floes",
    "pack_floes",
    "sort_by_gid",
    "unpack_floes",
]

#: Largest integer magnitude a float64 holds exactly (int fields on the wire).
_EXACT = 2**53

_TAG_GHOST = 11
_TAG_MIGRATE = 12
_TAG_VIEW = 13
_KIND = {_TAG_GHOST: "ghost", _TAG_MIGRATE: "migrate", _TAG_VIEW: "view"}

# STATE: the per-floe arrays that change in a step (pdem.fields, kind "state"), the
# columns of the incremental update (FloeExchange.view); everything else is fixed per gid

def empty_floes(density: float = 920.0) -> FloeSet:
    """A FloeSet with no floes (offsets = [0])."""
    kw: dict[str, Any] = {
        name: np.zeros(0, dtype=np.int64 if name in _INT else np.float64) for name in PER_FLOE
    }
    return FloeSet(
        offsets=np.zeros(1, dtype=np.int64), body_verts=np.zeros((0, 2)), density=density, **kw
    )


def concat_floes(parts: Sequence[FloeSet], density: float | None = None) -> FloeSet:
    """The floes of ``parts`` one after another (order kept), CSR rebuilt.

    All parts must share one density; with no parts, ``density`` must be given.
    """
    parts = list(parts)
    if not parts:
        if density is None:
            raise ValueError("concat_floes of no parts needs a density")
        return empty_floes(density)
    dens = parts[0].density if density is None else float(density)
    for p in parts:
        if p.density != dens:
            raise ValueError(f"concat_floes: densities differ ({p.density} vs {dens})")
    kw: dict[str, Any] = {
        name: np.concatenate([getattr(p, name) for p in parts]) for name in PER_FLOE
    }
    counts = np.concatenate([np.diff(p.offsets) for p in parts])
    offsets = np.zeros(counts.size + 1, dtype=np.int64)
    np.cumsum(counts, out=offsets[1:])
    body = np.concatenate([p.body_verts for p in parts], axis=0)
    return FloeSet(offsets=offsets, body_verts=body, density=dens, **kw)


def sort_by_gid(floes: FloeSet) -> FloeSet:
    """A copy of ``floes`` sorted by gid (stable)."""
    return floes.take(np.argsort(floes.gid, kind="stable"))


def _check_exact(name: str, a: np.ndarray) -> None:
    if a.size and np.abs(a).max() >= _EXACT:
        raise ValueError(f"{name} values must be below 2**53 in magnitude to travel as float64")


def pack_floes(floes: FloeSet, idx: Any = None) -> np.ndarray:
    """One float64 buffer holding floes ``idx`` (int array or bool mask; all when None).

    Layout in the module docstring; undone bitwise by :func:`unpack_floes`.
    """
    sub = floes if idx is None else floes.take(idx)
    n, nv = sub.n, len(sub.body_verts)
    buf = np.empty(2 + (len(PER_FLOE) + 1) * n + 2 * nv)
    buf[0], buf[1] = n, nv
    pos = 2
    for name in PER_FLOE:
        a = getattr(sub, name)
        if name in _INT:
            _check_exact(name, a)
        buf[pos : pos + n] = a
        pos += n
    buf[pos : pos + n] = np.diff(sub.offsets)
    pos += n
    buf[pos:] = sub.body_verts.reshape(-1)
    return buf


def unpack_floes(buf: np.ndarray, density: float) -> FloeSet:
    """The FloeSet packed in ``buf`` by :func:`pack_floes`, with ``density`` (kg/m^3)."""
    buf = np.asarray(buf, dtype=np.float64)
    if buf.size < 2:
        raise ValueError("floe buffer too short for its header")
    n, nv = int(buf[0]), int(buf[1])
    size = 2 + (len(PER_FLOE) + 1) * n + 2 * nv
    if n < 0 or nv < 0 or buf.size != size:
        raise ValueError(f"floe buffer of {buf.size} values does not hold {n} floes, {nv} vertices")
    kw: dict[str, Any] = {}
    pos = 2
    for name in PER_FLOE:
        a = buf[pos : pos + n]
        kw[name] = a.astype(np.int64) if name in _INT else a.copy()
        pos += n
    offsets = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(buf[pos : pos + n].astype(np.int64), out=offsets[1:])
    pos += n
    body = buf[pos:].reshape(nv, 2).copy()
    return FloeSet(offsets=offsets, body_verts=body, density=density, **kw)


# ---- pair-state rows ---------------------------------------------------------------
def _rows(table: ContactTable) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    n = table.n
    return table.key_a[:n], table.key_b[:n], table.state[:n]


def _set_rows(table: ContactTable, ka: np.ndarray, kb: np.ndarray, st: np.ndarray) -> None:
    """Make (ka, kb, st) the rows of ``table`` in place, growing its arrays as needed."""
    m = ka.size
    if m > table.key_a.shape[0]:
        cap = max(m + m // 2, 16)
        ncol = table.state.shape[1]
        table.key_a = np.zeros(cap, dtype=np.int64)
        table.key_b = np.zeros(cap, dtype=np.int64)
        table.state = np.zeros((cap, ncol))
        if hasattr(table, "_spare_state"):
            table._spare_state = np.zeros((cap, ncol))
    table.key_a[:m] = ka
    table.key_b[:m] = kb
    table.state[:m] = st
    table.n = m


def _merge_rows(
    table: ContactTable, parts: list[tuple[np.ndarray, np.ndarray, np.ndarray]]
) -> None:
    """Merge received rows into ``table``: sorted by (key_a, key_b), existing rows win."""
    if not parts:
        return
    ka0, kb0, st0 = _rows(table)
    ka = np.concatenate([ka0] + [p[0] for p in parts])
    kb = np.concatenate([kb0] + [p[1] for p in parts])
    st = np.concatenate([st0] + [p[2] for p in parts], axis=0)
    order = np.lexsort((kb, ka))  # stable: the table's own copy comes first
    ka, kb, st = ka[order], kb[order], st[order]
    keep = np.ones(ka.size, dtype=bool)
    keep[1:] = (ka[1:] != ka[:-1]) | (kb[1:] != kb[:-1])
    _set_rows(table, ka[keep].copy(), kb[keep].copy(), st[keep].copy())


def _normalise_tables(tables: Any) -> list[tuple[ContactTable, bool]]:
    out = []
    for t in tables or ():
        if isinstance(t, tuple):
            out.append((t[0], bool(t[1])))
        else:
            out.append((t, False))
    return out


class FloeExchange:
    """Neighbour-to-neighbour floe exchange over ``comm`` for ``decomposition``.

    ``halo`` (m): ghost distance, 2 R_max + skin. The constructor checks the
    decomposition with :func:`~pdem.parallel.decomposition.validate` (so every
    ghost comes from a grid neighbour) and that it has one subdomain per rank,
    and duplicates ``comm`` (collective: every rank must construct it).
    ``n_total``: global floe count, for :meth:`count_check`.
    """

    def __init__(
        self,
        comm: Any,
        decomposition: Decomposition,
        halo: float,
        n_total: int | None = None,
    ) -> None:
        validate(decomposition, halo)
        if decomposition.n_ranks != comm.Get_size():
            raise ValueError(
                f"decomposition has {decomposition.n_ranks} subdomains but the "
                f"communicator has {comm.Get_size()} ranks"
            )
        self.comm = comm.Dup()
        self.rank = self.comm.Get_rank()
        self.decomposition = decomposition
        self.halo = float(halo)
        self.n_total = None if n_total is None else int(n_total)
        self.neighbours = decomposition.neighbours(self.rank, self.halo)
        self._ints: dict[str, np.ndarray] = {}  # int64 work arrays (_work)
        self.reset_traffic()
        self.reset_view()

    def reset_traffic(self) -> None:
        """Zero the sent-message counters: ``traffic[kind] = [messages, bytes]`` this
        rank sent since, per kind ("ghost", "migrate", "view": neighbour messages,
        the leading 8-byte flag included; "alltoall": a re-cut's migration, one message
        per other rank, payload only). Integer adds per exchange, not per floe."""
        self.traffic: dict[str, list[int]] = {
            k: [0, 0] for k in ("ghost", "migrate", "view", "alltoall")}

    def reset_view(self) -> None:
        """Forget the cached local view (the next :meth:`view` sends everything)."""
        self._sent: dict[int, np.ndarray] = {}  # gids last sent to each neighbour
        self._parts: dict[int, FloeSet] = {}  # ghosts last received from each
        self._view: FloeSet | None = None
        self._view_owned: FloeSet | None = None
        self._mask = np.zeros(0, dtype=np.int8)
        self._pos: dict[int, np.ndarray] = {}  # rank (own: self.rank) -> rows of view

    def geometry_changed(self) -> None:
        """Some owned floes changed shape (pdem.ridging): the next :meth:`view` sends
        every neighbour full floe records and rebuilds this rank's view."""
        self._sent.clear()
        self._view_owned = None

    def redecompose(self, decomposition: Decomposition) -> None:
        """Use new cuts from now on (the next ``migrate`` moves floes to their new owners)."""
        validate(decomposition, self.halo)
        if decomposition.n_ranks != self.comm.Get_size():
            raise ValueError("redecompose: the new decomposition has another rank count")
        self.decomposition = decomposition
        self.neighbours = decomposition.neighbours(self.rank, self.halo)
        self.reset_view()

    def close(self) -> None:
        """Free the duplicated communicator (collective)."""
        if self.comm != MPI.COMM_NULL:
            self.comm.Free()

    # ---- communication core ----------------------------------------------------------
    def _exchange(
        self, send: dict[int, np.ndarray], tag: int, flag: int = 0
    ) -> tuple[dict[int, np.ndarray], dict[int, int]]:
        """Send ``send[nbr]`` (float64, may be empty or missing) to every neighbour and
        receive theirs, in one message each way: ``[flag, payload...]``, its length
        read by a probe. ``flag`` (a small integer) travels first. Returns (buffers,
        flags) by neighbour; every send completes before the return, so no message
        is left pending."""
        comm, nbrs = self.comm, self.neighbours
        out = {}
        for r in nbrs:
            body = send.get(r)
            n = 0 if body is None else body.size
            buf = np.empty(1 + n)
            buf[0] = flag
            if n:
                buf[1:] = body
            out[r] = buf
        reqs = [comm.Isend(out[r], dest=r, tag=tag) for r in nbrs]
        recv, flags = {}, {}
        status = MPI.Status()
        for r in nbrs:  # probe for the length, then receive (neighbour order)
            comm.Probe(source=r, tag=tag, status=status)
            buf = np.empty(status.Get_count(MPI.DOUBLE))
            comm.Recv(buf, source=r, tag=tag)
            flags[r] = int(buf[0])
            recv[r] = buf[1:]
        MPI.Request.Waitall(reqs)
        count = self.traffic[_KIND[tag]]
        count[0] += len(nbrs)
        count[1] += 8 * sum(out[r].size for r in nbrs)
        return recv, flags

    # ---- operations --------------------------------------------------------------------
    def scatter_initial(self, global_floes: FloeSet) -> FloeSet:
        """This rank's owned floes of ``global_floes`` (identical on every rank), by gid.

        No communication."""
        own = self.decomposition.owner(global_floes.x, global_floes.y) == self.rank
        return sort_by_gid(global_floes.take(own))

    def migrate(self, owned: FloeSet, tables: Any = None, anywhere: bool = False,
                dest: np.ndarray | None = None) -> FloeSet:
        """Send floes whose centroid now lies in another subdomain to that rank.

        ``tables``: a list of :class:`ContactTable` or of ``(table, key_b_is_wall)``
        pairs; rows involving a migrating floe go with it and are merged into the
        receiver's table of the same index, in place (rule in the module
        docstring). Returns the new owned FloeSet sorted by gid.

        Raises ``RuntimeError`` when a floe's new owner is not a grid neighbour
        ("moved farther than one subdomain in one step"); that rank still
        completes its exchange with its neighbours (sending nothing), and those
        neighbours raise too, so no rank is left waiting on it.

        ``anywhere=True`` (after a re-cut, when floes may change owner by more
        than one subdomain): every rank may send to every rank, through one
        collective ``alltoall``; used only on rebalance steps. ``dest``: the
        owner of each floe (:meth:`Decomposition.owner`) when the caller has it.
        """
        tabs = _normalise_tables(tables)
        if dest is None:
            dest = self.decomposition.owner(owned.x, owned.y)
        leaving = dest != self.rank
        peers = ([r for r in range(self.comm.Get_size()) if r != self.rank] if anywhere
                 else self.neighbours)
        bad = leaving & ~np.isin(dest, peers)
        error = None
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            error = (
                f"floe gid {int(owned.gid[i])} moved from rank {self.rank} to rank "
                f"{int(dest[i])}: moved farther than one subdomain in one step "
                f"(smaller time step, or larger subdomains)"
            )
        send: dict[int, np.ndarray] = {}
        if error is None:
            for r in peers:
                sel = np.flatnonzero(dest == r)
                if sel.size == 0:
                    continue
                gids = owned.gid[sel]
                pieces = [pack_floes(owned, sel)]
                pieces.insert(0, np.array([pieces[0].size], dtype=np.float64))
                for table, wall in tabs:
                    ka, kb, st = _rows(table)
                    m = np.isin(ka, gids)
                    if not wall:
                        m |= np.isin(kb, gids)
                    _check_exact("contact key", ka[m])
                    _check_exact("contact key", kb[m])
                    pieces += [
                        np.array([m.sum(), st.shape[1]], dtype=np.float64),
                        ka[m].astype(np.float64),
                        kb[m].astype(np.float64),
                        st[m].reshape(-1),
                    ]
                send[r] = np.concatenate(pieces)
        if anywhere:
            out = [send.get(r, np.zeros(0)) for r in range(self.comm.Get_size())]
            got = self.comm.alltoall(out)
            count = self.traffic["alltoall"]
            count[0] += self.comm.Get_size() - 1
            count[1] += 8 * sum(o.size for r, o in enumerate(out) if r != self.rank)
            recv = {r: np.asarray(got[r], dtype=np.float64) for r in peers}
            flags = {r: 0 for r in peers}
        else:
            recv, flags = self._exchange(send, _TAG_MIGRATE, flag=int(error is not None))
        if error is not None:
            raise RuntimeError(error)
        failed = [r for r in peers if flags[r]]
        if failed:
            raise RuntimeError(
                f"rank {self.rank}: neighbour rank {failed[0]} has a floe that moved "
                f"farther than one subdomain in one step"
            )
        if not leaving.any() and all(recv[r].size == 0 for r in peers):
            return owned  # nothing moved: keep the arrays (no copy, no re-sort)
        parts = [owned.take(~leaving)]
        rows: list[list[tuple[np.ndarray, np.ndarray, np.ndarray]]] = [[] for _ in tabs]
        for r in peers:
            buf = recv[r]
            if buf.size == 0:
                continue
            nf = int(buf[0])
            parts.append(unpack_floes(buf[1 : 1 + nf], owned.density))
            pos = 1 + nf
            for k in range(len(tabs)):
                m, ncol = int(buf[pos]), int(buf[pos + 1])
                pos += 2
                ka = buf[pos : pos + m].astype(np.int64)
                kb = buf[pos + m : pos + 2 * m].astype(np.int64)
                st = buf[pos + 2 * m : pos + 2 * m + m * ncol].reshape(m, ncol)
                pos += 2 * m + m * ncol
                if m:
                    rows[k].append((ka, kb, st))
            if pos != buf.size:
                raise RuntimeError(f"migration message from rank {r} has a bad length")
        for (table, _), part in zip(tabs, rows, strict=True):
            _merge_rows(table, part)
        return sort_by_gid(concat_floes(parts))

    def ghosts(self, owned: FloeSet) -> FloeSet:
        """The ghosts of this rank, sorted by gid: every neighbour sends its owned
        floes inside this rank's ghost region. Full refresh (all fields travel)."""
        send = {}
        for r, idx in zip(self.neighbours, self._ghost_rows(owned), strict=True):
            if idx.size:
                send[r] = pack_floes(owned, idx)
        recv, _ = self._exchange(send, _TAG_GHOST)
        parts = [unpack_floes(recv[r], owned.density) for r in self.neighbours if recv[r].size]
        return sort_by_gid(concat_floes(parts, density=owned.density))

    def view(self, owned: FloeSet) -> tuple[FloeSet, np.ndarray]:
        """The local view, owned floes and ghosts sorted by gid, and an int8 mask of
        the owned: what ``local_view(owned, ghosts(owned))`` gives, bit for bit, but
        incremental. A neighbour whose ghost selection (the gids it would send) is
        the one it sent last step sends only the six state arrays (STATE); when all
        do and this rank's owned FloeSet is the same object as last step (no
        migration), the cached view's state is overwritten in place and nothing
        else is built. A floe's geometry changes only through ridging into thickness
        (pdem.ridging), which calls :meth:`geometry_changed` first."""
        send = {}
        for r, idx in zip(self.neighbours, self._ghost_rows(owned), strict=True):
            gids = owned.gid[idx]
            last = self._sent.get(r)
            if last is not None and np.array_equal(gids, last):
                send[r] = np.concatenate([[0.0]] + [getattr(owned, k)[idx] for k in STATE])
            else:
                send[r] = np.concatenate([[1.0], pack_floes(owned, idx)])
                self._sent[r] = gids
        recv, _ = self._exchange(send, _TAG_VIEW)
        full = False
        for r in self.neighbours:
            buf = recv[r]
            if buf[0] == 1.0 or r not in self._parts:
                self._parts[r] = unpack_floes(buf[1:], owned.density)
                full = True
            else:
                part = self._parts[r]
                state = buf[1:].reshape(len(STATE), part.n)
                for k, name in enumerate(STATE):
                    getattr(part, name)[:] = state[k]
        if full or owned is not self._view_owned or self._view is None:
            self._rebuild_view(owned)
            return self._view, self._mask
        v = self._view
        for name in STATE:
            a = getattr(v, name)
            a[self._pos[self.rank]] = getattr(owned, name)
            for r in self.neighbours:
                a[self._pos[r]] = getattr(self._parts[r], name)
        return v, self._mask

    def owners(self, owned: FloeSet) -> np.ndarray:
        """The owner of each of ``owned``'s centroids (:meth:`Decomposition.owner`), in a
        work array of this exchange (valid until the next call)."""
        return self.decomposition.owner(owned.x, owned.y, out=self._work("dest", owned.n))

    def _ghost_rows(self, owned: FloeSet) -> list[np.ndarray]:
        """Per neighbour, the rows of ``owned`` in its ghost region (in order)."""
        n, k = owned.n, len(self.neighbours)
        rows = self._work("rows", k * n).reshape(k, n) if n else np.zeros((k, 0), np.int64)
        dest = self.decomposition.owner(owned.x, owned.y, out=self._work("view_dest", n))
        return self.decomposition.ghost_rows(self.neighbours, owned.x, owned.y, self.halo,
                                             dest, self._work("counts", k), rows)

    def _work(self, name: str, n: int) -> np.ndarray:
        """An int64 work array of n entries (grown by an eighth, never shrunk)."""
        a = self._ints.get(name)
        if a is None or a.size < n:
            a = np.empty(n + n // 8 + 1, dtype=np.int64)
            self._ints[name] = a
        return a[:n]

    def _rebuild_view(self, owned: FloeSet) -> None:
        """Concatenate owned floes and every neighbour's ghosts, sort by gid, and keep
        where each source's floes landed."""
        sources = [self.rank, *self.neighbours]
        parts = [owned] + [self._parts[r] for r in self.neighbours]
        both = concat_floes(parts, density=owned.density)
        order = np.argsort(both.gid, kind="stable")
        where = np.empty_like(order)
        where[order] = np.arange(len(order))
        starts = np.cumsum([0] + [p.n for p in parts])
        self._pos = {r: where[starts[k] : starts[k + 1]] for k, r in enumerate(sources)}
        self._view = both.take(order)
        self._mask = np.zeros(both.n, dtype=np.int8)
        self._mask[self._pos[self.rank]] = 1
        self._view_owned = owned

    @staticmethod
    def local_view(owned: FloeSet, ghosts: FloeSet) -> tuple[FloeSet, np.ndarray]:
        """Owned and ghost floes merged and sorted by gid, and a bool mask of the owned."""
        both = concat_floes([owned, ghosts])
        is_owned = np.zeros(both.n, dtype=bool)
        is_owned[: owned.n] = True
        order = np.argsort(both.gid, kind="stable")
        return both.take(order), is_owned[order]

    def count_check(self, owned: FloeSet) -> None:
        """Debug check (collective, not neighbour-only): the global owned count equals
        ``n_total`` when given, local gids are sorted and unique, every owned floe
        lies in this rank's subdomain, and no gid is owned by two ranks (an allreduce
        of a per-gid count array, O(max gid) memory: debug use only).
        Raises ``RuntimeError`` on every rank when any check fails."""
        comm = self.comm
        problems = []
        if owned.n and not (np.diff(owned.gid) > 0).all():
            problems.append(f"rank {self.rank}: owned gids not sorted and unique")
        wrong = self.decomposition.owner(owned.x, owned.y) != self.rank
        if wrong.any():
            problems.append(
                f"rank {self.rank}: floe gid {int(owned.gid[wrong][0])} lies outside its subdomain"
            )
        total = comm.allreduce(owned.n, op=MPI.SUM)
        if self.n_total is not None and total != self.n_total:
            problems.append(f"{total} floes owned in all, expected {self.n_total}")
        top = comm.allreduce(int(owned.gid.max()) if owned.n else -1, op=MPI.MAX)
        counts = np.bincount(owned.gid, minlength=top + 1).astype(np.int64)
        glob = np.zeros_like(counts)
        comm.Allreduce(counts, glob, op=MPI.SUM)
        twice = np.flatnonzero(glob > 1)
        if twice.size:
            problems.append(f"gid {int(twice[0])} owned by {int(glob[twice[0]])} ranks")
        problems = comm.allreduce(problems, op=MPI.SUM)
        if problems:
            raise RuntimeError("floe count check failed: " + "; ".join(problems))
