"""GMR-GP: training waypoints that keep the learner's style and pass the via-points (§III-E).

This model is the paper's own contribution and is written here by hand (numpy/scipy linear
algebra only). For one stroke with n waypoints on the phase grid t:

Prior. A multi-output GP over χ(t) ∈ ℝ² whose mean is the GMR mean μ̂(t) and whose kernel is
k(t, t′) = Σ_z h_z(t) h_z(t′) Σ̂_z k_z(t, t′) (:mod:`teachingbot_cli.style.kernels`): mean
vector μ₀ ∈ ℝ^{2n} and Gram matrix K ∈ ℝ^{2n×2n}, point-major. With ``floor = "gmr"`` K also
holds the smooth floor F that makes the prior's variance the GMR's Σ̂(t) (``kernels``).

Given the writings D_L. Every writing χ^l = f + ε^l, all on the same grid, ε^l ~ N(0, Σ_ε)
independently across writings. The paper's ε_t ~ N(0, σ_L²) is Σ_ε = σ_L² I (``noise =
"white"``). The protocol's reading (``noise = "matern52"``) is Σ_ε = (σ_L² M_ε + σ_w² I) ⊗ I₂
with M_ε a Matérn correlation over the stroke's arc length (``noise_length_m``, converted to
phase by the style mean's length) and a small white part σ_w (``noise_white_m``): a writing
deviates from the learner's path smoothly, as hands do. That makes a narrow bend away from the
writings improbable, so a via-point's pull spreads over the stroke instead of kinking it; the
white part absorbs what neither the prior nor the smooth noise can explain (the GMR mean's
own sharp misfits), which otherwise splits into large opposite parts. Measurements and the
choice of values are in ``docs/style.md``. L such writings condition the GP exactly as their
mean χ̄ with noise Σ_ε/L does (the quadratic form splits into L (χ̄ − f)ᵀΣ_ε⁻¹(χ̄ − f) and a
part free of f), an L-fold smaller system:

    μ_L = μ₀ + K (K + Σ_ε/L)⁻¹ (χ̄ − μ₀),      Σ_L = K − K (K + Σ_ε/L)⁻¹ K.

Given the via-points D_V = {(t_h, χ_c^h)}, H of them, noise σ_V²: the same formulas with the
rows of the via-points (K_VV + σ_V² I, K_*V).

Fusion. p(χ* | D_L, D_V) ∝ p(χ* | D_L) p(χ* | D_V), a product of two Gaussians over the whole
2n-vector (not waypoint by waypoint: the blocks are correlated, and fusing 2×2 blocks alone
moves the mean by 1–3 mm on the study's strokes). Without any inverse, by a Cholesky
factor of S = Σ_L + Σ_V (+ jitter I):

    Σ = Σ_L S⁻¹ Σ_V,      μ = μ₀ + Σ_V S⁻¹ (μ_L − μ₀) + Σ_L S⁻¹ (μ_V − μ₀),

which equals (Σ_L⁻¹ + Σ_V⁻¹)⁻¹ and Σ(Σ_L⁻¹μ_L + Σ_V⁻¹μ_V) because Σ_V S⁻¹ + Σ_L S⁻¹ = I;
written about μ₀, the jitter shrinks only the residuals (towards the learner's style), never the
absolute positions. With a smooth writing noise both factors pin some directions almost
exactly (the writings their fine shape, the via-points their points), so S has eigenvalues far
below (1 µm)²: the jitter must be smaller still ((1 nm)² in the protocol; (1 µm)² moved the mean
by up to 0.18 mm from the exact product). Both factors contain the GMR prior, so the prior is used twice (with no
data and far from via-points the fused covariance is K/2): that is the paper's model, kept.

Training waypoints are one joint sample of N(μ, Σ) (Cholesky of Σ + jitter I), never point by
point, or the posterior mean.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.linalg import LinAlgError, cho_solve, cholesky, solve_triangular

from teachingbot_cli.errors import DataError, TBError
from teachingbot_cli.style.checks import writings_array
from teachingbot_cli.style.config import GPConfig, StyleConfig
from teachingbot_cli.style.gmm import GMR
from teachingbot_cli.style.kernels import (
    gmr_floor,
    gmr_kernel,
    noise_correlation,
    scalar_kernel,
)

#: A failing Cholesky retries with the jitter multiplied by 10, at most this many times.
JITTER_RETRIES = 6
#: Added to the diagonal of the (unitless) noise correlation R_ε only if its Cholesky fails:
#: a very long correlation length makes R_ε nearly all ones.
NOISE_CORR_JITTER = 1e-10


def _plus_diagonal(a: np.ndarray, d: float) -> np.ndarray:
    """``a + d·I`` without forming I: the same sums (a_ij + 0 off the diagonal, a_ii + d on
    it), so the same bits."""
    out = a + 0.0
    out.flat[:: len(a) + 1] += d
    return out


def robust_cholesky(a: np.ndarray, jitter: float, always: bool = False) -> tuple[np.ndarray, float]:
    """Lower Cholesky factor of ``a`` (+ jitter·I), and the jitter actually added (m²).

    With ``always`` the jitter is added from the start; otherwise only if the plain factor
    fails. Each further failure multiplies the jitter by 10 (``JITTER_RETRIES`` times).
    """
    added = jitter if always else 0.0
    for _ in range(JITTER_RETRIES + 1):
        try:
            return cholesky(_plus_diagonal(a, added) if added else a, lower=True,
                            check_finite=False), added
        except LinAlgError:
            added = jitter if added == 0.0 else added * 10.0
    raise TBError(f"gp: covariance not positive definite even with jitter {added / 10:g} m²; "
                  "raise [gp] jitter or the noise levels")


@dataclass(frozen=True)
class GaussianPath:
    """A Gaussian over a stroke's n waypoints: ``mean`` (n, 2) metres, ``cov`` (2n, 2n) m²
    in point-major order (entry (2i + a, 2j + b) couples axis a of point i, axis b of point j).
    """

    mean: np.ndarray
    cov: np.ndarray

    @property
    def n(self) -> int:
        return len(self.mean)

    @property
    def point_cov(self) -> np.ndarray:
        """The (n, 2, 2) blocks on the diagonal: each waypoint's own covariance."""
        n = self.n
        c = self.cov.reshape(n, 2, n, 2)
        return c[np.arange(n), :, np.arange(n), :]

    @property
    def std(self) -> np.ndarray:
        """Per-waypoint, per-axis standard deviation, (n, 2) metres."""
        return np.sqrt(np.clip(np.diagonal(self.cov), 0.0, None)).reshape(self.n, 2)

    def sample(
        self, rng: np.random.Generator, jitter: float, size: int | None = None
    ) -> tuple[np.ndarray, float]:
        """Joint sample(s) over all n waypoints, ``(n, 2)`` or ``(size, n, 2)``, and the jitter
        (m²) that made Σ + jitter·I factorisable."""
        chol, used = robust_cholesky(self.cov, jitter, always=True)
        k = 1 if size is None else size
        z = rng.standard_normal((2 * self.n, k))
        draws = (self.mean.reshape(-1)[:, None] + chol @ z).T.reshape(k, self.n, 2)
        return (draws[0] if size is None else draws), used


