"""Planning a study: how many participants the paired comparisons need, and what a sweep says.

**Analytic power** (``statsmodels.stats.power.TTestPower``). The study compares methods with
paired t-tests on per-participant means (:mod:`~teachingbot_cli.analysis.stats`), i.e. a
one-sample t-test of the differences d_i against 0. With the standardised effect
d_z = mean(d) / SD(d), the test statistic follows a noncentral t with n − 1 degrees of freedom
and noncentrality d_z·√n, and the power at level α (two-sided) is

    P(|T| > t_{1 − α/2, n − 1}),   T ~ t'(n − 1, d_z·√n).

The participants needed are the smallest whole n whose power reaches the target (statsmodels
solves for a real n; it is rounded up and the power at that n is reported, as G*Power does for
"matched pairs"). Holm's step-down correction over the m comparisons of one metric tests the
smallest p-value at α/m; since Holm rejects every hypothesis Bonferroni rejects, planning each
comparison at α/m guarantees at least the target power under Holm (a lower bound — the later
steps test at larger levels).

**Simulation-based power** from a sweep's replicates (:mod:`~teachingbot_cli.study.sweep`): each
replicate is a whole simulated study, so the share of replicates whose paired test has p < α is
an estimate of the power at the study's n, under the simulator's hypotheses. Its 95 % interval
is the exact Clopper–Pearson ("beta") binomial interval
(``statsmodels.stats.proportion.proportion_confint``), which never undercovers, unlike the normal
approximation at shares near 0 or 1 and the few replicates a sweep affords.

Effects are taken from the command line or from a pilot study's ``results.json`` (the analysis
output: ``tests.results[]`` holds each comparison's n, d_z and p). A pilot's d_z is itself an
estimate: its 95 % interval (from the noncentral t, exact for normal differences) is reported
beside it, and the n for its lower bound shows how much the plan rests on the pilot's luck.
"""

from __future__ import annotations

import itertools
import json
import math
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from teachingbot_cli.errors import DataError, TBError

ALTERNATIVES = ("two-sided", "larger", "smaller")
MAX_N = 100_000
"""Above this many participants the plan is reported as unreachable rather than solved for."""


@dataclass(frozen=True)
class Comparison:
    """One paired comparison: ``metric``, methods ``a − b``, its effect d_z (and, from a pilot,
    the n and p it was estimated with)."""

    metric: str
    a: str
    b: str
    d_z: float | None = None
    pilot_n: int | None = None
    pilot_p: float | None = None

    @property
    def label(self) -> str:
        return f"{self.metric}: {self.a} − {self.b}"


@dataclass(frozen=True)
class PlanRow:
    """Participants needed for one comparison at one target power."""

    metric: str
    a: str
    b: str
    d_z: float | None
    target_power: float
    alpha: float
    correction: str  #: "none" or "holm" (planned at alpha / family)
    family: int  #: comparisons of this metric (Holm's m)
    alpha_per_test: float
    n: int | None  #: None: no effect given, d_z = 0, or more than MAX_N
    achieved_power: float | None
    note: str = ""
    pilot_n: int | None = None
    pilot_p: float | None = None
    d_z_ci_low: float | None = None
    d_z_ci_high: float | None = None
    n_at_ci_low: int | None = None

    def to_json(self) -> dict[str, Any]:
        return {k: (_num(v) if isinstance(v, float) else v) for k, v in asdict(self).items()}


def _check(alpha: float, power: float | None = None, alternative: str = "two-sided") -> None:
    if not 0 < alpha < 1:
        raise TBError(f"alpha = {alpha}: must be between 0 and 1 (e.g. 0.05)")
    if power is not None and not 0 < power < 1:
        raise TBError(f"power = {power}: must be between 0 and 1 (e.g. 0.8)")
    if alternative not in ALTERNATIVES:
        raise TBError(f"alternative {alternative!r}: use {', '.join(ALTERNATIVES)}")


