"""The impedance law at its edges: anti-windup's upper bound, every refusal with its message
(naming what and where), inputs given as integers or with missing values, and the summary a
session log carries."""

from __future__ import annotations

import numpy as np
import pytest

from teachingbot_cli.characters.types import Waypoints
from teachingbot_cli.control import impedance as imp
from teachingbot_cli.errors import DataError, TBError
from tests.control.test_impedance import with_


@pytest.fixture
def cfg(paper_protocol):
    return paper_protocol.impedance.model_copy(update={"damping_law": "paper"})


def wp(*strokes):
    return Waypoints(tuple(np.asarray(s, dtype=float) for s in strokes), "m")


def test_anti_windup_upper_bound(cfg):
    """Large errors raise K_s by β_K Ψ ≈ β_K per iteration; anti-windup stops it at
    K_max − K_r (per axis, z untouched), the paper's law lets it grow."""
    training = wp([[0.0, 0.0], [0.01, 0.0]])
    k_r = np.array([[1000.0, 300.0, 1200.0], [1100.0, 1150.0, 1200.0]])
    far = wp(training[0] + 0.2)  # 20 cm off: Ψ = 1 on both axes
    for windup in (False, True):
        sched = imp.StiffnessSchedule([k_r], with_(cfg, anti_windup=windup))
        for m in range(1, 4):
            sched.update(m, far, training)
        ks = sched.k_s[3][0]
        if windup:
            np.testing.assert_allclose(ks[:, :2], [[200.0, 300.0], [100.0, 50.0]])
        else:
            np.testing.assert_allclose(ks[:, :2], 3 * cfg.beta_k, rtol=1e-9)
        np.testing.assert_array_equal(ks[:, 2], 0.0)
        np.testing.assert_allclose(sched.stiffness(4)[0][:, :2],
                                   [[1200.0, 600.0], [1200.0, 1200.0]])


def test_stiffness_step_needs_k_r_for_anti_windup(cfg):
    with pytest.raises(TBError, match="^anti_windup needs K_r to bound K_s$"):
        imp.stiffness_step(np.zeros((2, 3)), np.zeros((2, 2)), with_(cfg, anti_windup=True))


def test_stiffness_step_shapes(cfg):
    with pytest.raises(DataError, match=r"^K_s has shape \(3, 3\) but Δχ has 2 waypoints$"):
        imp.stiffness_step(np.zeros((3, 3)), np.zeros((2, 2)), cfg)
    with pytest.raises(DataError, match=r"^Δχ \(recorded − training waypoints\): contains NaN"):
        imp.stiffness_step(np.zeros((2, 3)), [[0.0, None], [0.0, 0.0]], cfg)
    out = imp.stiffness_step([[0, 0, 0], [0, 0, 0]], [[0, 0], [1, 0]], cfg)  # integers
    assert out.dtype == float and out[1, 0] == pytest.approx(cfg.beta_k)


@pytest.mark.parametrize("points, needle", [
    ([[0.0, None]], "reference stroke: contains NaN or infinite values"),
    (np.zeros((0, 2)), r"reference stroke: empty \(a stroke needs at least one waypoint\)"),
    (np.zeros((3, 3)), r"reference stroke: expected an \(n, 2\) array, got shape \(3, 3\)"),
])
def test_dtw_deviation_refusals_name_the_stroke(points, needle):
    with pytest.raises(DataError, match="^" + needle):
        imp.dtw_deviation(points, [[0.0, 0.0]])
    with pytest.raises(DataError, match="^" + needle.replace("reference", "writing")):
        imp.dtw_deviation([[0.0, 0.0]], points)


def test_dtw_deviation_of_a_short_writing():
    """A writing shorter than the reference: several reference points share one writing point;
    the deviation has one row per reference point."""
    dev = imp.dtw_deviation([[0, 0], [1, 0], [2, 0], [3, 0]], [[0, 1], [3, 1]])
    assert dev.shape == (4, 2) and dev.dtype == float
    np.testing.assert_allclose(dev[:, 1], 1.0)
    np.testing.assert_allclose(dev[[0, -1], 0], 0.0)


def test_initial_stiffness_refusals(cfg):
    ref = wp([[0.0, 0.0], [0.01, 0.0]])
    with pytest.raises(DataError, match="^reference has 1 strokes but mean pre-test writing has "
                                        "2; they must be the same character in the same "
                                        "stroke order$"):
        imp.initial_stiffness(ref, wp([[0, 0]], [[0, 0]]), cfg)
    px = Waypoints(ref.strokes, "px")
    with pytest.raises(DataError, match=r"^mean pre-test writing is in 'px'; convert"):
        imp.initial_stiffness(ref, px, cfg)
    with pytest.raises(DataError, match=r"^reference is in 'px'; convert"):
        imp.initial_stiffness(px, ref, cfg)
    with pytest.raises(DataError, match="^stroke 0: writing stroke: contains NaN"):
        imp.initial_stiffness(ref, wp([[0.0, np.nan]]), cfg)


