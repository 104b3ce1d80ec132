"""Pair tables: contacts keyed by (global id A, global id B), A < B, kept sorted.

Persistent pair state (ridged volume, tangential displacement) is carried
from one step's table to the next by a merge of two sorted key lists: no
dictionaries, and the same order on every rank.
"""

from numba import njit

from pdem.kernels.contact import NCOL

#: Pair keys (global floe ids, wall or land-piece indices) lie in [0, 2^KEY_BITS), so
#: that a key (a, b) packs into one int64, a 2^32 + b, ordered as the pair: the merges
#: below compare one integer a step instead of two (same matches, 2.4x faster
#: mark_pairs at 16,000 floes). A candidate key outside that range is an error.
KEY_BITS = 31
_END = (1 << 63) - 1  # above every packed key (< 2^63 - 2^31): the end of a table


@njit(inline="always")
def _packed(a, b):
    """The key (a, b) as one int64 ordered as the pair (a, b in [0, 2^KEY_BITS))."""
    return (a << 32) + b


@njit(inline="always")
def _row_key(key_a, key_b, k, n):
    """Packed key of table row k, or _END past the table's n rows."""
    return _packed(key_a[k], key_b[k]) if k < n else _END


@njit(cache=True)
def _check_keys(wide):
    """Raise when a key seen (wide: the OR of them all) is outside [0, 2^KEY_BITS)."""
    if wide >> KEY_BITS:
        raise ValueError("pair keys (global floe ids, wall and land-piece indices) must lie "
                         "in [0, 2**31)")


@njit(cache=True)
def orient_pairs(gid, pi, pj, n):
    """Swap pairs so that gid[pi] < gid[pj]; returns True when the pairs are then
    sorted by (gid[pi], gid[pj])."""
    ordered = True
    pa = -1
    pb = -1
    for p in range(n):
        if gid[pi[p]] > gid[pj[p]]:
            t = pi[p]
            pi[p] = pj[p]
            pj[p] = t
        ga = gid[pi[p]]
        gb = gid[pj[p]]
        if ga < pa or (ga == pa and gb < pb):
            ordered = False
        pa = ga
        pb = gb
    return ordered


@njit(cache=True)
def compact_contacts(pi, pj, npairs, overlap_count, geom, gid, key_b_is_wall,
                     ia, ib, ga, gb, cgeom):
    """Keep the pairs with positive overlap: local ids ia, ib, keys ga, gb and their
    geometry rows. key_b_is_wall: B is a wall index (key gb = wall index, ib = -1).
    geom, cgeom None: the ids and keys only (rows already compact: pair_geometry's
    compact mode). Returns the number kept (the outputs must hold the rows with a
    non-zero count; rows past the count may be written). Every pair is written to row
    k, which moves on only for a kept pair: no branch on the overlap (twice as fast)."""
    k = 0
    room = min(ia.shape[0], ib.shape[0], ga.shape[0], gb.shape[0])
    if cgeom is not None:
        room = min(room, cgeom.shape[0])
    for p in range(npairs):
        if k < room:
            i = pi[p]
            j = pj[p]
            ia[k] = i
            ga[k] = gid[i]
            if key_b_is_wall:
                ib[k] = -1
                gb[k] = j
            else:
                ib[k] = j
                gb[k] = gid[j]
            if cgeom is not None:
                for c in range(NCOL):
                    cgeom[k, c] = geom[p, c]
        k += overlap_count[p] != 0
    return k


@njit(cache=True)
def carry_state(old_a, old_b, old_state, nold, new_a, new_b, nnew, state):
    """state[k, :] = the old row with the same key (new_a[k], new_b[k]), or zeros.

    Both key lists sorted by (a, b). Returns the number of contacts carried over.
    """
    ncol = state.shape[1]
    j = 0
    kept = 0
    wide = 0
    old = _row_key(old_a, old_b, j, nold)
    for k in range(nnew):
        wide |= new_a[k] | new_b[k]
        key = _packed(new_a[k], new_b[k])
        while old < key:
            j += 1
            old = _row_key(old_a, old_b, j, nold)
        if old == key:
            for c in range(ncol):
                state[k, c] = old_state[j, c]
            kept += 1
        else:
            for c in range(ncol):
                state[k, c] = 0.0
    _check_keys(wide)
    return kept