def _finite(where: str, **arrays) -> None:
    """NaN or infinity would come out as a plan of NaN waypoints: refused, naming the input."""
    for name, a in arrays.items():
        if not np.all(np.isfinite(np.asarray(a, dtype=float))):
            raise DataError(f"gp {where}: {name} contains NaN or infinite values")


def _flat_index(points: np.ndarray) -> np.ndarray:
    """Rows of the 2n-vector that belong to the given waypoint indices (both axes)."""
    return (2 * np.asarray(points, dtype=np.intp)[:, None] + np.arange(2)).reshape(-1)


def condition(
    prior: GaussianPath,
    points: np.ndarray,
    values: np.ndarray,
    noise: float | np.ndarray,
    jitter: float,
) -> GaussianPath:
    """GP posterior given noisy observations ``values`` (k, 2) of the waypoints ``points``.

    μ = μ₀ + K_*o (K_oo + N)⁻¹ (y − μ₀,o), Σ = K − K_*o (K_oo + N)⁻¹ K_o*, via a Cholesky
    factor of K_oo + N (jitter added only if that fails). ``noise`` N is a variance (m², white
    noise: N = s I) or the ``(2k, 2k)`` point-major covariance of the observations' noise.
    """
    _finite("condition", prior=prior.mean, prior_cov=prior.cov, values=values, noise=noise)
    idx = _flat_index(points)
    k_so = prior.cov[:, idx]  # (column-major: the products below are summed in that layout)
    # every waypoint observed (the writings): K_oo is K_so itself, no second copy
    every = len(idx) == len(prior.cov) and np.array_equal(idx, np.arange(len(idx)))
    k_oo_prior = k_so if every else k_so[idx]
    n_mat = np.asarray(noise, dtype=float)
    if n_mat.ndim == 0:
        k_oo = _plus_diagonal(k_oo_prior, float(n_mat))  # K + s·I
    elif n_mat.shape != (len(idx), len(idx)):
        raise DataError(f"gp: noise covariance has shape {n_mat.shape}, the {len(points)} "
                        f"observed waypoints need ({len(idx)}, {len(idx)})")
    else:
        k_oo = k_oo_prior + n_mat
    chol, _ = robust_cholesky(k_oo, jitter)
    resid = np.asarray(values, float).reshape(-1) - prior.mean.reshape(-1)[idx]
    mean = prior.mean.reshape(-1) + k_so @ cho_solve((chol, True), resid, check_finite=False)
    v = solve_triangular(chol, k_so.T, lower=True, check_finite=False)
    cov = prior.cov - v.T @ v
    return GaussianPath(mean.reshape(-1, 2), 0.5 * (cov + cov.T))