def test_schedule_update_refusals(cfg):
    training = wp([[0.0, 0.0], [0.01, 0.0]])
    sched = imp.StiffnessSchedule([np.full((2, 3), 500.0)], cfg)
    with pytest.raises(DataError, match="^recorded writing has 2 strokes but training waypoints "
                                        "has 1"):
        sched.update(1, wp([[0, 0], [0, 0]], [[0, 0]]), training)
    with pytest.raises(DataError, match="^stroke 0: 3 recorded points but 2 training waypoints; "
                                        "resample the recording to the same count$"):
        sched.update(1, wp([[0, 0], [0, 0], [0, 0]]), training)
    with pytest.raises(DataError, match="^stroke 0 recorded: contains NaN"):
        sched.update(1, wp([[0, 0], [0, np.nan]]), training)
    with pytest.raises(DataError, match="^stroke 0 training: contains NaN"):
        sched.update(1, training, wp([[0, 0], [0, np.nan]]))
    with pytest.raises(DataError, match="^stroke 0: 3 training waypoints but K_r has 2$"):
        sched.update(1, wp([[0, 0], [0, 0], [0, 0]]), wp([[0, 0], [0, 0], [0, 0]]))
    with pytest.raises(DataError, match="^training waypoints have 2 strokes, K_r 1$"):
        sched.update(1, wp([[0, 0]], [[0, 0]]), wp([[0, 0]], [[0, 0]]))
    dtw = imp.StiffnessSchedule([np.full((2, 3), 500.0)], with_(cfg, ks_alignment="dtw"))
    with pytest.raises(DataError, match="^stroke 0: writing stroke: empty"):
        dtw.update(1, Waypoints((np.zeros((0, 2)),), "m"), training)
    assert sched.iterations_done == 0 and dtw.iterations_done == 0


def test_schedule_stiffness_refusals(cfg):
    sched = imp.StiffnessSchedule([np.full((2, 3), 500.0)], cfg)
    with pytest.raises(TBError, match=r"^stiffness for iteration 3 needs iterations 1\.\.2 "
                                      r"recorded; 0 are$"):
        sched.stiffness(3)
    with pytest.raises(TBError, match=r"iteration 0 needs iterations 1\.\.-1 recorded"):
        sched.stiffness(0)


def test_schedule_construction_refusals(cfg):
    with pytest.raises(DataError, match=r"^K_r stroke 1: expected finite \(n_s, 3\), got shape "
                                        r"\(2, 2\)$"):
        imp.StiffnessSchedule([np.zeros((2, 3)), np.zeros((2, 2))], cfg)
    for bad in (np.zeros((0, 3)), np.full((2, 3), np.nan), np.zeros(3)):
        with pytest.raises(DataError, match="^K_r stroke 0: expected finite"):
            imp.StiffnessSchedule([bad], cfg)
    with pytest.raises(DataError, match="^stored K_s does not match K_r's strokes and waypoints$"):
        imp.StiffnessSchedule([np.zeros((2, 3))], cfg, [[np.zeros((2, 3))], [np.zeros((3, 3))]])
    s = imp.StiffnessSchedule([[[500, 500, 500], [600, 600, 600]]], cfg,
                              [[[[0, 0, 0], [0, 0, 0]]], [[[1, 2, 0], [3, 4, 0]]]])
    assert s.k_r[0].dtype == float and s.k_s[1][0].dtype == float
    np.testing.assert_allclose(s.stiffness(2)[0][:, :2], [[501, 502], [603, 604]])


def test_gains_refusals():
    with pytest.raises(DataError, match="^1 stiffness strokes but 2 damping strokes$"):
        imp.StrokeGains((np.zeros((2, 3)),), (np.zeros((2, 3)), np.zeros((2, 3))))
    for k, b in ((np.zeros((2, 2)), np.zeros((2, 2))), (np.zeros((2, 3)), np.zeros((3, 3))),
                 (np.zeros((0, 3)), np.zeros((0, 3))), (np.zeros(3), np.zeros(3))):
        with pytest.raises(DataError, match=r"^stroke 0: stiffness \(.*\) and damping \(.*\) "
                                            r"must both be \(n_s, 3\)$"):
            imp.StrokeGains((k,), (b,))
    for k, b in ((np.full((1, 3), np.nan), np.zeros((1, 3))),
                 (np.zeros((1, 3)), np.full((1, 3), np.inf))):
        with pytest.raises(DataError, match="^stroke 0: stiffness or damping contains NaN$"):
            imp.StrokeGains((k,), (b,))
    g = imp.StrokeGains(([[100, 200, 300]],), ([[1, 2, 3]],))  # integers become floats
    assert g.stiffness[0].dtype == float and g.damping[0].dtype == float
    assert isinstance(g.stiffness, tuple) and g.counts == (1,)


