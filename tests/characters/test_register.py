"""The registration (affine ICP, stroke shift, chamfer) against a k-d tree implementation of the
same algorithm, on the registrations the segmentation makes of the study characters (as
rendered, and randomly distorted), and its compiled loops against its numpy ones.

The reference below is the registration as first written: scipy's k-d tree for the nearest
neighbours and an SVD for the similarity map. The one here finds neighbours by brute force
(ties to the lowest index, where the k-d tree picks any) and writes the 2×2 fit in closed
form, so the two differ by float rounding and by how exact ties are broken. Exact ties happen
at the identity start (waypoints on pixel centres, halfway between two skeleton pixels); the
other tie changes the pairs of one iteration, which the following iterations usually carry on
as a difference of hundredths of a pixel. Stated tolerance, held here on the study characters:
every registered waypoint within ``TIE_PX`` of the reference's, the capped chamfer within
``TIE_PX``/10 px, the same plausibility verdict and the same start chosen; a stroke's shift
within 1e-4 px. Compiled and numpy loops (the same pairs, sums in another order): within
1e-9 px.

Measured beyond that on the 15 simulated participants of the paper protocol (4050
registrations): one tie sent one identity-started fit to another local optimum 1.0 px away with
a chamfer 0.012 px lower, so that writing (P0-4's second 大 pre-test) took the other start; its
stroke statuses stayed, two match scores moved by 0.006 and 0.015. Every other file of the
study was byte for byte the same, and so was every figure of ``tb analyze`` (results.json equal).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from teachingbot_cli.characters import register
from teachingbot_cli.characters.distort import Distortion
from teachingbot_cli.characters.segment import extract_writing
from tests.conftest import imported_in_a_fresh_process

TIE_PX = 0.05
ROUNDING_PX = 1e-9


def _reference_fit(p, q, w):
    w = w / w.sum()
    pm, qm = w @ p, w @ q
    pc, qc = p - pm, q - qm
    cross = (qc * w[:, None]).T @ pc
    spread = (pc * w[:, None]).T @ pc
    u, sig, vt = np.linalg.svd(cross)
    flip = -1.0 if np.linalg.det(u @ vt) < 0 else 1.0
    rot = u @ np.diag([1.0, flip]) @ vt
    sim = float((sig[0] + sig[1] * flip) / max(np.trace(spread), 1e-12)) * rot
    lam = register.RIDGE * np.trace(spread) / 2
    a = (cross + lam * sim) @ np.linalg.inv(spread + lam * np.eye(2))
    return np.hstack([a, (qm - a @ pm)[:, None]])


def _reference_chamfer(points, targets, cap=register.CHAMFER_CAP_PX):
    d1, _ = cKDTree(targets).query(points)
    d2, _ = cKDTree(points).query(targets)
    return float(0.5 * (np.minimum(d1, cap).mean() + np.minimum(d2, cap).mean()))


def _reference_icp(points, targets, start, iterations=register.ITERATIONS):
    tree = cKDTree(targets)
    m = np.asarray(start, float).copy()
    cat = np.concatenate
    for _ in range(iterations):
        mp = register.apply(m, points)
        d1, j1 = tree.query(mp)
        d2, i2 = cKDTree(mp).query(targets)
        w1 = 1.0 / (1.0 + (d1 / register.CAUCHY_PX) ** 2) / len(points)
        w2 = 1.0 / (1.0 + (d2 / register.CAUCHY_PX) ** 2) / len(targets)
        new = _reference_fit(cat((points, points[i2])), cat((targets[j1], targets)),
                             cat((w1, w2)))
        done = np.abs(new - m).max() < register.TOLERANCE
        m = new
        if done:
            break
    return m, _reference_chamfer(register.apply(m, points), targets)


def _reference_shift(stroke, targets, max_shift_px, cauchy_px, iterations=15):
    tree = cKDTree(targets)
    t = np.zeros(2)
    for _ in range(iterations):
        d, j = tree.query(stroke + t)
        w = 1.0 / (1.0 + (d / cauchy_px) ** 2)
        step = (w[:, None] * (targets[j] - (stroke + t))).sum(axis=0) / w.sum()
        t = t + step
        n = float(np.linalg.norm(t))
        if n > max_shift_px:
            t *= max_shift_px / n
        if float(np.linalg.norm(step)) < register.SHIFT_TOLERANCE:
            break
    return stroke + t


@pytest.fixture(scope="module")
def cases(refs):
    """Every ICP and stroke shift the segmentation makes of the 15 study characters as rendered
    and under one random distortion each: (points, targets, start) and (stroke, targets,
    max shift, Cauchy scale)."""
    icps, shifts = [], []
    real_icp, real_shift = register.icp, register.shift_stroke

    def icp(points, targets, start, *a, **k):
        icps.append((np.array(points, float), np.array(targets, float), np.array(start, float)))
        return real_icp(points, targets, start, *a, **k)

    def shift(stroke, targets, max_shift_px, cauchy_px=register.CAUCHY_PX, *a, **k):
        shifts.append((np.array(stroke, float), np.array(targets, float), max_shift_px,
                       cauchy_px))
        return real_shift(stroke, targets, max_shift_px, cauchy_px, *a, **k)

    rng = np.random.default_rng(15)
    mp = pytest.MonkeyPatch()
    mp.setattr(register, "icp", icp)
    mp.setattr(register, "shift_stroke", shift)
    try:
        for ref in refs.values():
            extract_writing(ref.image, ref)
            extract_writing(Distortion.random(rng, 128).render(ref.data), ref)
    finally:
        mp.undo()
    assert len(icps) == 60 and len(shifts) >= 60
    return icps, shifts


@pytest.fixture(params=["compiled", "numpy"])
def path(request, monkeypatch):
    """Run register's compiled loops or its numpy ones."""
    from tests.characters.conftest import compiled_or_numpy

    return compiled_or_numpy(request, monkeypatch, register._compiled)


