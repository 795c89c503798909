"""GMR-GP posterior against scikit-learn's GP, explicit-inverse algebra and hand-derived cases."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import multivariate_normal
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, ConstantKernel

from teachingbot_cli.errors import DataError, TBError
from teachingbot_cli.style.config import GPConfig
from teachingbot_cli.style.gmm import GMR
from teachingbot_cli.style.gmrgp import GMRGP, GaussianPath, fit_hyperparameters, fuse
from teachingbot_cli.style.planner import StrokePlanner
from tests.style.conftest import reference_strokes, simulated_writings


def one_component_gmr(t, mean, var_xy):
    """A GMR with one component (h = 1 everywhere) and Σ̂ = diag(var_xy): K = k ⊗ Σ̂."""
    n = len(t)
    cov = np.broadcast_to(np.diag(var_xy), (n, 2, 2)).copy()
    return GMR(t, np.asarray(mean, float), cov, np.ones((n, 1)), np.asarray(mean, float)[:, None],
               np.diag(var_xy)[None])


def gp(**kw) -> GPConfig:
    base = dict(kernel="rbf", length_scale=0.1, floor="none", floor_length_m=0.0, sigma_l=1e-3,
                noise="white", noise_length_m=0.0, noise_white_m=0.0, sigma_v=1e-4, jitter=1e-20,
                waypoints="mean")
    return GPConfig(**(base | kw))


def psd(c: np.ndarray) -> bool:
    e = np.linalg.eigvalsh(0.5 * (c + c.T))
    return e.min() >= -1e-9 * max(e.max(), 1e-30)


# --- conditioning ------------------------------------------------------------------------------

def test_viapoint_posterior_equals_scikit_learn_gp():
    """One component, diagonal Σ̂: each axis is an ordinary GP; sklearn computes it independently."""
    t = np.linspace(0, 1, 30)
    mean = np.column_stack([0.02 * t, 0.01 * np.sin(3 * t)])
    var = np.array([4e-6, 1e-6])
    model = GMRGP(one_component_gmr(t, mean, var), gp(length_scale=0.15, sigma_v=3e-4))
    idx = np.array([0, 7, 18, 29])
    vals = mean[idx] + np.array([[1e-3, -2e-3], [2e-3, 1e-3], [-1e-3, 0.0], [0.0, 1e-3]])
    post = model.given_viapoints(idx, vals)
    for axis in range(2):
        kernel = ConstantKernel(var[axis], "fixed") * RBF(0.15, "fixed")
        ref = GaussianProcessRegressor(kernel, alpha=(3e-4) ** 2, optimizer=None,
                                       normalize_y=False)
        ref.fit(t[idx, None], vals[:, axis] - mean[idx, axis])
        m, c = ref.predict(t[:, None], return_cov=True)
        np.testing.assert_allclose(post.mean[:, axis], mean[:, axis] + m, atol=1e-12)
        np.testing.assert_allclose(post.cov[axis::2, axis::2], c, atol=1e-15)
    np.testing.assert_allclose(post.cov[0::2, 1::2], 0.0, atol=1e-20)  # axes stay independent


def test_L_writings_condition_like_their_mean_with_noise_over_L():
    """Stacking the L writings as L·2n observations gives the same posterior (explicit solve)."""
    rng = np.random.default_rng(0)
    t = np.linspace(0, 1, 12)
    h = rng.dirichlet(np.ones(3), size=12)
    a = rng.normal(size=(3, 2, 2))
    covs = a @ np.swapaxes(a, 1, 2) * 1e-6
    mean = rng.normal(size=(12, 2)) * 1e-2
    g = GMR(t, mean, np.zeros((12, 2, 2)), h, np.repeat(mean[:, None], 3, 1), covs)
    cfg = gp(sigma_l=7e-4)
    model = GMRGP(g, cfg)
    w = mean + rng.normal(size=(4, 12, 2)) * 1e-3
    post = model.given_writings(w)

    k = model.prior.cov
    obs = np.tile(np.eye(24), (4, 1))  # each writing observes every coordinate
    s = obs @ k @ obs.T + cfg.sigma_l**2 * np.eye(96)
    gain = k @ obs.T @ np.linalg.inv(s)
    np.testing.assert_allclose(post.mean.reshape(-1),
                               mean.reshape(-1) + gain @ (w.reshape(-1) - obs @ mean.reshape(-1)),
                               atol=1e-12)
    np.testing.assert_allclose(post.cov, k - gain @ obs @ k, atol=1e-15)


@pytest.mark.parametrize("noise", ["white", "matern52"])
def test_log_marginal_likelihood_equals_the_stacked_gaussian_density(noise):
    """Every writing is f + ε^l with ε^l ~ N(0, Σ_ε): stacked, N(μ₀ ⊗ 1, K ⊗ 11ᵀ + Σ_ε ⊗ I)."""
    rng = np.random.default_rng(1)
    t = np.linspace(0, 1, 10)
    mean = np.column_stack([t, t**2]) * 0.03
    cfg = gp(sigma_l=5e-4, noise=noise, noise_length_m=0.01, noise_white_m=1e-4)
    model = GMRGP(one_component_gmr(t, mean, np.array([2e-6, 1e-6])), cfg)
    w = mean + rng.normal(size=(3, 10, 2)) * 1e-3
    if noise == "white":
        sigma_eps = (5e-4) ** 2 * np.eye(20)
    else:  # written out independently: (σ_L² M + σ_w² I) ⊗ I₂, M Matérn 5/2 over arc length
        length = np.linalg.norm(np.diff(mean, axis=0), axis=1).sum()
        r = np.abs(t[:, None] - t[None, :]) * length / 0.01 * np.sqrt(5)
        m = (1 + r + r**2 / 3) * np.exp(-r)
        sigma_eps = np.kron((5e-4) ** 2 * m + (1e-4) ** 2 * np.eye(10), np.eye(2))
    stacked_cov = np.kron(np.ones((3, 3)), model.prior.cov) + np.kron(np.eye(3), sigma_eps)
    truth = multivariate_normal(np.tile(mean.reshape(-1), 3), stacked_cov).logpdf(w.reshape(-1))
    assert model.log_marginal_likelihood(w) == pytest.approx(truth, rel=1e-10)


# --- fusion -------------------------------------------------------------------------------------

@pytest.mark.parametrize("seed", range(5))
def test_fusion_equals_the_information_form(seed):
    rng = np.random.default_rng(seed)
    d = 2 * int(rng.integers(2, 8))

    def spd():
        a = rng.normal(size=(d, d))
        return a @ a.T + 0.3 * np.eye(d)

    cl, cv = spd(), spd()
    ml, mv, m0 = rng.normal(size=(3, d // 2, 2))
    fused = fuse(GaussianPath(ml, cl), GaussianPath(mv, cv), m0, jitter=0.0)
    info = np.linalg.inv(np.linalg.inv(cl) + np.linalg.inv(cv))
    mu = info @ (np.linalg.inv(cl) @ ml.reshape(-1) + np.linalg.inv(cv) @ mv.reshape(-1))
    np.testing.assert_allclose(fused.cov, info, atol=1e-10)
    np.testing.assert_allclose(fused.mean.reshape(-1), mu, atol=1e-10)


def test_whole_vector_fusion_is_needed(char_source, style_cfg, via_cfg, gp_cfg):
    """Fusing each waypoint's 2×2 blocks alone ignores the correlations along the stroke: on a
    curved stroke it lands millimetres away from the exact product of the two Gaussians."""
    ref = reference_strokes(char_source, "口")[1]
    w = simulated_writings(ref, np.random.default_rng(2))
    plan = StrokePlanner(ref, w, style_cfg, via_cfg, gp_cfg).plan(1, 0)
    gl, gv = plan.given_writings, plan.given_viapoints
    # exact product, computed independently in the symmetric "gain" form with a dense solve
    s = gl.cov + gv.cov + 1e-16 * np.eye(len(gl.cov))
    exact = gl.mean.reshape(-1) + gl.cov @ np.linalg.solve(s, (gv.mean - gl.mean).reshape(-1))
    np.testing.assert_allclose(plan.mean.reshape(-1), exact, atol=2e-6)
    block = np.empty_like(gl.mean)
    for i in range(len(ref)):
        a, b = gl.point_cov[i], gv.point_cov[i]
        p = np.linalg.inv(np.linalg.inv(a) + np.linalg.inv(b))
        block[i] = p @ (np.linalg.solve(a, gl.mean[i]) + np.linalg.solve(b, gv.mean[i]))
    assert np.max(np.linalg.norm(block - plan.mean, axis=1)) > 0.5e-3


@pytest.mark.parametrize("char, stroke", [("口", 1), ("乙", 0), ("目", 4)])
def test_fusion_equals_one_gp_with_half_the_prior_given_both_data(char_source, style_cfg, via_cfg,
                                                                  gp_cfg, char, stroke):
    """p(χ|D_L) p(χ|D_V) ∝ p(D_L|χ) p(D_V|χ) p(χ)²: one GP with prior N(μ₀, K/2) conditioned on
    the writings' mean (noise Σ_ε/L) and the via-points (σ_V²) at once — an independent route
    (one dense solve) to the product, under the smooth writing noise and the floor."""
    ref = reference_strokes(char_source, char)[stroke]
    w = simulated_writings(ref, np.random.default_rng(11), style_mm=8.0)
    plan = StrokePlanner(ref, w, style_cfg, via_cfg, gp_cfg).plan(1, 0)
    model = GMRGP(plan.gmr, gp_cfg)
    n = len(ref)
    rows = (2 * plan.via_indices[:, None] + np.arange(2)).reshape(-1)
    obs = np.vstack([np.eye(2 * n), np.eye(2 * n)[rows]])
    noise = np.zeros((len(obs), len(obs)))
    noise[: 2 * n, : 2 * n] = model.writing_noise(len(w))
    noise[2 * n:, 2 * n:] = gp_cfg.sigma_v**2 * np.eye(len(rows))
    half = model.prior.cov / 2
    mu0 = plan.gmr.mean.reshape(-1)
    y = np.r_[w.mean(0).reshape(-1), plan.via_values.reshape(-1)] - obs @ mu0
    gram = obs @ half @ obs.T + noise
    mean = mu0 + half @ obs.T @ np.linalg.solve(gram, y)
    cov = half - half @ obs.T @ np.linalg.solve(gram, obs @ half)
    np.testing.assert_allclose(plan.mean.reshape(-1), mean, atol=1e-6)  # 1 µm
    np.testing.assert_allclose(plan.posterior.cov, cov, atol=1e-3 * np.abs(cov).max())


def test_scalar_case_by_hand():
    """Two uncorrelated waypoints, diagonal Σ̂: every coordinate is a scalar product of experts.

    Prior N(0, k = 4e-6). Writings: mean 10 mm, σ_L²/L = 3e-6/3 = 1e-6 → μ_L = 4/5·10 = 8 mm,
    P_L = 4·1/5 = 0.8e-6. Via-point −10 mm with σ_V² = 4e-6 → μ_V = ½·(−10) = −5 mm,
    P_V = 4·4/8 = 2e-6. Product: P = 0.8·2/2.8 = 4/7 e-6, μ = (2·8 + 0.8·(−5))/2.8 = 30/7 mm.
    """
    t = np.array([0.0, 1.0])
    model = GMRGP(one_component_gmr(t, np.zeros((2, 2)), np.array([4e-6, 4e-6])),
                  gp(length_scale=1e-3, sigma_l=np.sqrt(3e-6), sigma_v=2e-3))
    w = np.full((3, 2, 2), 10e-3)
    w[0] += 1e-3
    w[1] -= 1e-3  # spread does not matter, only the mean
    gl, gv, fused = model.posterior(w, np.array([0, 1]), np.full((2, 2), -10e-3))
    np.testing.assert_allclose(gl.mean, 8e-3, rtol=1e-9)
    np.testing.assert_allclose(np.diag(gl.cov), 0.8e-6, rtol=1e-9)
    np.testing.assert_allclose(gv.mean, -5e-3, rtol=1e-9)
    np.testing.assert_allclose(np.diag(gv.cov), 2e-6, rtol=1e-9)
    np.testing.assert_allclose(fused.mean, 30 / 7 * 1e-3, rtol=1e-9)
    np.testing.assert_allclose(np.diag(fused.cov), 4 / 7 * 1e-6, rtol=1e-9)
    # between style (8 mm) and via-point (−5 mm), nearer the expert with the smaller variance
    assert -5e-3 < fused.mean[0, 0] < 8e-3 and fused.mean[0, 0] > 1.5e-3


def test_the_gmr_floor_makes_the_prior_variance_the_gmr_covariance(char_source, style_cfg,
                                                                   gp_cfg):
    from teachingbot_cli.style.gmm import StyleModel

    ref = reference_strokes(char_source, "大")[1]
    w = simulated_writings(ref, np.random.default_rng(12), noise_mm=3.0)  # writings apart
    g = StyleModel.from_config(style_cfg, 8).fit(w).regress()
    paper = GMRGP(g, gp_cfg.model_copy(update={"floor": "none"})).prior.cov
    floored = GMRGP(g, gp_cfg).prior.cov
    n = len(ref)

    def blocks(c):
        return c.reshape(n, 2, n, 2)[np.arange(n), :, np.arange(n), :]

    np.testing.assert_allclose(blocks(floored), g.cov, atol=1e-3 * np.abs(g.cov).max())
    gained = np.trace(blocks(floored - paper), axis1=1, axis2=2)
    assert gained.min() >= -1e-15 and gained.max() > 0.2 * np.trace(g.cov, axis1=1, axis2=2).max()
    assert psd(floored) and psd(floored - paper)
    # the floor correlates phases the paper's kernel leaves apart (other components, > ℓ)
    far = np.abs(g.t[:, None] - g.t[None, :]) > 0.2

    def corr(c):
        x = c[0::2, 0::2]
        return np.abs(x) / np.sqrt(np.outer(np.diag(x), np.diag(x)))

    assert corr(paper)[far].max() < 0.01 < corr(floored)[far].max()


# --- the posterior's limits --------------------------------------------------------------------

def test_no_data_far_from_viapoints_gives_the_gmr_mean_and_half_the_prior():
    t = np.linspace(0, 1, 60)
    mean = np.column_stack([0.05 * t, 0.02 * t**2])
    model = GMRGP(one_component_gmr(t, mean, np.array([2e-6, 2e-6])), gp(length_scale=0.05))
    idx = np.array([5])
    gl, gv, fused = model.posterior(None, idx, mean[idx] + 3e-3)
    far = np.abs(t - t[5]) > 0.4  # ≥ 8 length-scales away
    np.testing.assert_allclose(fused.mean[far], mean[far], atol=1e-9)
    np.testing.assert_allclose(np.diag(fused.cov).reshape(-1, 2)[far], 1e-6, rtol=1e-6)
    assert np.linalg.norm(fused.mean[5] - mean[5]) > 1e-3  # while the via-point does pull


@pytest.mark.parametrize("smooth", [False, True])
@pytest.mark.parametrize("sigma_v", [1e-4, 1e-5, 1e-6])
def test_mean_passes_through_viapoints_as_noise_vanishes(char_source, style_cfg, via_cfg, sigma_v,
                                                         gp_cfg, smooth):
    ref = reference_strokes(char_source, "木")[2]
    w = simulated_writings(ref, np.random.default_rng(3), style_mm=4.0)
    cfg = (gp_cfg.model_copy(update={"sigma_v": sigma_v}) if smooth
           else gp(length_scale=0.05, sigma_v=sigma_v, jitter=1e-14))
    plan = StrokePlanner(ref, w, style_cfg, via_cfg, cfg).plan(1, 0)
    at = plan.via_indices
    miss = np.linalg.norm(plan.mean[at] - ref[at], axis=1).max()
    var = np.diagonal(plan.posterior.cov).reshape(-1, 2)[at].max()
    assert var <= sigma_v**2 * 1.01  # the fused variance is below the via-point's own
    if sigma_v <= 1e-5:
        assert miss <= 0.1e-3
    # away from the via-points the learner's style still shows (less of it where the smooth
    # reading spreads each via-point's pull over the stroke)
    style_off = np.linalg.norm(plan.gmr.mean - ref, axis=1).max()
    assert np.linalg.norm(plan.mean - ref, axis=1).max() > (0.25 if smooth else 0.5) * style_off


def test_posterior_covariances_are_psd(char_source, style_cfg, via_cfg, gp_cfg):
    for char in ("乙", "田"):
        for s, ref in enumerate(reference_strokes(char_source, char)):
            w = simulated_writings(ref, np.random.default_rng(s))
            plan = StrokePlanner(ref, w, style_cfg, via_cfg, gp_cfg, s).plan(1, 0)
            for g in (plan.given_writings, plan.given_viapoints, plan.posterior):
                np.testing.assert_allclose(g.cov, g.cov.T, atol=1e-24)
                assert psd(g.cov)


# --- sampling -----------------------------------------------------------------------------------

def test_joint_samples_are_smooth_and_converge(char_source, style_cfg, via_cfg, gp_cfg):
    ref = reference_strokes(char_source, "人")[0]  # 109 waypoints: a 218-dim Gaussian
    w = simulated_writings(ref, np.random.default_rng(4))
    post = StrokePlanner(ref, w, style_cfg, via_cfg, gp_cfg).plan(1, 0).posterior
    rng = np.random.default_rng(5)
    n_draws = 20000
    draws, jitter = post.sample(rng, gp_cfg.jitter, size=n_draws)
    assert jitter == gp_cfg.jitter

    def d2(x):
        return np.abs(np.diff(x, 2, axis=-2))

    # smooth: a joint draw bends no more than the mean does (plus a little), while drawing each
    # waypoint on its own with the same marginals makes it jitter
    per_point = post.mean + rng.standard_normal(draws[:200].shape) * post.std
    assert np.median(d2(draws[:200]).max(axis=(1, 2))) <= 1.1 * d2(post.mean).max()
    assert np.sqrt(np.mean(d2(draws[:200] - post.mean) ** 2)) < 0.2 * np.sqrt(
        np.mean(d2(per_point - post.mean) ** 2))
    # empirical mean and covariance → the posterior's (5 standard errors)
    flat = draws.reshape(n_draws, -1)
    c = post.cov
    se_mean = np.sqrt(np.diag(c) / n_draws)
    assert np.all(np.abs(flat.mean(axis=0) - post.mean.reshape(-1)) <= 5 * se_mean + 1e-12)
    emp = np.cov(flat, rowvar=False)
    se_cov = np.sqrt((np.outer(np.diag(c), np.diag(c)) + c**2) / n_draws)
    assert np.all(np.abs(emp - c) <= 5 * se_cov + 2 * gp_cfg.jitter)


# --- the learner against the reference ----------------------------------------------------------

@pytest.mark.parametrize("char, stroke", [("口", 1), ("木", 1), ("人", 0), ("大", 1)])
def test_writings_equal_to_the_reference_give_the_reference(char_source, style_cfg, via_cfg,
                                                             gp_cfg, char, stroke):
    ref = reference_strokes(char_source, char)[stroke]
    plan = StrokePlanner(ref, np.stack([ref] * 3), style_cfg, via_cfg, gp_cfg).plan(1, 7)
    off = np.linalg.norm(plan.mean - ref, axis=1)
    # within the noise of one writing (σ_L = 1 mm) everywhere, and far inside it typically; the
    # worst case is a brush-entry hook a few waypoints long, smoother than the GP's length-scale
    assert np.median(off) < 0.2e-3 and off.max() < 1.5e-3
    z = np.abs(plan.training - plan.mean) / plan.posterior.std
    assert z.max() < 5.0
    assert np.median(np.linalg.norm(plan.training - ref, axis=1)) < 0.5e-3


PAPER_READING = {"floor": "none", "floor_length_m": 0.0, "noise": "white", "sigma_l": 1e-3,
                 "noise_length_m": 0.0, "noise_white_m": 0.0, "jitter": 1e-12}


def _offset_learner(char_source):
    ref = reference_strokes(char_source, "口")[1]
    w = ref + np.array([3e-3, -2e-3])  # the learner writes the stroke 3.6 mm off, consistently
    return ref, np.stack([w + d for d in (0.0, 5e-4, -5e-4)])


def test_differing_writings_paper_reading_keeps_the_style_between_viapoints(
        char_source, style_cfg, via_cfg, gp_cfg):
    """The paper's white writing noise: the style stays wherever a via-point does not pull."""
    ref, w = _offset_learner(char_source)
    plan = StrokePlanner(ref, w, style_cfg, via_cfg, gp_cfg.model_copy(update=PAPER_READING)
                         ).plan(1, 0)
    off = np.linalg.norm(plan.mean - ref, axis=1)
    assert off[plan.via_indices].max() < 0.1e-3  # at the via-points: the reference
    t = plan.t
    gap = np.min(np.abs(t[:, None] - plan.viapoints.t[None, :]), axis=1)
    # far from them: the learner's style (the training waypoints stay where the learner writes)
    np.testing.assert_allclose(off[gap > 0.1], np.linalg.norm([3e-3, -2e-3]), atol=0.5e-3)
    # and in between, on the segment from the reference to the style
    mid = (gap > 0.01) & (gap < 0.05)
    frac = ((plan.mean - ref) @ np.array([3e-3, -2e-3])) / (3e-3**2 + 2e-3**2)
    assert np.all((frac[mid] > -0.1) & (frac[mid] < 1.1))


