"""The pair-table merges (pdem.kernels.pairtable) against their definitions: dicts of
keys, boolean selections. The kernels pack a key (a, b) into one int64 (KEY_BITS)."""

import numpy as np
import pytest

from pdem.kernels.contact import NCOL
from pdem.kernels.pairtable import (
    KEY_BITS,
    carry_state,
    collect_separated,
    compact_contacts,
    mark_pairs,
)


def sorted_keys(rng, n, top):
    """n distinct keys (a < b) sorted by (a, b), ids below top."""
    a = rng.integers(0, top, size=4 * n)
    b = rng.integers(0, top, size=4 * n)
    keep = a < b
    keys = sorted(set(zip(a[keep].tolist(), b[keep].tolist(), strict=True)))
    keys = [keys[i] for i in sorted(rng.choice(len(keys), size=min(n, len(keys)), replace=False))]
    ka = np.array([k[0] for k in keys], dtype=np.int64)
    kb = np.array([k[1] for k in keys], dtype=np.int64)
    return ka, kb


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("top", [1000, 2**KEY_BITS])  # ids up to the largest allowed
def test_mark_pairs_finds_the_table_rows_of_each_pair(seed, top):
    rng = np.random.default_rng(seed)
    n_floes = 300
    gid = np.sort(rng.choice(top, size=n_floes, replace=False)).astype(np.int64)
    pa, pb = sorted_keys(rng, 400, n_floes)  # local indices, sorted by gid as gid is sorted
    pi, pj = pa.copy(), pb.copy()
    cand = list(zip(gid[pi].tolist(), gid[pj].tolist(), strict=True))
    # tables: some candidates and some pairs that are not candidates (dropped since)
    others = sorted_keys(rng, 80, n_floes)
    extra = list(zip(gid[others[0]].tolist(), gid[others[1]].tolist(), strict=True))
    pick = rng.random(len(cand))
    contacts = sorted({c for c, u in zip(cand, pick, strict=True) if u < 0.4} | set(extra[:40]))
    separated = sorted({c for c, u in zip(cand, pick, strict=True) if 0.4 <= u < 0.7}
                       | set(extra[40:]) - set(contacts))
    code = {k: int(rng.integers(0, 12)) for k in separated}
    ka = np.array([c[0] for c in contacts] + [0], dtype=np.int64)
    kb = np.array([c[1] for c in contacts] + [0], dtype=np.int64)
    sa = np.array([c[0] for c in separated] + [0], dtype=np.int64)
    sb = np.array([c[1] for c in separated] + [0], dtype=np.int64)
    sc = np.array([code[c] for c in separated] + [0], dtype=np.int32)
    known = np.full(len(cand), 7, dtype=np.int8)
    sep_in = np.full(len(cand), 99, dtype=np.int32)
    mark_pairs(gid, pi, pj, len(cand), ka, kb, len(contacts), known, sa, sb, sc,
               len(separated), sep_in)
    cset = set(contacts)
    assert known.tolist() == [int(c in cset) for c in cand]
    assert sep_in.tolist() == [code.get(c, -1) for c in cand]
    # empty tables: nothing known
    mark_pairs(gid, pi, pj, len(cand), ka, kb, 0, known, sa, sb, sc, 0, sep_in)
    assert not known.any() and (sep_in == -1).all()


@pytest.mark.parametrize("seed", range(4))
def test_carry_state_takes_each_rows_state_by_key(seed):
    rng = np.random.default_rng(seed)
    oa, ob = sorted_keys(rng, 200, 500)
    na, nb = sorted_keys(rng, 200, 500)
    # half the new keys continue old ones
    both = sorted(set(zip(na.tolist(), nb.tolist(), strict=True))
                  | set(list(zip(oa.tolist(), ob.tolist(), strict=True))[::2]))
    na = np.array([k[0] for k in both], dtype=np.int64)
    nb = np.array([k[1] for k in both], dtype=np.int64)
    old_state = rng.random((len(oa), 5))
    state = np.full((len(na), 5), -1.0)
    kept = carry_state(oa, ob, old_state, len(oa), na, nb, len(na), state)
    row = {k: i for i, k in enumerate(zip(oa.tolist(), ob.tolist(), strict=True))}
    want = np.array([old_state[row[k]] if k in row else np.zeros(5) for k in both])
    assert kept == sum(k in row for k in both) > 0
    assert state.tobytes() == want.tobytes()


