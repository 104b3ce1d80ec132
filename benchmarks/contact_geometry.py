"""Speed of contact detection on packed Voronoi floe fields (one core).

For a 1,000- and a 16,000-floe field (cells jittered and turned a little so
that neighbours overlap, as in a compressed pack) this times, separately:
the broad phase (cell list over bounding circles), GJK on every candidate
pair, exact clipping plus the contact quantities on every candidate pair, and
the full narrow phase (GJK, then clipping of the pairs GJK keeps). It prints
pairs per second, microseconds per candidate pair, and floe-steps per second
of contact detection alone (compare ../shared/PEERS.md).

    .venv/bin/python benchmarks/contact_geometry.py [--sizes 1000 16000] [--repeat 7]
"""

import argparse
import platform
import time

import numpy as np
from fields import packed_floes

from pdem.contact import CellList
from pdem.kernels.contact import NCOL, gjk_pairs, pair_geometry


def best_time(fn, repeat: int) -> float:
    """Fastest of ``repeat`` calls (s): the least disturbed by other work on a shared machine."""
    fn()  # compile and warm caches
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.min(times))


def bench(n: int, repeat: int) -> dict:
    floes = packed_floes(n, speed=0.0)
    verts = floes.world_vertices()
    cells = CellList()
    pi, pj = cells.pairs(floes.x, floes.y, floes.radius)
    pi, pj = pi.copy(), pj.copy()
    npairs = len(pi)
    hit = np.zeros(npairs, dtype=np.int64)
    out = np.zeros((npairs, NCOL))
    cnt = np.zeros(npairs, dtype=np.int64)
    f = floes

    def broad():
        cells.pairs(f.x, f.y, f.radius)

    def gjk():
        gjk_pairs(f.offsets, verts, f.x, f.y, pi, pj, npairs, hit)

    def clip():
        pair_geometry(f.offsets, verts, f.x, f.y, f.u, f.v, f.omega, f.h, pi, pj, npairs,
                      False, out, cnt)

    def narrow():
        return pair_geometry(f.offsets, verts, f.x, f.y, f.u, f.v, f.omega, f.h, pi, pj,
                             npairs, True, out, cnt)

    t_broad = best_time(broad, repeat)
    t_gjk = best_time(gjk, repeat)
    t_clip = best_time(clip, repeat)
    t_narrow = best_time(narrow, repeat)
    return dict(n=n, pairs=npairs, hits=int(hit.sum()), contacts=int(narrow()),
                broad=t_broad, gjk=t_gjk, clip=t_clip, narrow=t_narrow)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1000, 16000])
    ap.add_argument("--repeat", type=int, default=15)
    args = ap.parse_args()
    print(f"machine: {platform.machine()} {platform.processor() or ''}, one core, "
          f"best of {args.repeat}")
    rows = [bench(n, args.repeat) for n in args.sizes]
    print(f"{'floes':>7} {'pairs':>7} {'GJK hits':>8} {'contacts':>8} | "
          f"{'stage':<8} {'pairs/s':>10} {'us/pair':>8} {'floe-steps/s':>13}")
    for r in rows:
        for stage in ("broad", "gjk", "clip", "narrow"):
            t = r[stage]
            print(f"{r['n']:>7} {r['pairs']:>7} {r['hits']:>8} {r['contacts']:>8} | "
                  f"{stage:<8} {r['pairs'] / t:>10.3g} {1e6 * t / r['pairs']:>8.3f} "
                  f"{r['n'] / t:>13.3g}")
        total = r["broad"] + r["narrow"]
        print(f"{'':>7} detection total (broad + narrow): {1e3 * total:.3f} ms/step, "
              f"{r['n'] / total:.3g} floe-steps/s")
    if len(rows) >= 2:
        a, b = rows[0], rows[-1]
        print(f"broad phase: {b['n'] / a['n']:.0f}x the floes took "
              f"{b['broad'] / a['broad']:.1f}x the time")


if __name__ == "__main__":
    main()
