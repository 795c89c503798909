""":mod:`~teachingbot_cli.characters.graph`'s shortest paths and pieces compiled (numba), used
where numba is loaded already — the study's process, which measures every simulated writing;
``tb characters extract`` does not load numba and runs the plain Python of ``graph``.

The same results as ``graph`` bit for bit (tested): nodes leave the queue in the order of
their distance and, at equal distance, the highest index first (a key ordering with no two
keys alike, so any correct priority queue pops in that order); edges are scanned in the order
of their columns and the first of equally short ways kept; pieces are numbered by their lowest
node.
"""

from __future__ import annotations

import numpy as np
from numba import njit

UNREACHED = -9999


@njit(cache=True, inline="always")
def _before(d1, v1, d2, v2):
    return d1 < d2 or (d1 == d2 and v1 > v2)


@njit(cache=True)
def _place(hd, hv, i, d, v, size):
    """Put the entry (d, v) into the heap's hole at ``i``: up past the parents it comes before,
    then down past the children that come before it (one of the two moves is empty)."""
    while i > 0:
        p = (i - 1) // 2
        if not _before(d, v, hd[p], hv[p]):
            break
        hd[i] = hd[p]
        hv[i] = hv[p]
        i = p
    while True:
        c = 2 * i + 1
        if c >= size:
            break
        if c + 1 < size and _before(hd[c + 1], hv[c + 1], hd[c], hv[c]):
            c += 1
        if not _before(hd[c], hv[c], d, v):
            break
        hd[i] = hd[c]
        hv[i] = hv[c]
        i = c
    hd[i] = d
    hv[i] = v


@njit(cache=True)
def dijkstra(indptr, indices, data, n, source):
    """Distances and predecessors from ``source`` (``graph.Graph.dijkstra``)."""
    dist = np.full(n, np.inf)
    pred = np.full(n, UNREACHED, dtype=np.int32)
    cap = len(indices) + 1  # one entry per improvement at most, and the source's
    hd = np.empty(cap)
    hv = np.empty(cap, dtype=np.int64)
    dist[source] = 0.0
    hd[0] = 0.0
    hv[0] = source
    size = 1
    while size > 0:
        d = hd[0]
        v = hv[0]
        size -= 1
        if size > 0:  # the last entry into the root's hole
            _place(hd, hv, 0, hd[size], hv[size], size)
        if dist[v] < d:
            continue  # reached by a shorter way after this entry was queued
        for j in range(indptr[v], indptr[v + 1]):
            w = indices[j]
            dw = d + data[j]
            if dist[w] > dw:
                dist[w] = dw
                pred[w] = v
                size += 1
                _place(hd, hv, size - 1, dw, w, size)  # a new leaf
    return dist, pred


@njit(cache=True)
def components(indptr, indices, n):
    """Pieces, edges taken both ways, numbered by their lowest node (``Graph.components``)."""
    # every node's neighbours either way: its own edges' heads and the tails of those
    # arriving at it, as compressed rows
    bptr = np.zeros(n + 1, dtype=np.int64)
    for v in range(n):
        for j in range(indptr[v], indptr[v + 1]):
            bptr[v + 1] += 1
            bptr[indices[j] + 1] += 1
    for v in range(n):
        bptr[v + 1] += bptr[v]
    fill = bptr[:-1].copy()
    both = np.empty(bptr[n], dtype=np.int64)
    for v in range(n):
        for j in range(indptr[v], indptr[v + 1]):
            w = indices[j]
            both[fill[v]] = w
            fill[v] += 1
            both[fill[w]] = v
            fill[w] += 1
    labels = np.full(n, -1, dtype=np.int32)
    stack = np.empty(n, dtype=np.int64)
    count = 0
    for seed in range(n):
        if labels[seed] >= 0:
            continue
        labels[seed] = count
        stack[0] = seed
        top = 1
        while top > 0:
            top -= 1
            v = stack[top]
            for j in range(bptr[v], bptr[v + 1]):
                w = both[j]
                if labels[w] < 0:
                    labels[w] = count
                    stack[top] = w
                    top += 1
        count += 1
    return count, labels
