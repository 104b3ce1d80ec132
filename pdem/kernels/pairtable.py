"""Pair tables: contacts keyed by (global id A, global id B), A < B, kept sorted.

Persistent pair state (ridged volume, tangential displacement) is carried
from one step's table to the next by a merge of two sorted key lists: no
dictionaries, and the same order on every rank.
"""

from numba import njit

from pdem.kernels.contact import NCOL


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
    non-zero count)."""
    k = 0
    for p in range(npairs):
        if overlap_count[p] == 0:
            continue
        ia[k] = pi[p]
        ga[k] = gid[pi[p]]
        if key_b_is_wall:
            ib[k] = -1
            gb[k] = pj[p]
        else:
            ib[k] = pj[p]
            gb[k] = gid[pj[p]]
        if cgeom is not None:
            for c in range(NCOL):
                cgeom[k, c] = geom[p, c]
        k += 1
    return k


@njit(cache=True)
def carry_state(old_a, old_b, old_state, nold, new_a, new_b, nnew, state):
    """state[k, :] = the old row with the same key (new_a[k], new_b[k]), or zeros.

    Both key lists sorted by (a, b). Returns the number of contacts carried over.
    """
    ncol = state.shape[1]
    j = 0
    kept = 0
    for k in range(nnew):
        a = new_a[k]
        b = new_b[k]
        while j < nold and (old_a[j] < a or (old_a[j] == a and old_b[j] < b)):
            j += 1
        if j < nold and old_a[j] == a and old_b[j] == b:
            for c in range(ncol):
                state[k, c] = old_state[j, c]
            kept += 1
        else:
            for c in range(ncol):
                state[k, c] = 0.0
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
    a step at 16,000 floes)."""
    k = 0
    q = 0
    for p in range(npairs):
        a = gid[pi[p]]
        b = gid[pj[p]]
        while k < nold and (key_a[k] < a or (key_a[k] == a and key_b[k] < b)):
            k += 1
        known[p] = 1 if (k < nold and key_a[k] == a and key_b[k] == b) else 0
        while q < nsep and (sep_a[q] < a or (sep_a[q] == a and sep_b[q] < b)):
            q += 1
        sep_in[p] = code[q] if (q < nsep and sep_a[q] == a and sep_b[q] == b) else -1


@njit(cache=True)
def collect_separated(gid, pi, pj, npairs, sep, key_a, key_b, code):
    """The pairs (oriented, sorted by global ids) with a separating edge sep[p] >= 0 into
    the sorted table key_a, key_b, code; returns its length."""
    k = 0
    for p in range(npairs):
        if sep[p] >= 0:
            key_a[k] = gid[pi[p]]
            key_b[k] = gid[pj[p]]
            code[k] = sep[p]
            k += 1
    return k