def test_summary_of_gains(cfg):
    g = imp.StrokeGains.from_stiffness([np.array([[200.0, 400, 900], [800, 400, 100]]),
                                        np.array([[1200.0, 600, 300]])], cfg)
    s = g.summary([2.0, 2.0, 2.0])
    assert list(s) == ["k_min", "k_mean", "k_max", "b_min", "b_max", "zeta_min", "zeta_max"]
    assert s["k_min"] == [200.0, 400.0, 100.0] and s["k_max"] == [1200.0, 600.0, 900.0]
    np.testing.assert_allclose(s["k_mean"], [2200 / 3, 1400 / 3, 1300 / 3])
    np.testing.assert_allclose(s["b_min"], 0.5 * np.sqrt([200, 400, 100]))
    np.testing.assert_allclose(s["b_max"], 0.5 * np.sqrt([1200, 600, 900]))
    np.testing.assert_allclose(s["zeta_min"], 1 / (4 * np.sqrt(2)))  # the paper's law: constant
    np.testing.assert_allclose(s["zeta_max"], 1 / (4 * np.sqrt(2)))
    mixed = imp.StrokeGains((np.array([[0.0, 100, 100], [100.0, 100, 100]]),),
                            (np.array([[0.0, 5, 5], [5.0, 5, 5]]),))
    z = mixed.summary([1.0, 1.0, 1.0])  # ζ of K = 0, B = 0 is undefined: left out
    assert z["zeta_min"] == z["zeta_max"] == [pytest.approx(0.25)] * 3


def test_constant_stiffness_edges():
    k = imp.constant_stiffness(1, 800)
    assert k.shape == (1, 3) and k.dtype == float and np.all(k == 800.0)
    np.testing.assert_array_equal(imp.constant_stiffness(2, [100, 0, 300]),
                                  [[100.0, 0.0, 300.0]] * 2)  # zero is allowed
    with pytest.raises(DataError, match="^constant stiffness needs n ≥ 1 waypoints, got 0$"):
        imp.constant_stiffness(0, 800)
    for bad in ([100, -1, 300], [np.nan, 1, 1], -0.5):
        with pytest.raises(DataError, match=r"^stiffness must be finite and ≥ 0, got \["):
            imp.constant_stiffness(2, bad)


def test_desired_stiffness_shapes(cfg):
    with pytest.raises(DataError, match=r"^stiffness must be \(n, 3\), got shape \(2, 2\)$"):
        imp.desired_stiffness(np.zeros((2, 2)), np.zeros((2, 2)), cfg)
    with pytest.raises(DataError, match=r"^stiffness must be \(n, 3\), got shape \(3,\)$"):
        imp.desired_stiffness(np.zeros(3), np.zeros(3), cfg)


def test_damping_from_stiffness_refusals_and_integers(cfg):
    with pytest.raises(DataError, match="^stiffness contains NaN or infinite values$"):
        imp.paper_damping([np.nan])
    with pytest.raises(DataError, match=r"^stiffness must be ≥ 0 to derive damping \(min -5 N/m\)$"):
        imp.ratio_damping([100.0, -5.0, 1.0], 0.7, [1.0, 1.0, 1.0])
    np.testing.assert_allclose(imp.ratio_damping([200, 800, 0], 1, [2, 2, 2]), [40.0, 80.0, 0.0])
    np.testing.assert_allclose(imp.paper_damping([[100, 400, 0]]), [[5.0, 10.0, 0.0]])


@pytest.mark.filterwarnings("error")  # K = 0 gives inf or NaN, quietly
def test_damping_ratio_of_zero_stiffness():
    z = imp.damping_ratio([0.0, 0.0, 200.0], [5, 0, 40], [2, 2, 2])
    assert np.isinf(z[0]) and np.isnan(z[1]) and z[2] == pytest.approx(1.0)


def test_transfer_gains(cfg, paper_protocol):
    k, b = imp.transfer_gains(with_(cfg, transfer_stiffness=(400, 900, 1200)))
    assert k.dtype == float and k.tolist() == [400.0, 900.0, 1200.0]
    np.testing.assert_allclose(b, [10.0, 15.0, np.sqrt(1200) / 2])
    k, b = imp.transfer_gains(paper_protocol.impedance)  # the damping-ratio law
    np.testing.assert_allclose(b, imp.damping(k, paper_protocol.impedance))
    assert b[0] == pytest.approx(2 * 0.7 * np.sqrt(1200 * 8.0))


def test_psi_of_integers_and_per_axis_pi():
    np.testing.assert_allclose(imp.psi([[0, 0]], [1, 2], 2), np.tanh((2 * -np.array([1, 4]) -
                                                                     np.array([1, 2])) / 2)[None])