def test_differing_writings_smooth_reading_blends_style_and_reference(
        char_source, style_cfg, via_cfg, gp_cfg):
    """The protocol's smooth writing noise and floor: a rigid 3.6 mm offset is a deformation a
    hand makes easily, so the path leaves the via-points gradually — through them exactly, near
    the style only where they are far apart, and always close to the reference–style segment."""
    ref, w = _offset_learner(char_source)
    plan = StrokePlanner(ref, w, style_cfg, via_cfg, gp_cfg).plan(1, 0)
    d = plan.mean - ref
    assert np.linalg.norm(d[plan.via_indices], axis=1).max() < 0.1e-3
    offset = np.array([3e-3, -2e-3])
    frac = d @ offset / (offset @ offset)
    across = np.abs(d @ np.array([2e-3, 3e-3])) / np.linalg.norm(offset)
    gap = np.min(np.abs(plan.t[:, None] - plan.viapoints.t[None, :]), axis=1)
    assert np.all((frac > -0.25) & (frac < 1.25)) and across.max() < 1e-3
    assert frac[gap > 0.15].mean() > 0.8  # the longest gap shows the style
    assert frac[gap < 0.03].mean() < 0.25  # near a via-point: the reference
    assert frac[(gap > 0.05) & (gap < 0.1)].mean() > frac[gap < 0.03].mean() + 0.15