def test_icp_agrees_with_the_k_d_tree_implementation(cases, path):
    worst_px = worst_res = 0.0
    for points, targets, start in cases[0]:
        m_ref, res_ref = _reference_icp(points, targets, start)
        got = register.icp(points, targets, start)
        worst_px = max(worst_px, float(np.abs(register.apply(got.matrix, points)
                                              - register.apply(m_ref, points)).max()))
        worst_res = max(worst_res, abs(got.residual_px - res_ref))
        assert got.implausible == register._implausible(m_ref)
    assert worst_px <= TIE_PX and worst_res <= TIE_PX / 10, (worst_px, worst_res)


def test_the_same_start_is_chosen(refs, path):
    rng = np.random.default_rng(16)
    real = register.icp
    for ref in refs.values():
        image = Distortion.random(rng, 128).render(ref.data)
        calls = []

        def icp(points, targets, start, *a, _calls=calls, **k):
            _calls.append((points, targets, start))
            return real(points, targets, start, *a, **k)

        with pytest.MonkeyPatch.context() as mp:
            mp.setattr(register, "icp", icp)
            extract_writing(image, ref)
        got = [register.icp(*c) for c in calls]
        want = [_reference_icp(*c) for c in calls]
        pick = min(range(2), key=lambda i: (bool(got[i].implausible), got[i].residual_px))
        ref_pick = min(range(2), key=lambda i: (bool(register._implausible(want[i][0])),
                                                  want[i][1]))
        assert pick == ref_pick, ref.char


def test_stroke_shifts_agree_with_the_k_d_tree_implementation(cases, path):
    worst = 0.0
    for stroke, targets, max_shift, cauchy in cases[1]:
        got = register.shift_stroke(stroke, targets, max_shift, cauchy)
        worst = max(worst, float(np.abs(got - _reference_shift(stroke, targets, max_shift,
                                                                cauchy)).max()))
    assert worst <= 1e-4, worst


def test_chamfer_agrees_with_the_k_d_tree_implementation(cases, path):
    for points, targets, start in cases[0][::3]:
        mp = register.apply(start, points)
        assert register.chamfer(mp, targets) == pytest.approx(_reference_chamfer(mp, targets),
                                                              abs=1e-12)
        assert register.chamfer(mp, targets, 2.0) == pytest.approx(
            _reference_chamfer(mp, targets, 2.0), abs=1e-12)


def test_compiled_and_numpy_loops_differ_by_rounding_only(cases, monkeypatch):
    import numba

    if numba.config.DISABLE_JIT:
        pytest.skip("numba's JIT is disabled (NUMBA_DISABLE_JIT): no compiled loops to compare")
    compiled = [register.icp(*c) for c in cases[0]]
    shifted = [register.shift_stroke(*c) for c in cases[1]]
    monkeypatch.setattr(register, "_compiled", lambda: None)
    for c, a in zip(cases[0], compiled, strict=True):
        b = register.icp(*c)
        assert np.abs(register.apply(a.matrix, c[0])
                      - register.apply(b.matrix, c[0])).max() <= ROUNDING_PX
        assert a.residual_px == pytest.approx(b.residual_px, abs=ROUNDING_PX)
    for c, a in zip(cases[1], shifted, strict=True):
        assert np.abs(a - register.shift_stroke(*c)).max() <= ROUNDING_PX