@njit(cache=True)
def wall_candidates(n, x, y, r, wall_px, wall_py, wall_nx, wall_ny, owned, out_f, out_w):
    """Owned floes (owned[f] != 0) whose bounding circle reaches a wall's half-plane,
    as (floe, wall) pairs in floe-then-wall order; returns the count. As many as fit are
    written: a count above the outputs' length asks for a call with that room."""
    k = 0
    nw = wall_px.shape[0]
    room = out_f.shape[0]
    for f in range(n):
        if owned[f] == 0:
            continue
        for w in range(nw):
            d = (x[f] - wall_px[w]) * wall_nx[w] + (y[f] - wall_py[w]) * wall_ny[w]
            if d + r[f] >= 0.0:
                if k < room:
                    out_f[k] = f
                    out_w[k] = w
                k += 1
    return k



@njit(cache=True)
def keep_owned_pairs(pi, pj, npairs, owned):
    """Compact the pairs in place to those with at least one owned floe (owned[i] != 0);
    returns their number. Order is kept."""
    k = 0
    for p in range(npairs):
        if owned[pi[p]] != 0 or owned[pj[p]] != 0:
            pi[k] = pi[p]
            pj[k] = pj[p]
            k += 1
    return k


@njit(cache=True)
def count_separated(sep, npairs):
    """The number of pairs with a separating edge (sep[p] >= 0): the rows of
    collect_separated's table."""
    k = 0
    for p in range(npairs):
        if sep[p] >= 0:
            k += 1
    return k


@njit(cache=True)
def mark_pairs(gid, pi, pj, npairs, key_a, key_b, nold, known, sep_a, sep_b, code, nsep,
               sep_in):
    """For each pair p (oriented, sorted by global ids): known[p] = 1 when it is in the
    sorted contact table key_a, key_b[:nold] (the last step's contacts), else 0;
    sep_in[p] = its edge code in the sorted separating-edge table sep_a, sep_b,
    code[:nsep], or -1. One pass, the two merge joins advanced together and written
    out: a helper returning (row, found) cost three times as much (1.9 against 0.66 ms
    a step at 16,000 floes). Keys packed (_packed), a matched row passed at once (the
    loops then rarely run: the tables hold last step's candidates)."""
    k = 0
    q = 0
    wide = 0
    for p in range(npairs):
        a = gid[pi[p]]
        b = gid[pj[p]]
        wide |= a | b
        key = _packed(a, b)
        old = _row_key(key_a, key_b, k, nold)
        while old < key:
            k += 1
            old = _row_key(key_a, key_b, k, nold)
        hit = old == key
        known[p] = hit
        k += hit
        sep = _row_key(sep_a, sep_b, q, nsep)
        while sep < key:
            q += 1
            sep = _row_key(sep_a, sep_b, q, nsep)
        found = sep == key
        edge = code[q] if q < nsep else -1
        sep_in[p] = edge if found else -1
        q += found
    _check_keys(wide)


@njit(cache=True)
def collect_separated(gid, pi, pj, npairs, sep, key_a, key_b, code):
    """The pairs (oriented, sorted by global ids) with a separating edge sep[p] >= 0 into
    the sorted table key_a, key_b, code; returns its length (rows past it may be
    written: every pair goes to row k, which moves on only for a kept one)."""
    k = 0
    room = min(key_a.shape[0], key_b.shape[0], code.shape[0])
    for p in range(npairs):
        if k < room:
            key_a[k] = gid[pi[p]]
            key_b[k] = gid[pj[p]]
            code[k] = sep[p]
        k += sep[p] >= 0
    return k
