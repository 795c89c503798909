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
def dijkstra(indptr, indices, data, n, source):
    """Distances and predecessors from ``source`` (``graph.Graph.dijkstra``)."""
    dist = np.full(n, np.inf)
    pred = np.full(n, UNREACHED, dtype=np.int32)
    cap = len(indices) + 1  # one entry per improvement at most, and the source's
    hd = np.empty(cap)
    hv = np.empty(cap, dtype=np.int64)
    size = 0
    dist[source] = 0.0
    hd[0] = 0.0
    hv[0] = source
    size = 1
    while size > 0:
        d = hd[0]
        v = hv[0]
        size -= 1
        if size > 0:  # the last entry sifted down from the root
            ld = hd[size]
            lv = hv[size]
            i = 0
            while True:
                c = 2 * i + 1
                if c >= size:
                    break
                if c + 1 < size and _before(hd[c + 1], hv[c + 1], hd[c], hv[c]):
                    c += 1
                if _before(hd[c], hv[c], ld, lv):
                    hd[i] = hd[c]
                    hv[i] = hv[c]
                    i = c
                else:
                    break
            hd[i] = ld
            hv[i] = lv
        if dist[v] < d:
            continue
        for j in range(indptr[v], indptr[v + 1]):
            w = indices[j]
            dw = d + data[j]
            if dist[w] > dw:
                dist[w] = dw
                pred[w] = v
                i = size  # sift the new entry up
                size += 1
                while i > 0:
                    p = (i - 1) // 2
                    if _before(dw, w, hd[p], hv[p]):
                        hd[i] = hd[p]
                        hv[i] = hv[p]
                        i = p
                    else:
                        break
                hd[i] = dw
                hv[i] = w
    return dist, pred


@njit(cache=True)
def components(indptr, indices, n):
    """Pieces, edges taken both ways, numbered by their lowest node (``Graph.components``)."""
    m = len(indices)
    # the edges arriving at each node: the reverse graph's compressed rows
    rptr = np.zeros(n + 1, dtype=np.int64)
    for j in range(m):
        rptr[indices[j] + 1] += 1
    for v in range(n):
        rptr[v + 1] += rptr[v]
    fill = rptr[:-1].copy()
    rsrc = np.empty(m, dtype=np.int64)
    for v in range(n):
        for j in range(indptr[v], indptr[v + 1]):
            w = indices[j]
            rsrc[fill[w]] = v
            fill[w] += 1
    labels = np.full(n, -1, dtype=np.int32)
    stack = np.empty(n, dtype=np.int64)
    count = 0
    for seed in range(n):
        if labels[seed] >= 0:
            continue
        labels[seed] = count
        top = 0
        stack[0] = seed
        top = 1
        while top > 0:
            top -= 1
            v = stack[top]
            for j in range(indptr[v], indptr[v + 1]):
                w = indices[j]
                if labels[w] < 0:
                    labels[w] = count
                    stack[top] = w
                    top += 1
            for j in range(rptr[v], rptr[v + 1]):
                w = rsrc[j]
                if labels[w] < 0:
                    labels[w] = count
                    stack[top] = w
                    top += 1
        count += 1
    return count, labels