def _point_sets(rng, case):
    """Two point sets of the kinds the grid search must get right: spread or clustered, on
    integer pixels (many equal distances), with repeated targets, at scales from a pixel to
    thousands, one point far out or not finite."""
    n1, n2 = int(rng.integers(1, 80)), int(rng.integers(1, 80))
    scale = [0.7, 6.0, 120.0, 5e3][case % 4]
    p, q = rng.normal(size=(n1, 2)) * scale, rng.normal(size=(n2, 2)) * scale + scale / 3
    if case % 3 == 0:
        p, q = np.round(p), np.round(q)
    if case % 5 == 0:
        q = np.concatenate([q, q[::2]])
    if case % 17 == 0:
        p[0, 0] = 3e9
    if case % 19 == 0:
        q[-1, 1] = np.nan
    return np.ascontiguousarray(p), np.ascontiguousarray(q)


def test_the_grid_search_finds_the_pairs_of_the_exhaustive_pass():
    """The compiled loops search nearest neighbours in a grid; their pairs and squared
    distances must be those of one pass over all pairs, bit for bit (ties: lowest index)."""
    import numba

    if numba.config.DISABLE_JIT:
        pytest.skip("numba's JIT is disabled (NUMBA_DISABLE_JIT): no compiled loops to compare")
    from teachingbot_cli.characters import icp_kernel as k

    rng = np.random.default_rng(7)
    for case in range(400):
        p, q = _point_sets(rng, case)
        got = [np.empty(len(p)), np.empty(len(p), np.int64), np.empty(len(q)),
               np.empty(len(q), np.int64)]
        want = [a.copy() for a in got]
        k._nearest_both(p, q, *got, k._grid_of(q), k._grid_of(p))
        k._nearest_both_all(p, q, *want)
        for a, b in zip(got, want, strict=True):
            assert np.array_equal(a, b, equal_nan=True), case
        grid = k._grid_of(q)
        if grid[0][2] > 0:  # the stroke shift's search, one point at a time
            for x, y in p[np.all(np.abs(p) <= k.GRID_MAX_COORD, axis=1)]:
                assert k._nearest(x, y, q, *grid) == k._nearest_all(x, y, q), case


def test_a_fit_that_breaks_down_gives_a_map_flagged_as_not_registered(path):
    points = np.array([[10.0, 10.0], [20.0, 10.0], [30.0, 10.0]])
    targets = np.array([[10.5, 10.5], [20.5, 10.5], [30.5, 10.5]])
    bad = np.full((2, 3), np.nan)
    got = register.icp(points, targets, bad)
    assert got.implausible == "the reference could not be registered to the writing"
    assert got.residual_px == np.inf


def test_the_numpy_path_does_not_load_numba():
    """``tb characters extract`` of one photo must not pay for importing numba: register loads
    its compiled loops only where numba is loaded already."""
    code = ("import numpy as np\n"
            "from teachingbot_cli.characters import register\n"
            "p = np.array([[1.0, 1.0], [5.0, 2.0], [9.0, 7.0], [3.0, 8.0]])\n"
            "r = register.icp(p, p + 0.5, register.box_map((0, 0, 9, 9), (0, 0, 9, 9)))\n"
            "register.shift_stroke(p, p + 0.5, 2.0)\n"
            "assert not r.implausible\n")
    assert imported_in_a_fresh_process(code, ("numba", "scipy.spatial")) == [False, False]


def test_nearest_pairs_with_reused_work_arrays_are_those_of_fresh_ones():
    """The work arrays an ICP loop reuses leave nothing behind: each pairing is the one made
    with fresh arrays, ties to the first index (points on the pixel grid, half a pixel
    apart, tie often)."""
    rng = np.random.default_rng(7)
    targets = rng.integers(0, 40, (150, 2)) + 0.5
    buffers = register._pair_buffers(90, len(targets))
    for k in range(6):
        points = rng.integers(0, 80, (90, 2)) / 2.0 if k % 2 else rng.uniform(0, 40, (90, 2))
        reused = register._nearest(points, targets, buffers)
        fresh = register._nearest(points, targets)
        for a, b in zip(reused, fresh, strict=True):
            assert np.array_equal(a, b)
        d2 = ((points[:, None, :] - targets[None, :, :]) ** 2).sum(axis=2)
        assert np.array_equal(reused[1], d2.argmin(axis=1))
        assert np.array_equal(reused[3], d2.argmin(axis=0))