def fuse(
    given_l: GaussianPath, given_v: GaussianPath, prior_mean: np.ndarray, jitter: float
) -> GaussianPath:
    """Product of two Gaussians over the whole vector, in the inverse-free Cholesky form.

    Σ = Σ_L S⁻¹ Σ_V, μ = μ₀ + Σ_V S⁻¹ (μ_L − μ₀) + Σ_L S⁻¹ (μ_V − μ₀), S = Σ_L + Σ_V + jitter I.
    """
    _finite("fuse", mean_l=given_l.mean, cov_l=given_l.cov, mean_v=given_v.mean,
            cov_v=given_v.cov, prior_mean=prior_mean)
    s_l, s_v = given_l.cov, given_v.cov
    chol, _ = robust_cholesky(s_l + s_v, jitter, always=True)
    x = cho_solve((chol, True), s_v, check_finite=False)  # S⁻¹ Σ_V; Σ_V S⁻¹ = xᵀ
    mu0 = np.asarray(prior_mean, float).reshape(-1)
    r_l = given_l.mean.reshape(-1) - mu0
    r_v = given_v.mean.reshape(-1) - mu0
    mean = mu0 + x.T @ r_l + s_l @ cho_solve((chol, True), r_v, check_finite=False)
    cov = s_l @ x
    return GaussianPath(mean.reshape(-1, 2), 0.5 * (cov + cov.T))