def power_at(d_z: float, n: int, alpha: float = 0.05, alternative: str = "two-sided") -> float:
    """Power of the paired t-test with ``n`` participants for effect ``d_z``."""
    from statsmodels.stats.power import TTestPower

    _check(alpha, None, alternative)
    if n < 2:
        raise TBError(f"n = {n}: a paired t-test needs at least 2 participants")
    return float(TTestPower().power(effect_size=abs(d_z) if alternative == "two-sided" else d_z,
                                    nobs=n, alpha=alpha, alternative=alternative))


def participants_needed(d_z: float, power: float = 0.8, alpha: float = 0.05,
                        alternative: str = "two-sided") -> tuple[int | None, float | None, str]:
    """Smallest whole n reaching ``power`` (≥ 2), the power at that n, and a note when there is
    none (d_z = 0, an effect in the wrong direction for a one-sided test, or n > MAX_N)."""
    from statsmodels.stats.power import TTestPower

    _check(alpha, power, alternative)
    if not math.isfinite(d_z):
        return None, None, "no effect size"
    effect = abs(d_z) if alternative == "two-sided" else d_z
    if effect == 0 or (alternative == "larger" and effect < 0) or (
            alternative == "smaller" and effect > 0):
        return None, None, "no power gain with n: the effect is 0 or in the other direction"
    tp = TTestPower()

    def pw(n: int) -> float:
        return float(tp.power(effect_size=effect, nobs=n, alpha=alpha, alternative=alternative))

    if pw(MAX_N) < power:
        return None, None, f"needs more than {MAX_N} participants"
    if pw(2) >= power:
        return 2, pw(2), ""
    try:
        real_n = float(tp.solve_power(effect_size=effect, nobs=None, alpha=alpha, power=power,
                                      alternative=alternative))
    except Exception:  # statsmodels' root finder: fall back to the search below
        real_n = float("nan")
    n = max(2, math.ceil(real_n - 1e-9)) if math.isfinite(real_n) else 2
    # the solver's real n is rounded up; make sure it is the smallest whole n that reaches it
    while n > 2 and pw(n - 1) >= power:
        n -= 1
    while pw(n) < power:
        n += 1
    return n, pw(n), ""


