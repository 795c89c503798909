"""Descriptive statistics and paired comparisons between teaching methods.

The paper compares methods with paired t-tests across participants (each participant learns
characters with every method): for one metric and two methods A, B, each participant gives the
mean of the metric over their characters taught with A and with B, and the test is on the
differences d_i = Ā_i − B̄_i (``scipy.stats.ttest_rel``):

    t = d̄ / (s_d / √n),  df = n − 1,  d_z = d̄ / s_d,
    95 % CI of the mean difference = d̄ ± t_{0.975, n−1} · s_d / √n,

with s_d the sample SD (ddof = 1). d_z is the standardised mean difference of paired data
(Cohen's d for repeated measures on the differences). Holm's step-down correction controls the
family-wise error over the comparisons of one metric (written here: it is ten lines, and
scipy has none).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np


@dataclass(frozen=True)
class Summary:
    """Mean ± SD (ddof = 1) of the finite values, and how many there were."""

    mean: float
    sd: float
    n: int

    def to_json(self) -> dict[str, float | int | None]:
        return {"mean": _num(self.mean), "sd": _num(self.sd), "n": self.n}


def describe(values) -> Summary:
    """Mean and sample SD of the finite values (SD is NaN for fewer than two)."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if len(v) == 0:
        return Summary(float("nan"), float("nan"), 0)
    sd = float(np.std(v, ddof=1)) if len(v) > 1 else float("nan")
    return Summary(float(np.mean(v)), sd, int(len(v)))


@dataclass(frozen=True)
class PairedTest:
    """A paired t-test of ``a − b`` over ``n`` participants."""

    metric: str
    a: str
    b: str
    n: int
    mean_a: float
    mean_b: float
    mean_diff: float
    sd_diff: float
    t: float
    df: int
    p: float
    d_z: float
    ci_low: float
    ci_high: float
    participants: tuple[str, ...] = ()
    p_holm: float | None = None
    note: str = ""

    def to_json(self) -> dict:
        d = asdict(self)
        d["participants"] = list(self.participants)
        return {k: (_num(v) if isinstance(v, float) else v) for k, v in d.items()}


def paired_test(a, b, *, metric: str = "", names: tuple[str, str] = ("a", "b"),
                participants: tuple[str, ...] = (), confidence: float = 0.95) -> PairedTest:
    """Paired t-test of ``a`` against ``b`` (same participants, same order; pairs with a
    non-finite member are dropped). Fewer than two pairs, or differences that are all equal,
    give NaN statistics with a note instead of an error."""
    from scipy import stats

    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    if a.shape != b.shape or a.ndim != 1:
        raise ValueError(f"paired samples need equal 1-D shapes, got {a.shape} and {b.shape}")
    if participants and len(participants) != len(a):
        raise ValueError(f"{len(participants)} participant names for {len(a)} pairs")
    keep = np.isfinite(a) & np.isfinite(b)
    who = tuple(p for p, k in zip(participants, keep, strict=False) if k) if participants else ()
    a, b = a[keep], b[keep]
    n = int(len(a))
    d = a - b
    nan = float("nan")
    base = dict(metric=metric, a=names[0], b=names[1], n=n,
                mean_a=float(a.mean()) if n else nan, mean_b=float(b.mean()) if n else nan,
                mean_diff=float(d.mean()) if n else nan, participants=who)
    if n < 2:
        return PairedTest(**base, sd_diff=nan, t=nan, df=max(n - 1, 0), p=nan, d_z=nan,
                          ci_low=nan, ci_high=nan,
                          note=f"{n} participant(s) with both methods: a paired test needs 2")
    sd = float(np.std(d, ddof=1))
    if sd == 0.0:
        return PairedTest(**base, sd_diff=0.0, t=nan, df=n - 1, p=nan, d_z=nan,
                          ci_low=float(d.mean()), ci_high=float(d.mean()),
                          note="all differences are equal: t is undefined")
    res = stats.ttest_rel(a, b)
    half = t_half_width(sd, n, confidence)
    return PairedTest(**base, sd_diff=sd, t=float(res.statistic), df=n - 1,
                      p=float(res.pvalue), d_z=float(d.mean() / sd),
                      ci_low=float(d.mean() - half), ci_high=float(d.mean() + half))


def t_half_width(sd: float, n: int, confidence: float) -> float:
    """Half the width of the t-interval of a mean of ``n`` values of sample SD ``sd``:
    t_{(1 + confidence) / 2, n − 1} · sd / √n."""
    from scipy import stats

    return float(stats.t.ppf(0.5 + confidence / 2, n - 1)) * sd / np.sqrt(n)


def holm(pvalues) -> np.ndarray:
    """Holm's step-down adjusted p-values (NaN entries stay NaN and are not counted).

    Sort the m p-values ascending, p_(1) ≤ … ≤ p_(m); the adjusted value of the k-th is
    max_{j ≤ k} min(1, (m − j + 1) · p_(j)): reject H_(k) at level α iff its adjusted p ≤ α.
    """
    p = np.asarray(pvalues, dtype=float)
    out = np.full(p.shape, np.nan)
    ok = np.flatnonzero(np.isfinite(p))
    m = len(ok)
    if m == 0:
        return out
    order = ok[np.argsort(p[ok], kind="stable")]
    scaled = np.minimum(1.0, (m - np.arange(m)) * p[order])
    out[order] = np.maximum.accumulate(scaled)
    return out


def _num(v: float) -> float | None:
    """JSON-safe: NaN and ±inf become null."""
    return float(v) if v is not None and np.isfinite(v) else None