# --- hyper-parameters ---------------------------------------------------------------------------

def test_marginal_likelihood_fit_recovers_the_writing_noise(char_source, style_cfg):
    rng = np.random.default_rng(6)
    strokes = []
    for ref in reference_strokes(char_source, "木")[:3]:
        strokes.append(ref + rng.normal(size=(3, *ref.shape)) * 0.5e-3)  # σ = 0.5 mm, white
    start = gp(sigma_l=2e-3, length_scale=0.1)
    fit = fit_hyperparameters(strokes, style_cfg, start, fit=("sigma_l",))
    assert fit.log_marginal_likelihood > fit.start_log_marginal_likelihood
    assert fit.config.sigma_l == pytest.approx(0.5e-3, rel=0.15)
    assert fit.n_strokes == 3 and fit.config.length_scale == start.length_scale


def test_marginal_likelihood_fit_recovers_a_smooth_writing_noise(char_source, style_cfg):
    """Writings = a shared path + Matérn 5/2 deviations of σ = 1.5 mm over 30 mm of arc
    length: the evidence fit finds both (within 25 %) and prefers them to white noise. The
    prior's length-scale is fitted with them: the style GMM is fitted to the same writings and
    soaks up part of their spread, which a fixed ℓ would leave to σ_L."""
    rng = np.random.default_rng(13)
    strokes = []
    for char in ("木", "口", "大"):
        for ref in reference_strokes(char_source, char):
            n = len(ref)
            length = np.linalg.norm(np.diff(ref, axis=0), axis=1).sum()
            r = np.abs(np.subtract.outer(np.arange(n), np.arange(n))) * length / (n - 1)
            r = np.sqrt(5) * r / 0.03
            m = (1 + r + r**2 / 3) * np.exp(-r) + 1e-10 * np.eye(n)
            chol = np.linalg.cholesky(m)
            strokes.append(ref + 1.5e-3 * np.einsum("ij,ljk->lik", chol,
                                                    rng.standard_normal((4, n, 2))))
    start = gp(sigma_l=0.7e-3, noise="matern52", noise_length_m=0.012, noise_white_m=1e-5,
               length_scale=0.05)
    fit = fit_hyperparameters(strokes, style_cfg, start,
                              fit=("sigma_l", "noise_length_m", "length_scale"))
    assert fit.config.sigma_l == pytest.approx(1.5e-3, rel=0.25)
    assert fit.config.noise_length_m == pytest.approx(0.03, rel=0.25)
    white = fit_hyperparameters(strokes, style_cfg, gp(sigma_l=1e-3), fit=("sigma_l",))
    assert fit.log_marginal_likelihood > white.log_marginal_likelihood + 100


