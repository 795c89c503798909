"""The skeleton graphs' shortest paths and pieces against SciPy's csgraph, the independent truth,
on graphs where many paths are equally short (the 8-neighbour grid of a skeleton, integer
lengths), so that which of them is returned is tested too."""

import numpy as np
import pytest
from scipy import sparse
from scipy.sparse import csgraph

from teachingbot_cli.characters import graph, skeleton
from teachingbot_cli.characters.graph import UNREACHED, Graph, walk_back


@pytest.fixture(params=["compiled", "numpy"])
def search(request, monkeypatch):
    """The searches compiled (numba loaded: the study's process) or in plain Python and NumPy
    (``tb characters extract``)."""
    import numba  # noqa: F401 - loaded, as in the study's process

    from tests.characters.conftest import compiled_or_numpy

    return compiled_or_numpy(request, monkeypatch, graph._compiled, graph)


def _scipy(g: Graph):
    return sparse.csr_array((g.data, g.indices, g.indptr), shape=g.shape)


def _random_edges(rng, n, m, weights):
    """m random edges, each at most twice (SciPy leaves the order in which three or more
    lengths of one edge are added unspecified; the graphs here have every edge once)."""
    pairs = np.unique(np.c_[rng.integers(0, n, m), rng.integers(0, n, m)], axis=0)
    again = pairs[rng.random(len(pairs)) < 0.3]
    edges = rng.permutation(np.r_[pairs, again]) if len(pairs) else np.zeros((0, 2), int)
    return edges[:, 0], edges[:, 1], weights(len(edges))


def _blob(rng, shape=(40, 50), fill=0.45):
    """A random skeleton-like pixel set: a thinned blob of noise, and the noise itself."""
    noise = rng.random(shape) < fill
    return [skeleton.thin(noise, "guo_hall"), noise]


WEIGHTS = {
    "integers": lambda rng: (lambda m: rng.integers(1, 4, m).astype(float)),
    "with zeros": lambda rng: (lambda m: rng.integers(0, 3, m).astype(float)),
    "reals": lambda rng: (lambda m: rng.random(m) * 3),
}


@pytest.mark.parametrize("kind", sorted(WEIGHTS))
def test_from_edges_is_scipys_csr_duplicates_summed(kind):
    rng = np.random.default_rng(1)
    for n, m in ((1, 0), (5, 30), (60, 400)):
        r, c, w = _random_edges(rng, n, m, WEIGHTS[kind](rng))
        g = Graph.from_edges(r, c, w, n)
        ref = sparse.csr_array((w, (r, c)), shape=(n, n))
        ref.sum_duplicates()
        np.testing.assert_array_equal(g.indptr, ref.indptr)
        np.testing.assert_array_equal(g.indices, ref.indices)
        np.testing.assert_array_equal(g.data, ref.data)
        coo = ref.tocoo()
        np.testing.assert_array_equal(g.rows, coo.row)


@pytest.mark.parametrize("kind", sorted(WEIGHTS))
def test_dijkstra_is_scipys_distances_and_predecessors(kind, search):
    rng = np.random.default_rng(2)
    for n, m in ((2, 1), (30, 90), (200, 1200)):
        g = Graph.from_edges(*_random_edges(rng, n, m, WEIGHTS[kind](rng)), n)
        for source in rng.integers(0, n, 5):
            dist, pred = g.dijkstra(int(source))
            ref_d, ref_p = csgraph.dijkstra(_scipy(g), directed=True, indices=int(source),
                                            return_predecessors=True)
            np.testing.assert_array_equal(dist, ref_d)
            np.testing.assert_array_equal(pred, ref_p)
            assert pred.dtype == ref_p.dtype


def test_dijkstra_on_skeleton_grids_returns_scipys_path_among_equal_ones(search):
    rng = np.random.default_rng(3)
    ties = 0
    for _ in range(20):
        for img in _blob(rng):
            g = skeleton.skeleton_graph(img)
            if g.n < 2:
                continue
            for source in rng.integers(0, g.n, 3):
                dist, pred = g.adjacency.dijkstra(int(source))
                ref_d, ref_p = csgraph.dijkstra(_scipy(g.adjacency), indices=int(source),
                                                return_predecessors=True)
                np.testing.assert_array_equal(dist, ref_d)
                np.testing.assert_array_equal(pred, ref_p)
                # how often another predecessor would have been as short: the ties decided
                for v in np.flatnonzero(np.isfinite(dist) & (pred >= 0)):
                    nb = g.adjacency.neighbours(int(v))
                    w = g.adjacency.data[g.adjacency.indptr[v]:g.adjacency.indptr[v + 1]]
                    ties += int(np.sum(dist[nb] + w == dist[v]) > 1)
    assert ties > 1000


def test_components_are_scipys_labels(search):
    rng = np.random.default_rng(4)
    for n, m in ((1, 0), (3, 0), (40, 25), (300, 280)):
        r, c, w = _random_edges(rng, n, m, WEIGHTS["integers"](rng))
        g = Graph.from_edges(r, c, w, n)  # directed edges: pieces take them both ways
        count, labels = g.components()
        ref_count, ref_labels = csgraph.connected_components(_scipy(g), directed=False)
        assert count == ref_count
        np.testing.assert_array_equal(labels, ref_labels)
    for img in _blob(rng):
        g = skeleton.skeleton_graph(img).adjacency
        count, labels = g.components()
        ref = csgraph.connected_components(_scipy(g), directed=False)
        assert count == ref[0] > 1
        np.testing.assert_array_equal(labels, ref[1])


def test_induced_plus_and_total_length_are_scipys():
    rng = np.random.default_rng(5)
    g = skeleton.skeleton_graph(_blob(rng)[1]).adjacency
    ref = _scipy(g)
    for share in (0.0, 0.3, 1.0):
        nodes = np.flatnonzero(rng.random(g.n) < share)
        sub = g.induced(nodes)
        ref_sub = ref[nodes][:, nodes]
        np.testing.assert_array_equal(sub.indptr, ref_sub.indptr)
        np.testing.assert_array_equal(sub.indices, ref_sub.indices)
        np.testing.assert_array_equal(sub.data, ref_sub.data)
        assert sub.total_length() == float(ref_sub.sum())
    r, c, w = _random_edges(rng, g.n, 50, WEIGHTS["reals"](rng))
    extra = Graph.from_edges(r, c, w, g.n)
    both = g.plus(extra)
    ref_both = (ref + _scipy(extra)).tocsr()
    np.testing.assert_array_equal(both.indices, ref_both.indices)
    np.testing.assert_array_equal(both.data, ref_both.data)


def test_walk_back_follows_predecessors_and_is_empty_when_unreached(search):
    g = Graph.from_edges([0, 1, 2], [1, 2, 3], [1.0, 1.0, 1.0], 5)
    dist, pred = g.dijkstra(0)
    np.testing.assert_array_equal(walk_back(pred, 0, 3), [0, 1, 2, 3])
    np.testing.assert_array_equal(walk_back(pred, 0, 0), [0])
    assert len(walk_back(pred, 0, 4)) == 0
    assert pred[4] == UNREACHED and dist[4] == np.inf
