"""What the builder reuses between and within writings changes no bit of a reference.

A stroke's spline, corner warp and their values on a phase grid are kept per waypoints
(``reference._path``) and the duration search's velocity and acceleration are reused by the
sampling; these tests compare against the same references built with nothing kept.
"""

from __future__ import annotations

import numpy as np
import pytest

from teachingbot_cli.characters.types import Waypoints
from teachingbot_cli.control import reference as ref
from teachingbot_cli.control.impedance import StrokeGains
from tests.conftest import imported_in_a_fresh_process
from tests.control.test_reference import two_strokes, varying_gains

FIELDS = ("x", "v", "a", "stiffness", "damping", "stroke", "phase")


def _build(w, gains, traj, imp, duration_s):
    return ref.build_reference(w, gains, duration_s=duration_s, start_m=(0.0, 0.0, 0.05),
                               trajectory=traj, impedance=imp)


def _assert_bitwise(r1, r2):
    for name in FIELDS:
        a, b = getattr(r1, name), getattr(r2, name)
        assert a.dtype == b.dtype and a.shape == b.shape, name
        assert a.tobytes() == b.tobytes(), name
    assert r1.segments == r2.segments and r1.timing == r2.timing


@pytest.mark.parametrize("corner", [True, False])
def test_a_path_kept_from_an_earlier_writing_gives_the_same_reference(traj, imp, corner):
    if not corner:
        traj = traj.model_copy(update={"corner_length_m": 0.0})
    w = two_strokes()
    first, second = varying_gains(w, imp), StrokeGains.constant(w.counts, 900.0, imp)
    ref._PATHS.clear()
    _build(w, first, traj, imp, 1.1)  # leaves both strokes' paths and grids behind
    assert len(ref._PATHS) == 2
    # other gains, another Δt_c (other tick counts) and the same one again
    warm = [_build(w, second, traj, imp, d) for d in (1.7, 1.1)]
    ref._PATHS.clear()
    cold = []
    for d in (1.7, 1.1):
        cold.append(_build(w, second, traj, imp, d))
        ref._PATHS.clear()
    for r1, r2 in zip(warm, cold, strict=True):
        _assert_bitwise(r1, r2)


def test_equal_waypoints_in_other_arrays_share_one_path(traj, imp):
    w = two_strokes()
    copy = Waypoints(tuple(np.array(s, order="F") for s in w.strokes), "m")
    ref._PATHS.clear()
    a = ref._Stroke(w[1], np.ones((len(w[1]), 3)), np.ones((len(w[1]), 3)), 0.0, 0.004, 0.002)
    b = ref._Stroke(copy[1], np.ones((len(w[1]), 3)), np.ones((len(w[1]), 3)), 0.0, 0.004, 0.002)
    c = ref._Stroke(w[1], np.ones((len(w[1]), 3)), np.ones((len(w[1]), 3)), 0.0, 0.003, 0.002)
    assert a.path is b.path and a.path is not c.path
    shifted = w[1] + np.array([np.spacing(w[1][0, 0]), 0.0])
    d = ref._Stroke(shifted, np.ones((len(w[1]), 3)), np.ones((len(w[1]), 3)), 0.0, 0.004, 0.002)
    assert d.path is not a.path


@pytest.mark.parametrize("corner", [0.0, 0.004])
def test_sampling_after_the_peaks_is_sampling_alone(corner):
    w = two_strokes()
    pts = w[1]
    k = np.column_stack([np.linspace(300, 900, len(pts)), np.full(len(pts), 600.0),
                         np.full(len(pts), 1200.0)])

    def stroke():
        return ref._Stroke(pts, k, 0.5 * np.sqrt(k), -0.002, corner, 0.002 if corner else 0.0)

    n, T = 1234, 1.234
    ref._PATHS.clear()
    alone = [stroke().sample(np.arange(n) / n, t) for t in (T, 0.9)]
    ref._PATHS.clear()
    st = stroke()
    peaks = st.peaks(np.arange(n + 1) / n, T)  # the grid one tick longer, as the builder
    after = [st.sample(np.arange(n) / n, t) for t in (T, 0.9)]  # 0.9: not the peaks' T
    for got, want in zip(after, alone, strict=True):
        for g, e in zip(got, want, strict=True):
            assert g.tobytes() == e.tobytes()
    # what a caller does with the samples does not reach the kept values
    for arr in after[0]:
        arr[...] = 0.0
    again = st.sample(np.arange(n) / n, T)
    for g, e in zip(again, alone[0], strict=True):
        assert g.tobytes() == e.tobytes()
    assert st.peaks(np.arange(n + 1) / n, T) == peaks


def test_building_a_stroke_imports_no_scipy_interpolate():
    """The strokes and their corner warps are ``teachingbot_cli.splines``' cubic splines: a
    session pays nothing for importing ``scipy.interpolate`` (which pulls in
    ``scipy.optimize``, ``scipy.sparse`` and ``scipy.spatial``)."""
    code = ("import numpy as np\n"
            "from teachingbot_cli.control import reference\n"
            "p = np.array([[0.0, 0.0], [0.01, 0.002], [0.02, 0.0], [0.02, -0.01], [0.03, -0.02]])\n"
            "path = reference._Path(p, 0.01, 0.002)\n"
            "assert path.spline is not None and path.warp is not None\n"
            "g = path.on(np.linspace(0.0, 1.0, 50))\n"
            "assert np.all(np.isfinite(g.p3))\n")
    assert imported_in_a_fresh_process(code, ("scipy.interpolate", "scipy.optimize")) == [
        False, False]
