"""`tb plan power` against independent truth: G*Power's published case, scipy's noncentral t,
a Monte Carlo of the test itself, and the beta quantiles of the Clopper–Pearson interval."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy import stats

from teachingbot_cli.analysis import power as pw
from tests.conftest import assert_one_line_error


def nct_power(d: float, n: int, alpha: float) -> float:
    """Two-sided power of the one-sample t-test from scipy's noncentral t (not statsmodels)."""
    df, lam = n - 1, d * math.sqrt(n)
    crit = stats.t.ppf(1 - alpha / 2, df)
    return float(stats.nct.sf(crit, df, lam) + stats.nct.cdf(-crit, df, lam))


def test_gpower_matched_pairs_case():
    """G*Power 3, t tests — means: difference from constant / matched pairs, a priori:
    d_z = 0.5, α = 0.05 two-tailed, power 0.80 → total sample size 34 (actual power 0.8078)."""
    n, achieved, note = pw.participants_needed(0.5, 0.8, 0.05)
    assert (n, note) == (34, "")
    assert achieved == pytest.approx(0.8078, abs=5e-5)


@pytest.mark.parametrize("d", [0.2, 0.5, 0.8, 1.2, -0.6])
@pytest.mark.parametrize("target", [0.8, 0.9])
def test_n_is_the_smallest_reaching_the_target_by_the_noncentral_t(d, target):
    n, achieved, _ = pw.participants_needed(d, target, 0.05)
    assert nct_power(abs(d), n, 0.05) >= target > nct_power(abs(d), n - 1, 0.05)
    assert achieved == pytest.approx(nct_power(abs(d), n, 0.05), abs=1e-6)
    assert pw.power_at(d, n, 0.05) == pytest.approx(achieved, abs=1e-9)


def test_power_matches_a_monte_carlo_of_the_paired_test():
    rng = np.random.default_rng(5)
    n, d, reps = 34, 0.5, 4000
    diffs = rng.normal(d, 1.0, size=(reps, n))
    share = float(np.mean(stats.ttest_1samp(diffs, 0.0, axis=1).pvalue < 0.05))
    assert share == pytest.approx(pw.power_at(d, n, 0.05), abs=0.02)  # SE 0.006


def test_holm_plans_each_comparison_at_alpha_over_m():
    known = pw.protocol_comparisons(["TeachingBot", "FC", "RGW"], ["TeachingBot", "RGW"])
    assert pw.family_sizes(known) == {"m1": 3, "m2": 3, "force": 1}
    rows = pw.plan(pw.parse_effects(["m1=0.5", "force:TeachingBot-RGW=0.5"], known),
                   holm=True, family=pw.family_sizes(known))
    m1 = [r for r in rows if r.metric == "m1" and r.target_power == 0.8]
    assert len(m1) == 3 and {r.alpha_per_test for r in m1} == {0.05 / 3}
    assert m1[0].n == pw.participants_needed(0.5, 0.8, 0.05 / 3)[0] > 34
    force = next(r for r in rows if r.metric == "force" and r.target_power == 0.8)
    assert (force.family, force.n) == (1, 34)


def test_an_effect_named_the_other_way_round_is_the_same_test():
    known = pw.protocol_comparisons(["TeachingBot", "FC"], [])
    (c,) = pw.parse_effects(["m2:FC-TeachingBot=0.4"], known)
    assert (c.a, c.b, c.d_z) == ("TeachingBot", "FC", -0.4)


def test_d_z_interval_is_exact_at_its_bounds():
    d, n = 0.5, 15
    lo, hi = pw.d_z_interval(d, n)
    t_obs = d * math.sqrt(n)
    assert stats.nct.cdf(t_obs, n - 1, lo * math.sqrt(n)) == pytest.approx(0.975, abs=1e-6)
    assert stats.nct.cdf(t_obs, n - 1, hi * math.sqrt(n)) == pytest.approx(0.025, abs=1e-6)
    assert lo < d < hi


def test_simulated_power_uses_the_clopper_pearson_interval():
    tests = [{"variant": "v", "replicate": r, "metric": "m1", "a": "A", "b": "B", "n": 15,
              "p": 0.01 if r < 15 else 0.4, "p_holm": 0.03 if r < 12 else 0.5, "d_z": 0.7}
             for r in range(20)]
    (s,) = pw.simulated_power(tests, alpha=0.05)
    assert (s.significant, s.replicates, s.power) == (15, 20, 0.75)
    assert s.ci_low == pytest.approx(stats.beta.ppf(0.025, 15, 6), abs=1e-9)
    assert s.ci_high == pytest.approx(stats.beta.ppf(0.975, 16, 5), abs=1e-9)
    (h,) = pw.simulated_power(tests, alpha=0.05, holm=True)
    assert (h.significant, h.p_column) == (12, "p_holm")


def _pilot(tmp_path):
    doc = {"format": "teachingbot-analysis/1", "protocol": {"name": "pilot", "digest": "x"},
           "tests": {"results": [
               {"metric": "m1", "a": "TeachingBot", "b": "FC", "n": 15, "d_z": 0.66, "p": 0.02},
               {"metric": "m1", "a": "TeachingBot", "b": "RGW", "n": 15, "d_z": -0.2, "p": 0.4},
               {"metric": "m1", "a": "FC", "b": "RGW", "n": 15, "d_z": None, "p": None}]}}
    path = tmp_path / "results.json"
    path.write_text(json.dumps(doc), encoding="utf-8")
    return path


def test_cli_plans_from_effects_and_from_a_pilot(tb, tmp_path):
    res = tb("plan", "power", "--effect", "0.5", "--json")
    assert res.exit_code == 0, res.stderr
    (a, b) = json.loads(res.stdout)["plan"]
    assert (a["target_power"], a["n"], b["target_power"], b["n"]) == (0.8, 34, 0.9, 44)
    res = tb("plan", "power", "--pilot", str(_pilot(tmp_path)), "--holm", "--json")
    assert res.exit_code == 0, res.stderr
    rows = json.loads(res.stdout)["plan"]
    first = next(r for r in rows if r["b"] == "FC" and r["target_power"] == 0.8)
    assert first["family"] == 3 and first["pilot_n"] == 15
    assert first["n"] == pw.participants_needed(0.66, 0.8, 0.05 / 3)[0]
    assert first["n_at_ci_low"] > first["n"]  # the pessimistic plan needs more
    missing = next(r for r in rows if r["a"] == "FC")
    assert missing["n"] is None and missing["note"]


@pytest.mark.parametrize("args,needle", [
    ((), "nothing to plan from"),
    (("--effect", "m1:A-B=0.5"), "not one of the protocol's comparisons"),
    (("--effect", "big"), "expected a number"),
    (("--effect", "0.5", "--alpha", "1.5"), "alpha"),
    (("--effect", "0.5", "--power", "80"), "power"),
])
def test_cli_bad_input_is_one_line(tb, args, needle):
    assert_one_line_error(tb("plan", "power", *args), needle)


def test_cli_bad_pilot_file_is_one_line(tb, tmp_path):
    bad = tmp_path / "results.json"
    bad.write_text("{not json", encoding="utf-8")
    assert_one_line_error(tb("plan", "power", "--pilot", str(bad)), "not valid JSON")
    bad.write_text(json.dumps({"format": "other"}), encoding="utf-8")
    assert_one_line_error(tb("plan", "power", "--pilot", str(bad)), "not a TeachingBot analysis")
    assert_one_line_error(tb("plan", "power", "--pilot", str(tmp_path / "none.json")),
                          "not found")