def d_z_interval(d_z: float, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Exact confidence interval of d_z from ``n`` paired observations: the noncentrality λ of
    the noncentral t for which the observed t = d_z·√n is at the interval's quantiles, / √n."""
    from scipy import optimize, stats

    if n < 2 or not math.isfinite(d_z):
        return float("nan"), float("nan")
    t_obs = d_z * math.sqrt(n)
    df = n - 1
    lo_q, hi_q = 0.5 + confidence / 2, 0.5 - confidence / 2

    def root(q: float) -> float:
        f = lambda lam: float(stats.nct.cdf(t_obs, df, lam)) - q  # noqa: E731
        span = 10.0 + abs(t_obs) * 2
        return float(optimize.brentq(f, t_obs - span, t_obs + span, xtol=1e-10))

    return root(lo_q) / math.sqrt(n), root(hi_q) / math.sqrt(n)


def family_sizes(comparisons: Iterable[Comparison]) -> dict[str, int]:
    """Holm's m per metric: how many comparisons of each metric are planned together."""
    out: dict[str, int] = {}
    for c in comparisons:
        out[c.metric] = out.get(c.metric, 0) + 1
    return out


def plan(comparisons: Sequence[Comparison], *, alpha: float = 0.05,
         powers: Sequence[float] = (0.8, 0.9), holm: bool = False,
         alternative: str = "two-sided", family: dict[str, int] | None = None) -> list[PlanRow]:
    """Participants needed for every comparison at every target power (and, with ``holm``, at
    α/m with m the comparisons of its metric — ``family`` overrides m per metric)."""
    _check(alpha, None, alternative)
    for p in powers:
        _check(alpha, p, alternative)
    sizes = {**family_sizes(comparisons), **(family or {})}
    rows = []
    for c in comparisons:
        m = sizes.get(c.metric, 1) if holm else 1
        a = alpha / m
        ci = (None, None)
        if c.d_z is not None and c.pilot_n is not None and c.pilot_n >= 2:
            ci = tuple(_num(x) for x in d_z_interval(c.d_z, c.pilot_n))
        for target in powers:
            if c.d_z is None:
                n, achieved, note = None, None, "no effect size given"
            else:
                n, achieved, note = participants_needed(c.d_z, target, a, alternative)
            n_low = None
            if ci[0] is not None and c.d_z is not None:
                # the bound of the interval nearer to 0 (the pessimistic plan)
                bound = ci[0] if c.d_z > 0 else ci[1]
                if bound is not None and bound * c.d_z > 0:
                    n_low = participants_needed(bound, target, a, alternative)[0]
            rows.append(PlanRow(c.metric, c.a, c.b, c.d_z, target, alpha,
                                "holm" if holm else "none", m, a, n, achieved, note,
                                c.pilot_n, c.pilot_p, ci[0], ci[1], n_low))
    return rows


# ---------------------------------------------------------------------------------------------
# Where the comparisons come from


def protocol_comparisons(methods: Sequence[str], guided: Iterable[str],
                         metrics: Sequence[str] = ("m1", "m2", "force")) -> list[Comparison]:
    """The paired comparisons the analysis makes for a protocol's methods
    (:func:`~teachingbot_cli.analysis.results.paired_tests`): every two methods for M1 and M2,
    every two guided methods for the force."""
    guided = set(guided)
    out = []
    for metric in metrics:
        have = [m for m in methods if metric != "force" or m in guided]
        out += [Comparison(metric, a, b) for a, b in itertools.combinations(have, 2)]
    return out


def parse_effects(specs: Sequence[str], known: Sequence[Comparison] | None = None
                  ) -> list[Comparison]:
    """``--effect`` values: ``0.5`` (one comparison, named ``d``), ``m1:TeachingBot-FC=0.5``, or
    ``m1=0.5`` (every comparison of that metric in ``known``)."""
    out: list[Comparison] = []
    for spec in specs:
        text = spec.strip()
        name, sep, value = text.rpartition("=")
        try:
            d = float(value if sep else text)
        except ValueError:
            raise TBError(f"--effect {spec!r}: expected a number (d_z), METRIC=D_Z or "
                          "METRIC:A-B=D_Z, e.g. m1:TeachingBot-FC=0.5") from None
        if not math.isfinite(d):
            raise TBError(f"--effect {spec!r}: d_z must be a finite number")
        if not sep:
            out.append(Comparison("d", "A", "B", d))
            continue
        metric, colon, pair = name.partition(":")
        metric = metric.strip()
        if not colon:
            matches = [c for c in (known or []) if c.metric == metric]
            if not matches:
                metrics = sorted({c.metric for c in known or []})
                raise TBError(f"--effect {spec!r}: no comparisons of metric {metric!r}"
                              + (f" in this protocol (metrics: {', '.join(metrics)})"
                                 if metrics else "; give METRIC:A-B=D_Z"))
            out += [Comparison(c.metric, c.a, c.b, d) for c in matches]
            continue
        a, dash, b = pair.partition("-")
        if not dash or not a.strip() or not b.strip():
            raise TBError(f"--effect {spec!r}: name the comparison as METRIC:A-B, e.g. "
                          "m1:TeachingBot-FC=0.5")
        a, b = a.strip(), b.strip()
        if known is not None:
            hit = next((c for c in known if c.metric == metric and {c.a, c.b} == {a, b}), None)
            if hit is None:
                raise TBError(f"--effect {spec!r}: {metric}: {a} − {b} is not one of the "
                              "protocol's comparisons ("
                              + ", ".join(c.label for c in known) + ")")
            if (hit.a, hit.b) != (a, b):  # given as B − A: the same test, sign flipped
                a, b, d = hit.a, hit.b, -d
        out.append(Comparison(metric, a, b, d))
    return out


def pilot_comparisons(path: str | Path) -> tuple[list[Comparison], dict[str, Any]]:
    """The comparisons of a pilot study's analysis (``results.json`` of ``tb analyze --out``, or
    the folder holding it), with their observed d_z, n and p; and the pilot's protocol summary."""
    p = Path(path)
    if p.is_dir():
        p = p / "results.json"
    try:
        doc = json.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise DataError(f"{p}: not found (give the results.json written by `tb analyze --out "
                        "DIR`, or that folder)") from None
    except (OSError, UnicodeDecodeError) as e:
        raise DataError(f"{p}: cannot be read ({e})") from None
    except json.JSONDecodeError as e:
        raise DataError(f"{p}: not valid JSON ({e.msg} at line {e.lineno})") from None
    if not isinstance(doc, dict) or not str(doc.get("format", "")).startswith(
            "teachingbot-analysis/"):
        raise DataError(f"{p}: not a TeachingBot analysis (format "
                        f"{doc.get('format') if isinstance(doc, dict) else None!r}); give the "
                        "results.json of `tb analyze --out DIR`")
    try:
        tests = doc["tests"]["results"]
        out = [Comparison(t["metric"], t["a"], t["b"], _num(t.get("d_z")), t.get("n"),
                          _num(t.get("p"))) for t in tests]
    except (KeyError, TypeError) as e:
        raise DataError(f"{p}: tests.results is incomplete ({e})") from None
    return out, doc.get("protocol") or {}


# ---------------------------------------------------------------------------------------------
# Simulation-based power


@dataclass(frozen=True)
class SimulatedPower:
    """Share of a variant's replicates with p < α for one comparison, and its interval."""

    variant: str
    metric: str
    a: str
    b: str
    n_participants: int | None
    replicates: int  #: replicates with a p-value
    significant: int
    power: float | None
    ci_low: float | None
    ci_high: float | None
    alpha: float
    p_column: str  #: "p" or "p_holm"
    mean_d_z: float | None
    interval: str = "clopper-pearson"

    def to_json(self) -> dict[str, Any]:
        return {k: (_num(v) if isinstance(v, float) else v) for k, v in asdict(self).items()}


def binomial_interval(k: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Clopper–Pearson interval of k successes in n trials (statsmodels, method "beta")."""
    from statsmodels.stats.proportion import proportion_confint

    if n <= 0:
        return float("nan"), float("nan")
    lo, hi = proportion_confint(k, n, alpha=1 - confidence, method="beta")
    return float(lo), float(hi)


def simulated_power(tests, alpha: float = 0.05, holm: bool = False) -> list[SimulatedPower]:
    """From a sweep's per-replicate tests (a DataFrame or records with variant, replicate,
    metric, a, b, n, p, p_holm, d_z): power per variant × comparison."""
    import pandas as pd

    _check(alpha)
    df = pd.DataFrame(tests)
    col = "p_holm" if holm else "p"
    out = []
    if df.empty:
        return out
    order = list(dict.fromkeys(df["variant"]))
    for (variant, metric, a, b), g in df.groupby(["variant", "metric", "a", "b"], sort=False):
        p = pd.to_numeric(g[col], errors="coerce")
        valid = p.notna()
        k, n = int((p[valid] < alpha).sum()), int(valid.sum())
        lo, hi = binomial_interval(k, n)
        nn = pd.to_numeric(g["n"], errors="coerce").dropna()
        dz = pd.to_numeric(g["d_z"], errors="coerce").dropna()
        out.append(SimulatedPower(str(variant), metric, a, b,
                                  int(nn.median()) if len(nn) else None, n, k,
                                  k / n if n else None, lo, hi, alpha, col,
                                  float(dz.mean()) if len(dz) else None))
    out.sort(key=lambda r: order.index(r.variant))
    return out


def _num(v: Any) -> Any:
    if v is None:
        return None
    try:
        f = float(v)
    except (TypeError, ValueError):
        return None
    return f if math.isfinite(f) else None