def test_bad_gp_inputs_are_one_line_errors():
    t = np.linspace(0, 1, 10)
    model = GMRGP(one_component_gmr(t, np.zeros((10, 2)), np.array([1e-6, 1e-6])), gp())
    with pytest.raises(DataError, match="resample"):
        model.given_writings(np.zeros((3, 9, 2)))
    with pytest.raises(DataError, match="distinct"):
        model.given_viapoints(np.array([0, 10]), np.zeros((2, 2)))
    with pytest.raises(DataError, match="NaN"):
        model.given_viapoints(np.array([0]), np.array([[np.nan, 0.0]]))
    with pytest.raises(DataError, match="NaN"):
        model.given_writings(np.full((3, 10, 2), np.inf))
    with pytest.raises(TBError, match="white noise has no noise_length_m"):
        fit_hyperparameters([np.zeros((3, 10, 2))], None, gp(), fit=("noise_length_m",))


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_the_low_level_functions_refuse_non_finite_input(bad):
    """GP conditioning and fusion refuse NaN and infinity as the public entry points do, rather
    than turn them into a plan of NaN waypoints."""
    from teachingbot_cli.style.gmrgp import condition

    n = 4
    prior = GaussianPath(np.zeros((n, 2)), np.eye(2 * n) * 1e-4)
    with pytest.raises(DataError, match="NaN or infinite"):
        condition(prior, np.array([1]), np.array([[bad, 0.0]]), 1e-6, jitter=1e-12)
    with pytest.raises(DataError, match="NaN or infinite"):
        condition(prior, np.array([1]), np.zeros((1, 2)), bad, jitter=1e-12)
    broken = GaussianPath(np.zeros((n, 2)), np.where(np.eye(2 * n) > 0, bad, 0.0))
    with pytest.raises(DataError, match="NaN or infinite"):
        condition(broken, np.array([1]), np.zeros((1, 2)), 1e-6, jitter=1e-12)
    with pytest.raises(DataError, match="NaN or infinite"):
        fuse(prior, broken, np.zeros((n, 2)), jitter=0.0)
    with pytest.raises(DataError, match="NaN or infinite"):
        fuse(prior, prior, np.full((n, 2), bad), jitter=0.0)
