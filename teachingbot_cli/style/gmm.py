"""The learner's writing style of one stroke: a GMM over (t, x, y) and its regression (§III-C).

Data D_L = {(t_n, χ^{l,n})}: L writings of a stroke, each on the stroke's phase grid
``t = linspace(0, 1, n)``. The joint density is a mixture of Z Gaussians with full covariances,

    p(ξ) = Σ_z h_z N(ξ; μ_z, Σ_z),   ξ = [t, x, y],

fitted by EM: scikit-learn's ``GaussianMixture`` algorithm, compiled (:mod:`.em`; it agrees
with scikit-learn to far below a micrometre, tested). Gaussian mixture regression (GMR)
conditions it on t:

    h_z(t)  = h_z N(t; μ_z^t, Σ_z^tt) / Σ_k h_k N(t; μ_k^t, Σ_k^tt)         (responsibilities)
    μ̂_z(t) = μ_z^o + Σ_z^ot (Σ_z^tt)⁻¹ (t − μ_z^t)                       (component means)
    Σ̂_z    = Σ_z^oo − Σ_z^ot (Σ_z^tt)⁻¹ Σ_z^to                            (component covariances)
    μ̂(t)   = Σ_z h_z(t) μ̂_z(t)
    Σ̂(t)   = Σ_z h_z(t) (Σ̂_z + μ̂_z(t) μ̂_z(t)ᵀ) − μ̂(t) μ̂(t)ᵀ

EM settings. The fit is made in standardised units (t by its standard deviation, x and y by
one common spatial scale, so the stroke's shape is kept) and the parameters are mapped back, so
that metre-scale data cannot make a covariance singular; ``reg_covar`` is in those units.
EM starts from Z contiguous phase bins (each bin's mean, covariance and share of the samples),
which respects time and makes the fit deterministic: ``random_state`` does not change it.
On the study strokes a k-means start converges to the same fit in most cases (up to 1.2 mm
apart otherwise), and ``tol = 1e-4`` keeps the GMR mean within 0.09 mm (median; 0.8 mm at
worst) of a fully converged fit, against 0.17 mm (2.1 mm) for scikit-learn's default 1e-3
(measurements in ``docs/style.md``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from teachingbot_cli.errors import DataError, TBError
from teachingbot_cli.style.checks import phase_array, writings_array
from teachingbot_cli.style.config import StyleConfig
from teachingbot_cli.style.em import NOT_PD as EM_NOT_PD
from teachingbot_cli.style.em import OK as EM_OK
from teachingbot_cli.style.em import em_full

#: Every k-bin of the EM start must hold at least this many samples (d + 1 for ξ ∈ ℝ³) ...
MIN_SAMPLES_PER_COMPONENT = 4
#: ... spread over at least this many phase values, or the component cannot span time.
MIN_PHASES_PER_COMPONENT = 2


@dataclass(frozen=True)
class GMR:
    """GMR of a stroke at phases ``t`` (n of them) with Z components; metres and m²."""

    t: np.ndarray  #: (n,) query phases
    mean: np.ndarray  #: (n, 2) μ̂(t)
    cov: np.ndarray  #: (n, 2, 2) Σ̂(t)
    responsibilities: np.ndarray  #: (n, Z) h_z(t), rows sum to 1
    component_means: np.ndarray  #: (n, Z, 2) μ̂_z(t)
    component_covs: np.ndarray  #: (Z, 2, 2) Σ̂_z (independent of t for a scalar input)

    @property
    def n_components(self) -> int:
        return self.component_covs.shape[0]


def logsumexp_rows(a: np.ndarray) -> np.ndarray:
    """``scipy.special.logsumexp(a, axis=1, keepdims=True)`` of a real (n, k) array, bit for
    bit: the same operations in the same order as SciPy's (the largest entry of a row taken
    out of the sum and counted, log1p of the rest's share; where that is not finite, the
    direct log of the sum of exponentials), without importing ``scipy.special`` — whose
    array-API layer costs a session ~0.1 s of CPU for this one call site
    (tests/style/test_gmm_logsumexp.py compares the two)."""
    a = np.asarray(a, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        out_inf = np.log(np.sum(np.exp(a), axis=1, keepdims=True))
    with np.errstate(divide="ignore", invalid="ignore"):
        a_max = np.max(a, axis=1, keepdims=True)
        i_max = a == a_max
        rest = a.copy()
        rest[i_max] = -np.inf
        m = np.sum(i_max.astype(a.dtype), axis=1, keepdims=True, dtype=a.dtype)
        s = np.sum(np.exp(rest - a_max), axis=1, keepdims=True, dtype=a.dtype)
        s = np.where(s == 0, s, s / m)
        sgn = np.sign(s + 1) * np.sign(m)
        s = np.where(s < -1, -s - 2, s)
        out = np.log1p(s) + np.log(np.abs(m)) + a_max
        out[sgn < 0] = np.nan
    return np.where(np.isfinite(out), out, out_inf)


def gmr(weights: np.ndarray, means: np.ndarray, covariances: np.ndarray, t: np.ndarray) -> GMR:
    """Condition a mixture over [t, x, y] on t (input first); vectorised over t and z.

    ``weights`` (Z,), ``means`` (Z, 1 + d), ``covariances`` (Z, 1 + d, 1 + d); ``t`` (n,).
    """
    w = np.asarray(weights, dtype=float)
    mu = np.asarray(means, dtype=float)
    cov = np.asarray(covariances, dtype=float)
    t = np.asarray(t, dtype=float).reshape(-1)
    for name, a in (("weights", w), ("means", mu), ("covariances", cov), ("t", t)):
        if not np.all(np.isfinite(a)):
            raise DataError(f"gmr: {name} contain NaN or infinite values")
    mu_t, var_t = mu[:, 0], cov[:, 0, 0]
    # log h_z N(t; μ_z^t, Σ_z^tt), normalised over z in log space (far tails stay finite)
    dt = t[:, None] - mu_t[None, :]
    log_p = np.log(w)[None, :] - 0.5 * (np.log(2 * np.pi * var_t)[None, :] + dt**2 / var_t)
    resp = np.exp(log_p - logsumexp_rows(log_p))
    gain = cov[:, 1:, 0] / var_t[:, None]  # Σ_z^ot (Σ_z^tt)⁻¹, (Z, d)
    comp_means = mu[None, :, 1:] + gain[None, :, :] * dt[:, :, None]  # (n, Z, d)
    comp_covs = cov[:, 1:, 1:] - gain[:, :, None] * cov[:, None, 0, 1:]  # (Z, d, d)
    comp_covs = 0.5 * (comp_covs + np.swapaxes(comp_covs, 1, 2))
    mean = np.einsum("nz,nzd->nd", resp, comp_means)
    second = np.einsum("nz,zde->nde", resp, comp_covs) + np.einsum(
        "nz,nzd,nze->nde", resp, comp_means, comp_means
    )
    out_cov = second - mean[:, :, None] * mean[:, None, :]
    out_cov = 0.5 * (out_cov + np.swapaxes(out_cov, 1, 2))
    return GMR(t, mean, out_cov, resp, comp_means, comp_covs)


def phase_bins(t: np.ndarray, n_components: int) -> list[np.ndarray]:
    """Z contiguous groups of the distinct phase values, as equal in size as possible."""
    return np.array_split(np.unique(t), n_components)


def max_components(n_phases: int, n_writings: int) -> int:
    """The largest Z whose phase-bin start gives every component enough samples."""
    z = n_phases // MIN_PHASES_PER_COMPONENT
    while z > 0 and (n_phases // z) * n_writings < MIN_SAMPLES_PER_COMPONENT:
        z -= 1
    return z


def components_for(n_phases: int, n_writings: int, cfg: StyleConfig) -> int:
    """Z for a stroke of ``n_phases`` waypoints and ``n_writings`` writings: the protocol's Z,
    lowered to ``n // min_phase_samples_per_component`` and to what the data allow."""
    return max(1, min(cfg.n_components, n_phases // cfg.min_phase_samples_per_component,
                      max_components(n_phases, n_writings)))