class GMRGP:
    """The GMR-GP of one stroke: prior from a :class:`~teachingbot_cli.style.gmm.GMR` on the
    stroke's phase grid, hyper-parameters from ``[gp]``."""

    def __init__(self, gmr: GMR, cfg: GPConfig):
        self.cfg = cfg
        self.t = gmr.t
        k_t = scalar_kernel(cfg.kernel, gmr.t, gmr.t, cfg.length_scale)
        kernel = gmr_kernel(gmr.responsibilities, gmr.component_covs, k_t)
        #: arc length of the style mean μ̂(t), metres: converts ``noise_length_m`` to phase
        self.stroke_length_m = float(np.linalg.norm(np.diff(gmr.mean, axis=0), axis=1).sum())
        if cfg.floor == "gmr" and self.stroke_length_m > 0:
            kernel = kernel + gmr_floor(gmr.cov, kernel, gmr.t,
                                        cfg.floor_length_m / self.stroke_length_m)
        self.prior = GaussianPath(gmr.mean.copy(), 0.5 * (kernel + kernel.T))
        #: R_ε (n, n) = Σ_ε / σ_L² per axis: M_ε + (σ_w/σ_L)² I for a Matérn noise, I for white
        #: noise (or for a stroke of no length)
        smooth = cfg.noise if self.noise_length_phase > 0 else "white"
        self.noise_corr = noise_correlation(smooth, self.n, self.noise_length_phase,
                                            (cfg.noise_white_m / cfg.sigma_l) ** 2)

    @property
    def n(self) -> int:
        return self.prior.n

    @property
    def noise_length_phase(self) -> float:
        """The writing noise's correlation length in phase units, ℓ_ε / (arc length of μ̂);
        0 for white noise (and for a stroke of no length)."""
        if self.cfg.noise == "white" or self.stroke_length_m <= 0:
            return 0.0
        return self.cfg.noise_length_m / self.stroke_length_m

    def writing_noise(self, n_writings: int = 1) -> np.ndarray:
        """Σ_ε / L = σ_L² R_ε ⊗ I₂ / L, ``(2n, 2n)`` point-major: the noise of the mean of
        ``n_writings`` writings."""
        return np.kron(self.noise_corr, np.eye(2)) * (self.cfg.sigma_l**2 / n_writings)

    def given_writings(self, writings: np.ndarray | None) -> GaussianPath:
        """p(χ* | D_L): conditioned on the mean of the L writings with noise Σ_ε/L.

        ``None`` (no writings) returns the prior."""
        if writings is None:
            return self.prior
        w = writings_array(writings, "gp", min_writings=1)
        if w.shape[1] != self.n:
            raise DataError(f"gp: writings have {w.shape[1]} waypoints, the stroke has {self.n}: "
                            "resample them to the reference stroke")
        noise = (self.cfg.sigma_l**2 / len(w) if self.cfg.noise == "white"
                 else self.writing_noise(len(w)))
        return condition(self.prior, np.arange(self.n), w.mean(axis=0), noise, self.cfg.jitter)

    def given_viapoints(self, indices: np.ndarray, values: np.ndarray) -> GaussianPath:
        """p(χ* | D_V): conditioned on the via-points (waypoint indices, (H, 2) metres)."""
        idx = np.asarray(indices, dtype=np.intp).reshape(-1)
        vals = np.asarray(values, dtype=float).reshape(-1, 2)
        if len(idx) != len(vals):
            raise DataError(f"gp: {len(idx)} via-point indices but {len(vals)} values")
        if len(idx) == 0:
            return self.prior
        if idx.min() < 0 or idx.max() >= self.n or len(np.unique(idx)) != len(idx):
            raise DataError(f"gp: via-point indices must be distinct and in 0..{self.n - 1}")
        if not np.all(np.isfinite(vals)):
            raise DataError("gp: via-point values contain NaN or infinite values")
        return condition(self.prior, idx, vals, self.cfg.sigma_v**2, self.cfg.jitter)

    def posterior(
        self, writings: np.ndarray | None, indices: np.ndarray, values: np.ndarray
    ) -> tuple[GaussianPath, GaussianPath, GaussianPath]:
        """(p(χ*|D_L), p(χ*|D_V), their fused product p(χ*|D_L, D_V))."""
        given_l = self.given_writings(writings)
        given_v = self.given_viapoints(indices, values)
        return given_l, given_v, fuse(given_l, given_v, self.prior.mean, self.cfg.jitter)

    def log_marginal_likelihood(self, writings: np.ndarray) -> float:
        """log p(χ^1, …, χ^L) under f ~ GP(μ₀, K), χ^l = f + ε^l, ε^l ~ N(0, Σ_ε).

        = log N(χ̄; μ₀, K + Σ_ε/L) − (L−1)/2·(D log 2π + log|Σ_ε|) − D/2·log L − SS_w/2,
        D = 2n, SS_w = Σ_l (χ^l − χ̄)ᵀ Σ_ε⁻¹ (χ^l − χ̄) (the within-writing part, free of f);
        with white noise log|Σ_ε| = D log σ_L² and SS_w = Σ_l ‖χ^l − χ̄‖² / σ_L².
        """
        w = writings_array(writings, "gp", min_writings=1)
        if w.shape[1] != self.n:
            raise DataError(f"gp: writings have {w.shape[1]} waypoints, the stroke has {self.n}: "
                            "resample them to the reference stroke")
        n_w, d = len(w), 2 * self.n
        var = self.cfg.sigma_l**2
        mean_w = w.mean(axis=0)
        # R_ε's factor: log|Σ_ε| = D log σ_L² + 2 log|R_ε| and rᵀΣ_ε⁻¹r = Σ_axes r_aᵀR_ε⁻¹r_a/σ_L²
        r_chol, _ = robust_cholesky(self.noise_corr, NOISE_CORR_JITTER)
        log_det_r = 2.0 * np.log(np.diag(r_chol)).sum()
        within = (w - mean_w).transpose(1, 0, 2).reshape(self.n, -1)  # (n, L·2): per axis
        z = solve_triangular(r_chol, within, lower=True, check_finite=False)
        ss_w = float((z**2).sum()) / var
        log_det_noise = d * np.log(var) + 2.0 * log_det_r

        noise_mean = np.kron(self.noise_corr, np.eye(2)) * (var / n_w)
        chol, _ = robust_cholesky(self.prior.cov + noise_mean, self.cfg.jitter)
        r = mean_w.reshape(-1) - self.prior.mean.reshape(-1)
        a = solve_triangular(chol, r, lower=True, check_finite=False)
        log_n = -0.5 * (a @ a) - np.log(np.diag(chol)).sum() - 0.5 * d * np.log(2 * np.pi)
        return float(log_n - 0.5 * (n_w - 1) * (d * np.log(2 * np.pi) + log_det_noise)
                     - 0.5 * d * np.log(n_w) - 0.5 * ss_w)