def test_keys_beyond_the_packed_range_are_refused():
    gid = np.array([0, 2**KEY_BITS], dtype=np.int64)
    pi, pj = np.array([0]), np.array([1])
    z = np.zeros(1, dtype=np.int64)
    with pytest.raises(ValueError, match=r"\[0, 2\*\*31\)"):
        mark_pairs(gid, pi, pj, 1, z, z, 0, np.zeros(1, np.int8), z, z,
                   np.zeros(1, np.int32), 0, np.zeros(1, np.int32))
    with pytest.raises(ValueError, match=r"\[0, 2\*\*31\)"):
        carry_state(z, z, np.zeros((1, 5)), 0, np.array([-1]), np.array([3]), 1,
                    np.zeros((1, 5)))


@pytest.mark.parametrize("wall", [False, True])
def test_compact_contacts_keeps_the_overlapping_pairs_in_order(wall):
    rng = np.random.default_rng(3)
    n = 500
    gid = rng.permutation(10 * n)[:n].astype(np.int64)
    pi = rng.integers(0, n, 900)
    pj = rng.integers(0, 4 if wall else n, 900)
    cnt = (rng.random(900) < 0.4).astype(np.int32) * rng.integers(3, 9, 900).astype(np.int32)
    cnt[-1] = 0  # the last pair dropped: rows past the count may be written
    geom = rng.random((900, NCOL))
    keep = cnt != 0
    m = int(keep.sum())
    room = m + 3  # buffers larger than the count, of different sizes
    ia, ib, ga = (np.full(room + d, -9, dtype=np.int64) for d in (0, 1, 2))
    gb = np.full(room, -9, dtype=np.int64)
    cgeom = np.zeros((room, NCOL)) if wall else None
    k = compact_contacts(pi, pj, 900, cnt, geom if wall else None, gid, wall, ia, ib, ga, gb,
                         cgeom)
    assert k == m
    assert ia[:m].tolist() == pi[keep].tolist()
    assert ga[:m].tolist() == gid[pi[keep]].tolist()
    if wall:
        assert ib[:m].tolist() == [-1] * m and gb[:m].tolist() == pj[keep].tolist()
        assert cgeom[:m].tobytes() == geom[keep].tobytes()
    else:
        assert ib[:m].tolist() == pj[keep].tolist()
        assert gb[:m].tolist() == gid[pj[keep]].tolist()
    # exact room: nothing written past it
    tight = [np.full(m, -9, dtype=np.int64) for _ in range(4)]
    assert compact_contacts(pi, pj, 900, cnt, None, gid, False, *tight, None) == m
    assert tight[0].tolist() == pi[keep].tolist()


def test_collect_separated_keeps_the_pairs_with_an_edge():
    rng = np.random.default_rng(5)
    gid = rng.permutation(4000)[:1000].astype(np.int64)
    pi, pj = rng.integers(0, 1000, 700), rng.integers(0, 1000, 700)
    sep = np.where(rng.random(700) < 0.3, rng.integers(0, 12, 700), -1).astype(np.int32)
    keep = sep >= 0
    m = int(keep.sum())
    ka, kb = np.zeros(m, dtype=np.int64), np.zeros(m, dtype=np.int64)
    code = np.zeros(m, dtype=np.int32)
    assert collect_separated(gid, pi, pj, 700, sep, ka, kb, code) == m
    assert ka.tolist() == gid[pi[keep]].tolist() and kb.tolist() == gid[pj[keep]].tolist()
    assert code.tolist() == sep[keep].tolist()
