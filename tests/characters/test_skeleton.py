"""Thinning, skeleton graphs and curve resampling against shapes whose answer is known."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from teachingbot_cli.characters import skeleton
from tests.characters.conftest import random_lines

METHODS = ["guo_hall", "zhang_suen"]


def _components_and_holes(mask: np.ndarray) -> tuple[int, int]:
    n_fg, _ = cv2.connectedComponents(mask.astype(np.uint8), connectivity=8)
    n_bg, _ = cv2.connectedComponents((~np.pad(mask, 1)).astype(np.uint8), connectivity=4)
    return n_fg - 1, n_bg - 2  # background: the outside plus one per hole


def _one_pixel_wide(skel: np.ndarray) -> bool:
    s = skel.astype(np.uint8)
    blocks = s[:-1, :-1] + s[1:, :-1] + s[:-1, 1:] + s[1:, 1:]
    return not (blocks == 4).any()


@pytest.mark.parametrize("method", METHODS)
def test_a_bar_thins_to_its_centre_line(method):
    mask = np.zeros((40, 80), bool)
    mask[15:24, 10:70] = True  # rows 15..23: centre row 19
    skel = skeleton.thin(mask, method)
    rows, cols = np.nonzero(skel)
    assert set(rows.tolist()) <= {18, 19, 20}
    assert cols.min() <= 15 and cols.max() >= 64
    assert _one_pixel_wide(skel)


@pytest.mark.parametrize("method", METHODS)
def test_thinning_keeps_topology(method):
    ring = np.zeros((60, 60), np.uint8)
    cv2.circle(ring, (30, 30), 20, 1, 6)
    two = np.zeros((60, 60), np.uint8)
    cv2.line(two, (5, 10), (55, 12), 1, 5)
    cv2.line(two, (5, 40), (55, 50), 1, 7)
    for shape in (ring.astype(bool), two.astype(bool)):
        skel = skeleton.thin(shape, method)
        assert _components_and_holes(skel) == _components_and_holes(shape)
        assert _one_pixel_wide(skel)
        assert not (skel & ~shape).any()


def test_longest_path_of_a_t_takes_the_long_arms():
    mask = np.zeros((50, 90), bool)
    mask[10, 5:85] = True  # 80 px bar
    mask[11:30, 45] = True  # 19 px stem
    g = skeleton.skeleton_graph(mask)
    path = g.uv[skeleton.longest_path(g)]
    ends = sorted([tuple(path[0]), tuple(path[-1])])
    assert ends == [(5.5, 10.5), (84.5, 10.5)]
    assert skeleton.polyline_length(path) == pytest.approx(79.0)


def test_resample_is_uniform_in_arc_length_and_keeps_the_ends():
    t = np.linspace(0, np.pi, 37) ** 2 / np.pi  # uneven spacing along a half circle
    curve = np.c_[np.cos(t), np.sin(t)] * 30
    out = skeleton.resample(curve, 50)
    steps = np.linalg.norm(np.diff(out, axis=0), axis=1)
    assert steps.std() / steps.mean() < 0.01
    np.testing.assert_allclose(out[[0, -1]], curve[[0, -1]])


def test_smoothing_keeps_a_straight_line_and_removes_a_staircase():
    line = np.c_[np.arange(0, 40.0), 0.5 * np.arange(0, 40.0)]
    np.testing.assert_allclose(skeleton.smooth(line, 2.0)[[0, -1]], line[[0, -1]], atol=1e-6)
    stairs = np.c_[np.arange(40.0), np.floor(np.arange(40.0) / 2)]  # slope ½ in unit steps
    sm = skeleton.smooth(stairs, 1.5)
    inner = sm[10:-10]
    resid = inner[:, 1] - (0.5 * inner[:, 0] - 0.25)
    assert np.abs(resid).max() < 0.1


def test_extension_stops_short_of_the_ink_edge():
    mask = np.zeros((20, 60), bool)
    mask[8:13, 5:55] = True  # ink from u = 5 to u = 55
    pts = np.c_[np.linspace(12, 48, 10), np.full(10, 10.5)]
    out = skeleton.extend_to_ink_edge(pts, mask, margin_px=1.5)
    assert out[0, 0] == pytest.approx(5 + 1.5, abs=0.3)
    assert out[-1, 0] == pytest.approx(55 - 1.5, abs=0.3)


@pytest.fixture(params=["compiled", "numpy"])
def nearest_search(request, monkeypatch):
    """The nearest distances by the registration's compiled grid search (numba loaded) or by
    the exhaustive numpy search."""
    from tests.characters.conftest import compiled_or_numpy

    return compiled_or_numpy(request, monkeypatch, skeleton._compiled)


def test_distances_are_scipys_bit_for_bit(nearest_search):
    """Point-to-point and nearest distances replaced ``cdist`` and ``cKDTree`` (for their
    import time): the very same numbers, on pixel centres and on arbitrary points, with
    blocks split (more pairs than one block), one target, and no target at all — by either
    search."""
    from scipy.spatial import cKDTree
    from scipy.spatial.distance import cdist

    rng = np.random.default_rng(11)
    cases = [(1, 1), (7, 1), (1, 9), (300, 500), (2000, 400)]
    for n, m in cases:
        for lattice in (False, True):
            p = rng.random((n, 2)) * 128.0
            t = rng.normal(size=(m, 2)) * 40.0 + 64.0
            if lattice:
                p = np.floor(p) + 0.5
            assert np.array_equal(skeleton.pairwise_distances(p, t), cdist(p, t)), (n, m)
            want = cKDTree(t).query(p)[0]
            assert np.array_equal(skeleton.nearest_distances(p, t), want), (n, m)
    assert 2000 * 400 > skeleton._NEAREST_BLOCK
    assert np.all(np.isinf(skeleton.nearest_distances(np.zeros((3, 2)), np.zeros((0, 2)))))
    assert skeleton.nearest_distances(np.zeros((0, 2)), np.ones((4, 2))).shape == (0,)


def _thin_by_numpy(mask: np.ndarray, method: str) -> np.ndarray:
    """Thinning as one whole-array numpy pass per sub-iteration over the whole picture
    (``_codes`` and the table indexed directly): what ``thin`` must give, pixel for pixel."""
    img = np.ascontiguousarray(mask, dtype=np.uint8) & 1
    luts = (skeleton._lut(method, 0), skeleton._lut(method, 1))
    while True:
        changed = False
        for lut in luts:
            delete = lut[skeleton._codes(img)] & (img == 1)
            if delete.any():
                img[delete] = 0
                changed = True
        if not changed:
            return img.astype(bool)


@pytest.mark.parametrize("method", ["guo_hall", "zhang_suen"])
def test_thinning_on_the_bounding_box_by_filter_and_lookup_is_the_whole_picture_s(method):
    rng = np.random.default_rng(11)
    for k in range(60):
        shape = (128, 128) if k % 2 else (int(rng.integers(3, 90)), int(rng.integers(3, 90)))
        u8 = random_lines(rng, shape, 0, 7, 13)
        if k % 5 == 0:
            u8 |= (rng.random(shape) < 0.3).astype(np.uint8)  # speckle
        if k % 7 == 0:
            u8[:, :3] = 1  # ink along the picture's edge
        assert np.array_equal(skeleton.thin(u8 > 0, method), _thin_by_numpy(u8 > 0, method))


def test_arc_length_and_resample_are_the_diff_norm_and_stack_formulas_bit_for_bit():
    """The cumulative arc length and the resampling fill their arrays in place: the same
    numbers as ``np.r_[0, cumsum(norm(diff(p), axis=1))]`` and a stack of the two
    interpolations (polylines with repeated points, pixel chains, single points)."""
    def arc_length(p):
        p = np.asarray(p, float)
        if len(p) < 2:
            return np.zeros(len(p))
        return np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))]

    def resample(p, n):
        p = np.asarray(p, float).reshape(-1, 2)
        s = arc_length(p)
        if len(p) == 1 or s[-1] <= 0:
            return np.repeat(p[:1], n, axis=0)
        keep = np.r_[True, np.diff(s) > 1e-12]
        p, s = p[keep], s[keep]
        t = np.linspace(0.0, s[-1], n)
        return np.stack([np.interp(t, s, p[:, 0]), np.interp(t, s, p[:, 1])], axis=1)

    rng = np.random.default_rng(0)
    for k in range(400):
        m = int(rng.integers(1, 80))
        p = np.cumsum(rng.normal(0, rng.uniform(0.01, 5), (m, 2)), axis=0) + rng.uniform(0, 128, 2)
        if k % 5 == 0 and m > 3:
            p[m // 2] = p[m // 2 - 1]
        if k % 7 == 0:
            p = np.round(p) + 0.5
        if k % 11 == 0:
            p[:] = p[0]
        assert np.array_equal(skeleton.arc_length(p), arc_length(p))
        for n in (1, 2, 17, 64):
            assert np.array_equal(skeleton.resample(p, n), resample(p, n))


def test_nearest_both_ways_from_one_matrix_is_each_way_alone(nearest_search):
    """Both ways' nearest distances from one matrix are each way's own, bit for bit (empty
    sets, NaN points, sets larger than one block), by either search."""
    rng = np.random.default_rng(1)
    sizes = [(0, 5), (4, 0), (1, 1), (37, 120), (300, 260), (600, 500)]
    for n, m in sizes:
        a, b = rng.uniform(0, 128, (n, 2)), np.round(rng.uniform(0, 128, (m, 2))) + 0.5
        if n > 30:
            a[3] = np.nan
        ab, ba = skeleton.nearest_both(a, b)
        assert np.array_equal(ab, skeleton.nearest_distances(a, b), equal_nan=True)
        assert np.array_equal(ba, skeleton.nearest_distances(b, a), equal_nan=True)