class StyleModel:
    """GMM/GMR writing-style model of one stroke, in scikit-learn's estimator habits.

    Hyper-parameters in the constructor; :meth:`fit` takes the L writings ``(L, n, 2)`` (metres)
    on the phase grid ``t`` (default ``linspace(0, 1, n)``) and returns ``self``; fitted state
    ends in ``_``: ``weights_`` (Z,), ``means_`` (Z, 3), ``covariances_`` (Z, 3, 3) over
    [t, x, y] in phase and metres, ``n_iter_``, ``converged_``, ``lower_bound_`` (mean
    log-likelihood per sample, standardised units), ``offset_`` / ``scale_`` (the
    standardisation), ``t_`` (the training phase grid). :meth:`regress` gives the GMR.
    """

    def __init__(
        self,
        n_components: int = 8,
        *,
        reg_covar: float = 1e-4,
        tol: float = 1e-4,
        max_iter: int = 500,
        random_state: int = 0,
    ):
        self.n_components = n_components
        self.reg_covar = reg_covar
        self.tol = tol
        self.max_iter = max_iter
        self.random_state = random_state

    @classmethod
    def from_config(cls, cfg: StyleConfig, n_components: int | None = None) -> StyleModel:
        """The protocol's ``[style]`` settings (``n_components`` overrides Z, e.g. for a short
        stroke)."""
        z = cfg.n_components if n_components is None else n_components
        return cls(z, reg_covar=cfg.reg_covar, tol=cfg.tol, max_iter=cfg.max_iter)

    def _check_params(self) -> None:
        if not isinstance(self.n_components, int | np.integer) or self.n_components < 1:
            raise TBError(f"style: n_components = {self.n_components!r}: must be an integer >= 1")
        for name in ("reg_covar", "tol"):
            v = getattr(self, name)
            if not np.isfinite(v) or v <= 0:
                raise TBError(f"style: {name} = {v!r}: must be > 0")
        if self.max_iter < 1:
            raise TBError(f"style: max_iter = {self.max_iter!r}: must be >= 1")

    def fit(self, writings: np.ndarray, t: np.ndarray | None = None) -> StyleModel:
        """Fit the GMM to D_L = {(t_n, χ^{l,n})} by EM from a phase-bin start."""
        self._check_params()
        w = writings_array(writings, "style model")
        n_writings, n = w.shape[:2]
        t = np.linspace(0.0, 1.0, n) if t is None else phase_array(t, n, "style model")
        z = int(self.n_components)
        z_max = max_components(n, n_writings)
        if z > z_max:
            raise DataError(
                f"style model: Z = {z} components are too many for {n_writings} writings of "
                f"{n} waypoints (at most {z_max}: each component needs "
                f"{MIN_PHASES_PER_COMPONENT} phase samples and {MIN_SAMPLES_PER_COMPONENT} "
                "samples); lower [style] n_components"
            )
        data = np.column_stack([np.tile(t, n_writings), w.reshape(-1, 2)])
        offset = data.mean(axis=0)
        spatial = float(np.sqrt(data[:, 1:].var(axis=0).mean()))
        if spatial <= 1e-9:  # a nanometre: the writings are a single point
            raise DataError("style model: the writings of this stroke have no spatial extent; "
                            "check the extraction")
        scale = np.array([data[:, 0].std(), spatial, spatial])
        x = (data - offset) / scale

        try:
            means, precisions0, weights = self._phase_bin_start(x, data[:, 0], z)
            # the start's precisions enter EM as their Cholesky factors, as scikit-learn's
            # precisions_init does (Σ⁻¹ = L Lᵀ)
            pchol = np.linalg.cholesky(precisions0)
        except np.linalg.LinAlgError:
            status, n_iter = EM_NOT_PD, 0
        else:
            status, n_iter, converged, lower, cov = em_full(
                x, weights, means, pchol, float(self.reg_covar), float(self.tol),
                int(self.max_iter))
        if status != EM_OK:
            raise DataError(
                f"style model: a component's covariance is singular after {n_iter} EM "
                f"iterations (Z = {z} components, {n_writings} writings of {n} waypoints); "
                "raise [style] reg_covar or lower n_components")

        self.offset_ = offset
        self.scale_ = scale
        self.t_ = t
        self.n_writings_ = n_writings
        self.weights_ = weights
        self.means_ = offset + means * scale
        self.covariances_ = cov * scale[None, :, None] * scale[None, None, :]
        self.n_iter_ = int(n_iter)
        self.converged_ = bool(converged)
        self.lower_bound_ = float(lower)
        return self

    def _phase_bin_start(self, x: np.ndarray, t: np.ndarray, z: int):
        """Each of Z contiguous phase bins gives one component's mean, covariance and weight."""
        means = np.empty((z, 3))
        precisions = np.empty((z, 3, 3))
        weights = np.empty(z)
        eye = np.eye(3)
        for k, phases in enumerate(phase_bins(t, z)):
            sel = (t >= phases[0]) & (t <= phases[-1])
            xs = x[sel]
            means[k] = xs.mean(axis=0)
            c = np.cov(xs, rowvar=False, bias=True) + self.reg_covar * eye
            precisions[k] = np.linalg.inv(c)  # a 3×3 start value, well conditioned by reg_covar
            weights[k] = sel.sum()
        return means, precisions, weights / weights.sum()

    def _check_fitted(self) -> None:
        if not hasattr(self, "weights_"):
            raise TBError("style model is not fitted: call fit(writings) first")

    def regress(self, t: np.ndarray | None = None) -> GMR:
        """GMR at phases ``t`` (default: the training grid)."""
        self._check_fitted()
        tq = self.t_ if t is None else np.asarray(t, dtype=float).reshape(-1)
        if not np.all(np.isfinite(tq)):
            raise DataError("style model: query phases must be finite")
        return gmr(self.weights_, self.means_, self.covariances_, tq)

    def predict(self, t: np.ndarray | None = None) -> np.ndarray:
        """μ̂(t), ``(n, 2)`` metres."""
        return self.regress(t).mean