@dataclass(frozen=True)
class HyperparameterFit:
    """Result of :func:`fit_hyperparameters`: the ``[gp]`` section to use, and the evidence."""

    config: GPConfig
    log_marginal_likelihood: float
    start_log_marginal_likelihood: float
    n_strokes: int


def fit_hyperparameters(
    strokes_writings: Sequence[np.ndarray],
    style: StyleConfig,
    gp: GPConfig,
    fit: Sequence[str] = ("length_scale", "sigma_l"),
) -> HyperparameterFit:
    """One-off type-II maximum likelihood of ``[gp]`` hyper-parameters over many strokes.

    ``strokes_writings``: for each stroke (of any characters), its writings ``(L, n, 2)``. The
    style model of each stroke is fitted once; the summed :meth:`GMRGP.log_marginal_likelihood`
    is maximised over log-parameters (L-BFGS-B from the given ``gp`` values, each kept within a
    factor e⁷ of its start) — ℓ, σ_L and, for a Matérn writing noise, its correlation length
    ℓ_ε. σ_V is not identifiable from writings and cannot be fitted. A study never calls this: a researcher
    runs it once on pilot data and writes the values into the protocol.
    """
    from scipy.optimize import minimize

    from teachingbot_cli.style.gmm import StyleModel, components_for

    allowed = ("length_scale", "sigma_l", "noise_length_m")
    names = tuple(fit)
    if not names or any(n not in allowed for n in names):
        raise TBError(f"gp fit: can fit {', '.join(allowed)}; got {', '.join(names) or 'nothing'}")
    if "noise_length_m" in names and gp.noise == "white":
        raise TBError("gp fit: white noise has no noise_length_m to fit; start from a Matérn "
                      "noise (e.g. noise = 'matern52')")
    if not strokes_writings:
        raise DataError("gp fit: no strokes given")
    models = []
    for i, w in enumerate(strokes_writings):
        w = writings_array(w, f"gp fit, stroke {i + 1}")
        z = components_for(w.shape[1], len(w), style)
        gmr = StyleModel.from_config(style, z).fit(w).regress()
        models.append((gmr, w))

    def total(cfg: GPConfig) -> float:
        return sum(GMRGP(g, cfg).log_marginal_likelihood(w) for g, w in models)

    def objective(theta: np.ndarray) -> float:
        cfg = gp.model_copy(update=dict(zip(names, np.exp(theta).tolist(), strict=True)))
        try:
            return -total(cfg)
        except TBError:
            return np.inf

    x0 = np.log([getattr(gp, n) for n in names])
    start = total(gp)
    res = minimize(objective, x0, method="L-BFGS-B", bounds=[(v - 7, v + 7) for v in x0])
    best = gp.model_copy(update=dict(zip(names, np.exp(res.x).tolist(), strict=True)))
    return HyperparameterFit(GPConfig.model_validate(best.model_dump()), -float(res.fun), start,
                             len(models))
