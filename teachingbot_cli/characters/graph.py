"""Small sparse graphs (a skeleton's pixels, a stroke's path search): compressed rows, shortest
paths and connected pieces, without SciPy.

The graphs here have a few hundred nodes, and a photo's extraction searches them some twenty
times: ``scipy.sparse.csgraph`` would cost a third of a second of every ``tb characters
extract`` call to import (it pulls in ``scipy.sparse.linalg`` and SciPy's array-API layer) and
a tenth of a millisecond of argument checking per call, more than the search itself.

The results are, bit for bit, those of SciPy ≥ 1.16's ``csgraph.dijkstra`` (directed, one
source) and ``csgraph.connected_components`` (undirected) on the same compressed rows — also
which of several equally short paths is returned, so that a writing is traced the same way
whichever version of SciPy is installed (SciPy before 1.16 broke ties by a Fibonacci heap's
order): Dijkstra takes nodes in the order of their distance and, at equal distance, the
highest index first; it scans a node's edges in the order of their columns and keeps the first
of equally short ways to reach a node. Pieces are numbered by their lowest node. Both are
tested against SciPy on graphs full of ties (tests/characters/test_graph.py). Where numba is
loaded already (the study's process) the two run compiled (:mod:`.graph_kernel`), with the
same results.
"""

from __future__ import annotations

import heapq
from functools import cached_property

import numpy as np

from teachingbot_cli.jit_cache import optional_kernels

UNREACHED = -9999
"""A predecessor where there is none (the source, or a node not reached): SciPy's value."""


def _compiled():
    """:mod:`.graph_kernel` where numba is loaded already (the study's process), else None."""
    return optional_kernels("teachingbot_cli.characters.graph_kernel")


class Graph:
    """A weighted directed graph of ``n`` nodes as compressed rows: node i's edges go to
    ``indices[indptr[i]:indptr[i+1]]`` (ascending) with lengths ``data[…]``, as a canonical
    ``scipy.sparse.csr_array`` holds them. An undirected graph holds each edge both ways."""

    def __init__(self, indptr: np.ndarray, indices: np.ndarray, data: np.ndarray, n: int):
        self.indptr = indptr
        self.indices = indices
        self.data = data
        self.n = n

    @classmethod
    def from_edges(cls, rows, cols, data, n: int) -> Graph:
        """The graph of edges ``rows[k] → cols[k]`` of length ``data[k]``; an edge given more
        than once has the sum of its lengths, added in the order given (as
        ``csr_array((data, (rows, cols)))``, which leaves that order unspecified)."""
        rows = np.asarray(rows, dtype=np.int64).ravel()
        cols = np.asarray(cols, dtype=np.int64).ravel()
        data = np.asarray(data, dtype=float).ravel()
        order = np.lexsort((cols, rows))  # stable: an edge's repeats stay in their order
        rows, cols, data = rows[order], cols[order], data[order]
        if len(rows) > 1:
            first = np.r_[True, (rows[1:] != rows[:-1]) | (cols[1:] != cols[:-1])]
            if not first.all():
                starts = np.flatnonzero(first)
                data = np.add.reduceat(data, starts)
                rows, cols = rows[starts], cols[starts]
        indptr = np.zeros(n + 1, dtype=np.int64)
        np.cumsum(np.bincount(rows, minlength=n), out=indptr[1:])
        return cls(indptr, cols, data, n)

    @property
    def shape(self) -> tuple[int, int]:
        return (self.n, self.n)

    @property
    def nnz(self) -> int:
        return len(self.indices)

    def degrees(self) -> np.ndarray:
        """Edges leaving each node."""
        return np.diff(self.indptr)

    def neighbours(self, node: int) -> np.ndarray:
        return self.indices[self.indptr[node]:self.indptr[node + 1]]

    @cached_property
    def rows(self) -> np.ndarray:
        """Each edge's source node (the row of its entry)."""
        return np.repeat(np.arange(self.n, dtype=np.int64), self.degrees())

    def plus(self, other: Graph) -> Graph:
        """Both graphs' edges (lengths of an edge in both added)."""
        return Graph.from_edges(np.r_[self.rows, other.rows], np.r_[self.indices, other.indices],
                                np.r_[self.data, other.data], self.n)

    def induced(self, nodes: np.ndarray) -> Graph:
        """The subgraph on ``nodes`` (ascending), renumbered 0 … len(nodes)−1 in that order."""
        nodes = np.asarray(nodes, dtype=np.int64)
        new = np.full(self.n, -1, dtype=np.int64)
        new[nodes] = np.arange(len(nodes))
        keep = (new[self.rows] >= 0) & (new[self.indices] >= 0)
        return Graph.from_edges(new[self.rows[keep]], new[self.indices[keep]], self.data[keep],
                                len(nodes))

    def total_length(self) -> float:
        """The sum of all edge lengths (``np.sum`` over the entries in row order)."""
        return float(np.sum(self.data))

    @cached_property
    def _lists(self) -> tuple[list[int], list[int], list[float]]:
        return self.indptr.tolist(), self.indices.tolist(), self.data.tolist()

    def dijkstra(self, source: int) -> tuple[np.ndarray, np.ndarray]:
        """Shortest distances from ``source`` to every node (∞ where unreachable) and each
        node's predecessor on its shortest path (:data:`UNREACHED` for the source and the
        unreached). Edge lengths must not be negative."""
        kernel = _compiled()
        if kernel is not None:
            return kernel.dijkstra(self.indptr, self.indices, self.data, self.n, int(source))
        indptr, indices, data = self._lists
        dist = [np.inf] * self.n
        pred = [UNREACHED] * self.n
        dist[source] = 0.0
        heap = [(0.0, -source)]
        pop, push = heapq.heappop, heapq.heappush
        while heap:
            d, v = pop(heap)
            v = -v
            if dist[v] < d:
                continue  # reached by a shorter way after this entry was queued
            for j in range(indptr[v], indptr[v + 1]):
                w = indices[j]
                dw = d + data[j]
                if dist[w] > dw:
                    dist[w] = dw
                    pred[w] = v
                    push(heap, (dw, -w))
        return np.array(dist, dtype=float), np.array(pred, dtype=np.int32)

    def components(self) -> tuple[int, np.ndarray]:
        """Connected pieces, edges taken both ways: their number and each node's piece, the
        pieces numbered in the order of their lowest node.

        Each node takes the lowest label among its neighbours' and its own, and each label the
        label of the node it names (pointer jumping), until nothing changes: then every node
        holds the lowest node of its piece."""
        kernel = _compiled()
        if kernel is not None:
            return kernel.components(self.indptr, self.indices, self.n)
        label = np.arange(self.n, dtype=np.int64)
        a, b = self.rows, self.indices
        while True:
            low = np.minimum(label[a], label[b])
            new = label.copy()
            np.minimum.at(new, a, low)
            np.minimum.at(new, b, low)
            while True:
                jumped = new[new]
                if np.array_equal(jumped, new):
                    break
                new = jumped
            if np.array_equal(new, label):
                break
            label = new
        lowest, pieces = np.unique(label, return_inverse=True)
        return len(lowest), pieces.astype(np.int32)


def walk_back(pred: np.ndarray, start: int, end: int) -> np.ndarray:
    """Node indices start … end from a :meth:`Graph.dijkstra` predecessor array (empty if
    unreachable)."""
    if end != start and pred[end] < 0:
        return np.zeros(0, dtype=np.int64)
    out = [end]
    while out[-1] != start:
        out.append(int(pred[out[-1]]))
    return np.array(out[::-1], dtype=np.int64)
