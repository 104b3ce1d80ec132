"""Breakable floes: the floes that a grain's intact bonds make (connected components).

One kernel: union-find over the intact bonds of the whole run, labelling every grain
by the smallest global id of its component, so the labels are the same whichever rank
computes them (docs/lifecycle.md, "Breakable floes").
"""

from numba import njit


@njit(cache=True)
def _root(parent, i):
    while parent[i] != i:
        parent[i] = parent[parent[i]]  # path halving
        i = parent[i]
    return i


@njit(cache=True)
def component_labels(n, gid_a, gid_b, intact, out):
    """Label each of the n grains (global ids 0..n-1) with the smallest global id of
    its connected component over the bonds k with intact[k] != 0 joining gid_a[k] and
    gid_b[k]; out (n,) int64 receives the labels. Returns the number of components."""
    for i in range(n):
        out[i] = i
    for k in range(len(gid_a)):
        if intact[k] == 0:
            continue
        ra = _root(out, gid_a[k])
        rb = _root(out, gid_b[k])
        if ra < rb:
            out[rb] = ra  # the smaller id stays the root: the root is the component's minimum
        elif rb < ra:
            out[ra] = rb
    count = 0
    for i in range(n):
        r = _root(out, i)
        out[i] = r
        if r == i:
            count += 1
    return count

