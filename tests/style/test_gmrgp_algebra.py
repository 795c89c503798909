"""The GMR-GP's algebra on small cases, each against an independent truth written out here with
plain numpy: the prior's kernel and floor element by element, GP posteriors by explicit inverses
of the stacked observations, the product of two Gaussians by hand, the jitter's retries, the
statistics of joint samples with a fixed seed, and the one-line refusals. Small enough to run
in a fraction of a second, so that they also serve the mutation run of ``style/gmrgp.py``.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import multivariate_normal

from teachingbot_cli.errors import DataError, TBError
from teachingbot_cli.style.config import StyleConfig
from teachingbot_cli.style.gmm import GMR
from teachingbot_cli.style.gmrgp import (
    GMRGP,
    GaussianPath,
    condition,
    fit_hyperparameters,
    fuse,
    robust_cholesky,
)
from tests.style.test_gmrgp import gp, one_component_gmr

N = 6
T = np.linspace(0.0, 1.0, N)
LINE = np.outer(T, [0.03, 0.04])  # a straight 3-4-5 stroke: 50 mm of arc length


def spd_with_smallest_eigenvalue(lam: float, d: int = 4, seed: int = 0) -> np.ndarray:
    q, _ = np.linalg.qr(np.random.default_rng(seed).normal(size=(d, d)))
    return (q * np.r_[lam, np.linspace(0.5, 2.0, d - 1)]) @ q.T


def two_component_gmr(mean=LINE, seed: int = 1) -> GMR:
    rng = np.random.default_rng(seed)
    h = rng.dirichlet(np.ones(2), size=N)
    a = rng.normal(size=(2, 2, 2))
    covs = a @ np.swapaxes(a, 1, 2) * 1e-6 + 1e-7 * np.eye(2)
    mean = np.asarray(mean, float)
    return GMR(T, mean, np.zeros((N, 2, 2)), h, np.repeat(mean[:, None], 2, 1), covs)


def kernel_by_hand(g: GMR, k_scalar) -> np.ndarray:
    """K[(i, a), (j, b)] = Σ_z h_z(t_i) h_z(t_j) Σ̂_z[a, b] k(t_i, t_j), element by element."""
    n = len(g.t)
    out = np.zeros((2 * n, 2 * n))
    for i in range(n):
        for j in range(n):
            for z in range(g.n_components):
                out[2 * i:2 * i + 2, 2 * j:2 * j + 2] += (
                    g.responsibilities[i, z] * g.responsibilities[j, z] * g.component_covs[z]
                    * k_scalar(abs(g.t[i] - g.t[j])))
    return out


def matern52(r, length):
    s = np.sqrt(5.0) * np.abs(r) / length
    return (1.0 + s + s**2 / 3.0) * np.exp(-s)


def gaussian_posterior(k, mu, rows, y, noise):
    """Posterior of N(mu, k) observing coordinates ``rows`` as y with noise covariance
    ``noise``, by an explicit inverse."""
    gain = k[:, rows] @ np.linalg.inv(k[np.ix_(rows, rows)] + noise)
    return mu + gain @ (y - mu[rows]), k - gain @ k[rows, :]


# --- the jitter -----------------------------------------------------------------------------

def test_a_jitter_is_added_only_when_needed_and_grows_tenfold():
    a = spd_with_smallest_eigenvalue(0.1)
    chol, added = robust_cholesky(a, 1e-3)
    assert added == 0.0 and np.all(np.triu(chol, 1) == 0.0)
    np.testing.assert_allclose(chol @ chol.T, a, atol=1e-14)
    chol, added = robust_cholesky(a, 1e-3, always=True)
    assert added == 1e-3
    np.testing.assert_allclose(chol @ chol.T, a + 1e-3 * np.eye(4), atol=1e-14)
    # smallest eigenvalue −5e−10: the plain factor and 1e−10 fail, 1e−9 is the first that works
    bad = spd_with_smallest_eigenvalue(-5e-10)
    for always in (False, True):
        chol, added = robust_cholesky(bad, 1e-10, always=always)
        assert added == pytest.approx(1e-9, rel=1e-12)
        np.testing.assert_allclose(chol @ chol.T, bad + added * np.eye(4), atol=1e-14)
    # six retries after the first jitter: 1e−12 … 1e−7, then a one-line error naming the last
    chol, added = robust_cholesky(spd_with_smallest_eigenvalue(-5e-8), 1e-12)
    assert added == pytest.approx(1e-7, rel=1e-12)
    with pytest.raises(TBError, match=r"^gp: covariance not positive definite even with jitter "
                                      r"1e-07 m²; raise \[gp\] jitter or the noise levels$"):
        robust_cholesky(spd_with_smallest_eigenvalue(-5e-7), 1e-12)


# --- a Gaussian path ------------------------------------------------------------------------

def test_a_gaussian_path_s_blocks_and_standard_deviations():
    rng = np.random.default_rng(2)
    a = rng.normal(size=(6, 6))
    cov = a @ a.T
    g = GaussianPath(rng.normal(size=(3, 2)), cov)
    assert g.n == 3
    for i in range(3):
        np.testing.assert_array_equal(g.point_cov[i], cov[2 * i:2 * i + 2, 2 * i:2 * i + 2])
    np.testing.assert_allclose(g.std, np.sqrt(np.diag(cov)).reshape(3, 2), rtol=1e-15)
    # a variance rounded a hair below zero reads as 0, not NaN
    tiny = GaussianPath(np.zeros((2, 2)), np.diag([4.0, 1.0, -1e-30, 9.0]))
    np.testing.assert_array_equal(tiny.std, [[2.0, 1.0], [0.0, 3.0]])


def test_joint_samples_have_the_path_s_mean_and_covariance():
    rng = np.random.default_rng(3)
    a = rng.normal(size=(6, 6))
    cov = (a @ a.T + 0.1 * np.eye(6)) * 1e-6
    mean = rng.normal(size=(3, 2)) * 1e-2
    g = GaussianPath(mean, cov)
    n = 20000
    draws, used = g.sample(np.random.default_rng(4), 1e-12, size=n)
    assert draws.shape == (n, 3, 2) and used == 1e-12  # the jitter is always added
    flat = draws.reshape(n, -1)
    se = np.sqrt(np.diag(cov) / n)
    assert np.all(np.abs(flat.mean(axis=0) - mean.reshape(-1)) < 5 * se)
    se_cov = np.sqrt((np.outer(np.diag(cov), np.diag(cov)) + cov**2) / n)
    assert np.all(np.abs(np.cov(flat, rowvar=False) - cov) < 5 * se_cov)
    # one draw is the first of a batch of one, as a path
    one, _ = g.sample(np.random.default_rng(4), 1e-12)
    batch, _ = g.sample(np.random.default_rng(4), 1e-12, size=1)
    assert one.shape == (3, 2)
    np.testing.assert_array_equal(one, batch[0])
    # a covariance of rank 0 still samples (its jitter), at the mean
    flat_path, used = GaussianPath(mean, np.zeros((6, 6))).sample(rng, 1e-20)
    assert used == 1e-20
    np.testing.assert_allclose(flat_path, mean, atol=1e-8)


# --- conditioning and fusion ----------------------------------------------------------------

def test_conditioning_equals_the_explicit_gaussian_posterior():
    rng = np.random.default_rng(5)
    a = rng.normal(size=(10, 10))
    k = (a @ a.T + np.eye(10)) * 1e-6
    mu = rng.normal(size=(5, 2)) * 1e-2
    prior = GaussianPath(mu, k)
    points = np.array([3, 1])  # out of order: rows (3, x), (3, y), (1, x), (1, y)
    rows = [6, 7, 2, 3]
    vals = rng.normal(size=(2, 2)) * 1e-2
    b = rng.normal(size=(4, 4))
    correlated = (b @ b.T + np.eye(4)) * 1e-7
    # a jitter far larger than rounding: it must not be added to a factorisable system
    for noise, full in ((4e-7, 4e-7 * np.eye(4)), (correlated, correlated)):
        post = condition(prior, points, vals, noise, jitter=1e-7)
        mean, cov = gaussian_posterior(k, mu.reshape(-1), rows, vals.reshape(-1), full)
        np.testing.assert_allclose(post.mean.reshape(-1), mean, rtol=0, atol=1e-14)
        np.testing.assert_allclose(post.cov, cov, rtol=0, atol=1e-18)
        np.testing.assert_array_equal(post.cov, post.cov.T)
    with pytest.raises(DataError, match=r"^gp: noise covariance has shape \(3, 3\), the 2 "
                                        r"observed waypoints need \(4, 4\)$"):
        condition(prior, points, vals, np.eye(3), jitter=1e-12)


def test_conditioning_a_singular_system_adds_the_jitter():
    """Two waypoints the prior says are the same point, observed without noise: K_oo is
    singular, the jitter makes it factorisable, and the posterior passes through their mean."""
    k = np.kron(np.ones((2, 2)), np.eye(2)) * 1e-6
    prior = GaussianPath(np.zeros((2, 2)), k)
    post = condition(prior, np.array([0, 1]), np.array([[1e-3, 0.0], [3e-3, 0.0]]), 0.0,
                     jitter=1e-15)
    np.testing.assert_allclose(post.mean, [[2e-3, 0.0], [2e-3, 0.0]], atol=1e-9)


def test_fusion_by_hand_where_the_jitter_shrinks_the_residuals_only():
    """Independent coordinates: each is a scalar product of experts with S = a + b + j,
    mean μ₀ + b/S (μ_L − μ₀) + a/S (μ_V − μ₀), variance a b / S."""
    a = np.array([1.0, 2.0, 3.0, 4.0]) * 1e-6
    b = np.array([3.0, 2.0, 1.0, 0.5]) * 1e-6
    j = 1e-6
    ml = np.array([[1.0, 2.0], [3.0, 4.0]]) * 1e-3
    mv = np.array([[-2.0, 0.5], [1.0, -3.0]]) * 1e-3
    m0 = np.array([[0.5, -1.0], [2.0, 1.0]]) * 1e-3
    fused = fuse(GaussianPath(ml, np.diag(a)), GaussianPath(mv, np.diag(b)), m0, jitter=j)
    s = a + b + j
    r = m0.reshape(-1)
    np.testing.assert_allclose(fused.mean.reshape(-1),
                               r + b / s * (ml.reshape(-1) - r) + a / s * (mv.reshape(-1) - r),
                               rtol=1e-12)
    np.testing.assert_allclose(fused.cov, np.diag(a * b / s), rtol=1e-12, atol=1e-24)
    # the product does not care which factor is which
    swapped = fuse(GaussianPath(mv, np.diag(b)), GaussianPath(ml, np.diag(a)), m0, jitter=j)
    np.testing.assert_allclose(swapped.mean, fused.mean, rtol=1e-12)
    # moving the whole picture moves the product with it, jitter or not (positions are absolute)
    rng = np.random.default_rng(6)
    c = rng.normal(size=(8, 8))
    cl, cv = (c @ c.T + np.eye(8)) * 1e-6, spd_with_smallest_eigenvalue(1e-6, 8, 7) * 1e-6
    ml, mv, m0 = rng.normal(size=(3, 4, 2)) * 1e-2
    base = fuse(GaussianPath(ml, cl), GaussianPath(mv, cv), m0, jitter=1e-7)
    shift = np.array([0.05, -0.02])
    moved = fuse(GaussianPath(ml + shift, cl), GaussianPath(mv + shift, cv), m0 + shift,
                 jitter=1e-7)
    np.testing.assert_allclose(moved.mean, base.mean + shift, atol=1e-15)
    np.testing.assert_allclose(moved.cov, base.cov, atol=1e-20)
    np.testing.assert_array_equal(base.cov, base.cov.T)


# --- the model: prior, floor, writing noise -------------------------------------------------

def test_the_prior_is_the_gmr_kernel_written_out():
    g = two_component_gmr()
    model = GMRGP(g, gp(kernel="matern32", length_scale=0.3))

    def k32(r):
        s = np.sqrt(3.0) * r / 0.3
        return (1.0 + s) * np.exp(-s)

    np.testing.assert_allclose(model.prior.cov, kernel_by_hand(g, k32), rtol=1e-12, atol=1e-22)
    np.testing.assert_array_equal(model.prior.mean, g.mean)
    assert model.prior.mean is not g.mean and model.n == N
    assert model.stroke_length_m == pytest.approx(0.05, rel=1e-12)


def test_the_floor_adds_the_missing_gmr_covariance_correlated_over_its_arc_length():
    """One component: the kernel gives Σ̂_z at every phase, the GMR Σ̂_z + D; the floor adds
    D ⊗ k_f with k_f a Matérn 5/2 over floor_length_m of the stroke's 50 mm."""
    sigma_z = np.array([1e-6, 2e-6])
    d = np.diag([3e-6, 5e-7])
    g = one_component_gmr(T, LINE, sigma_z)
    g = GMR(g.t, g.mean, g.cov + d, g.responsibilities, g.component_means, g.component_covs)
    paper = GMRGP(g, gp(floor="none")).prior.cov
    floored = GMRGP(g, gp(floor="gmr", floor_length_m=0.01)).prior.cov
    k_f = matern52(T[:, None] - T[None, :], 0.01 / 0.05)
    np.testing.assert_allclose(floored - paper, np.kron(k_f, d), rtol=0, atol=1e-18)


def test_the_writing_noise_is_matern_over_arc_length_plus_a_white_part():
    g = two_component_gmr()
    cfg = gp(noise="matern52", noise_length_m=0.02, noise_white_m=2e-4, sigma_l=1e-3)
    model = GMRGP(g, cfg)
    assert model.noise_length_phase == pytest.approx(0.02 / 0.05, rel=1e-12)
    r = matern52(T[:, None] - T[None, :], 0.4) + (2e-4 / 1e-3) ** 2 * np.eye(N)
    np.testing.assert_allclose(model.noise_corr, r, rtol=1e-12)
    np.testing.assert_allclose(model.writing_noise(), np.kron(r, np.eye(2)) * 1e-6, rtol=1e-12)
    np.testing.assert_allclose(model.writing_noise(4), np.kron(r, np.eye(2)) * 1e-6 / 4,
                               rtol=1e-12)
    white = GMRGP(g, gp(noise="white", noise_length_m=0.02, noise_white_m=2e-4))
    assert white.noise_length_phase == 0.0
    np.testing.assert_array_equal(white.noise_corr, np.eye(N))


def test_a_stroke_of_no_length_has_no_floor_and_a_white_writing_noise():
    g = two_component_gmr(mean=np.full((N, 2), 0.01))
    model = GMRGP(g, gp(floor="gmr", floor_length_m=0.01, noise="matern52", noise_length_m=0.02,
                        noise_white_m=1e-4))
    assert model.stroke_length_m == 0.0 and model.noise_length_phase == 0.0
    rbf = GMRGP(g, gp()).prior.cov  # the same kernel without the floor
    np.testing.assert_array_equal(model.prior.cov, rbf)
    np.testing.assert_array_equal(model.noise_corr, np.eye(N))


# --- the model's posteriors -----------------------------------------------------------------

def test_writings_under_a_smooth_noise_condition_like_the_stacked_observations():
    g = two_component_gmr()
    cfg = gp(noise="matern52", noise_length_m=0.02, noise_white_m=1e-4, sigma_l=8e-4)
    model = GMRGP(g, cfg)
    w = g.mean + np.random.default_rng(8).normal(size=(2, N, 2)) * 1e-3
    r = matern52(T[:, None] - T[None, :], 0.4) + (1e-4 / 8e-4) ** 2 * np.eye(N)
    sigma_eps = np.kron(r, np.eye(2)) * 8e-4**2
    k, mu = model.prior.cov, g.mean.reshape(-1)
    obs = np.tile(np.eye(2 * N), (2, 1))  # each writing observes every coordinate
    gain = k @ obs.T @ np.linalg.inv(obs @ k @ obs.T + np.kron(np.eye(2), sigma_eps))
    post = model.given_writings(w)
    np.testing.assert_allclose(post.mean.reshape(-1), mu + gain @ (w.reshape(-1) - obs @ mu),
                               rtol=0, atol=1e-13)
    np.testing.assert_allclose(post.cov, k - gain @ obs @ k, rtol=0, atol=1e-18)
    assert model.given_writings(None) is model.prior


def test_viapoints_condition_a_correlated_prior_and_refuse_bad_input():
    g = two_component_gmr()
    model = GMRGP(g, gp(sigma_v=3e-4))
    idx = np.array([4, 1])
    vals = g.mean[idx] + [[1e-3, -2e-3], [2e-3, 1e-3]]
    post = model.given_viapoints(idx, vals)
    mean, cov = gaussian_posterior(model.prior.cov, g.mean.reshape(-1), [8, 9, 2, 3],
                                   vals.reshape(-1), 9e-8 * np.eye(4))
    np.testing.assert_allclose(post.mean.reshape(-1), mean, rtol=0, atol=1e-14)
    np.testing.assert_allclose(post.cov, cov, rtol=0, atol=1e-18)
    assert model.given_viapoints(np.array([], int), np.zeros((0, 2))) is model.prior
    model.given_viapoints(np.array([0, N - 1]), g.mean[[0, N - 1]])  # both ends are waypoints
    with pytest.raises(DataError, match=r"^gp: 2 via-point indices but 1 values$"):
        model.given_viapoints(np.array([0, 1]), np.zeros((1, 2)))
    for bad in ([-1], [N], [2, 2]):
        with pytest.raises(DataError, match=r"^gp: via-point indices must be distinct and in "
                                            r"0\.\.5$"):
            model.given_viapoints(np.array(bad), np.zeros((len(bad), 2)))
    with pytest.raises(DataError, match=r"^gp: via-point values contain NaN or infinite values$"):
        model.given_viapoints(np.array([1]), np.array([[0.0, np.inf]]))


def test_the_posterior_fuses_with_the_protocol_s_jitter():
    """With a jitter of a tenth of the variances, the fused mean is the jitter's formula
    about the GMR mean (the exact product would ignore both)."""
    g = two_component_gmr()
    model = GMRGP(g, gp(jitter=1e-7, sigma_v=3e-4, sigma_l=5e-4))
    w = g.mean + np.random.default_rng(9).normal(size=(3, N, 2)) * 1e-3
    idx, vals = np.array([0, 3]), g.mean[[0, 3]] + 2e-3
    gl, gv, fused = model.posterior(w, idx, vals)
    np.testing.assert_allclose(gl.mean, model.given_writings(w).mean, rtol=0, atol=1e-15)
    np.testing.assert_allclose(gv.mean, model.given_viapoints(idx, vals).mean, rtol=0, atol=1e-15)
    s = gl.cov + gv.cov + 1e-7 * np.eye(2 * N)
    mu0 = g.mean.reshape(-1)
    want = (mu0 + gv.cov @ np.linalg.solve(s, gl.mean.reshape(-1) - mu0)
            + gl.cov @ np.linalg.solve(s, gv.mean.reshape(-1) - mu0))
    np.testing.assert_allclose(fused.mean.reshape(-1), want, rtol=0, atol=1e-13)
    cov = gl.cov @ np.linalg.solve(s, gv.cov)  # not symmetric with a jitter: its symmetric part
    np.testing.assert_allclose(fused.cov, 0.5 * (cov + cov.T), rtol=0, atol=1e-18)


@pytest.mark.parametrize("noise, n_writings", [("white", 1), ("matern32", 2)])
def test_the_evidence_of_one_or_two_writings_is_their_stacked_density(noise, n_writings):
    g = two_component_gmr()
    cfg = gp(noise=noise, noise_length_m=0.02, noise_white_m=1e-4, sigma_l=6e-4)
    model = GMRGP(g, cfg)
    w = g.mean + np.random.default_rng(10).normal(size=(n_writings, N, 2)) * 1e-3
    sigma_eps = model.writing_noise(1)
    cov = (np.kron(np.ones((n_writings, n_writings)), model.prior.cov)
           + np.kron(np.eye(n_writings), sigma_eps))
    truth = multivariate_normal(np.tile(g.mean.reshape(-1), n_writings), cov).logpdf(
        w.reshape(-1))
    assert model.log_marginal_likelihood(w) == pytest.approx(truth, rel=1e-10)
    assert model.log_marginal_likelihood(w[0]) == pytest.approx(  # one writing as (n, 2)
        multivariate_normal(g.mean.reshape(-1), model.prior.cov + sigma_eps).logpdf(
            w[0].reshape(-1)), rel=1e-10)


def test_the_evidence_under_a_nearly_constant_noise_correlation_is_finite():
    """A correlation length far beyond the stroke makes R_ε all but a matrix of ones, which
    does not factorise without its own small jitter."""
    g = two_component_gmr()
    model = GMRGP(g, gp(noise="matern52", noise_length_m=1e4, noise_white_m=0.0, sigma_l=1e-3))
    with pytest.raises(np.linalg.LinAlgError):
        np.linalg.cholesky(model.noise_corr)
    w = g.mean + np.random.default_rng(11).normal(size=(2, N, 2)) * 1e-3
    assert np.isfinite(model.log_marginal_likelihood(w))


def test_wrong_shapes_are_named():
    model = GMRGP(two_component_gmr(), gp())
    for call in (model.given_writings, model.log_marginal_likelihood):
        with pytest.raises(DataError, match=r"^gp: writings have 5 waypoints, the stroke has 6: "
                                            r"resample them to the reference stroke$"):
            call(np.zeros((2, 5, 2)))


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_non_finite_input_is_refused_naming_it(bad):
    prior = GaussianPath(np.zeros((2, 2)), np.eye(4) * 1e-6)
    broken = GaussianPath(np.full((2, 2), bad), np.eye(4) * 1e-6)
    cases = [
        (lambda: condition(prior, np.array([0]), np.array([[bad, 0.0]]), 1e-6, 1e-12),
         "gp condition: values"),
        (lambda: condition(prior, np.array([0]), np.zeros((1, 2)), bad, 1e-12),
         "gp condition: noise"),
        (lambda: condition(broken, np.array([0]), np.zeros((1, 2)), 1e-6, 1e-12),
         "gp condition: prior"),
        (lambda: fuse(broken, prior, np.zeros((2, 2)), 0.0), "gp fuse: mean_l"),
        (lambda: fuse(prior, broken, np.zeros((2, 2)), 0.0), "gp fuse: mean_v"),
        (lambda: fuse(prior, prior, np.full((2, 2), bad), 0.0), "gp fuse: prior_mean"),
    ]
    for call, what in cases:
        with pytest.raises(DataError, match=f"^{what} contains NaN or infinite values$"):
            call()


# --- the hyper-parameter fit ----------------------------------------------------------------

STYLE = StyleConfig(n_components=2, min_phase_samples_per_component=4, reg_covar=1e-4, tol=1e-4,
                    max_iter=100, history="all")


def test_the_fit_refuses_what_it_cannot_fit_in_one_line():
    w = [np.zeros((3, N, 2))]
    allowed = "length_scale, sigma_l, noise_length_m"
    for fit, got in (((), "nothing"), (("sigma_v",), "sigma_v"),
                     (("sigma_l", "jitter"), "sigma_l, jitter")):
        with pytest.raises(TBError, match=f"^gp fit: can fit {allowed}; got {got}$"):
            fit_hyperparameters(w, STYLE, gp(), fit=fit)
    with pytest.raises(TBError, match=r"^gp fit: white noise has no noise_length_m to fit; start "
                                      r"from a Matérn noise \(e\.g\. noise = 'matern52'\)$"):
        fit_hyperparameters(w, STYLE, gp(), fit=("sigma_l", "noise_length_m"))
    with pytest.raises(DataError, match="^gp fit: no strokes given$"):
        fit_hyperparameters([], STYLE, gp(), fit=("sigma_l",))
    good = LINE + np.random.default_rng(13).normal(size=(3, N, 2)) * 1e-3
    bad = good.copy()
    bad[1, 2, 1] = np.nan
    with pytest.raises(DataError, match=r"^gp fit, stroke 2: writing 2 contains NaN"):
        fit_hyperparameters([good, bad], STYLE, gp(), fit=("sigma_l",))


def test_the_fit_maximises_the_evidence_it_reports():
    """Two short strokes with white writing noise of 0.5 mm: σ_L and the noise length are fitted
    from 2 mm and 10 mm; the reported evidences are those of the start and of the result, and
    what was not fitted stays as given."""
    rng = np.random.default_rng(12)
    t = np.linspace(0.0, 1.0, 16)
    strokes = [np.column_stack([0.04 * t, 0.01 * np.sin(3 * t)]),
               np.column_stack([0.02 * np.cos(2 * t), 0.03 * t])]
    writings = [s + rng.normal(size=(4, 16, 2)) * 0.5e-3 for s in strokes]
    start = gp(sigma_l=2e-3, noise="matern52", noise_length_m=0.01, noise_white_m=1e-5,
               length_scale=0.2)
    fit = fit_hyperparameters(writings, STYLE, start, fit=("sigma_l", "noise_length_m"))
    from teachingbot_cli.style.gmm import StyleModel, components_for

    gmrs = [StyleModel.from_config(STYLE, components_for(16, 4, STYLE)).fit(w).regress()
            for w in writings]

    def evidence(cfg):
        return sum(GMRGP(g, cfg).log_marginal_likelihood(w) for g, w in zip(gmrs, writings, strict=True))

    assert fit.n_strokes == 2
    assert fit.start_log_marginal_likelihood == pytest.approx(evidence(start), rel=1e-12)
    assert fit.log_marginal_likelihood == pytest.approx(evidence(fit.config), rel=1e-9)
    assert fit.log_marginal_likelihood > fit.start_log_marginal_likelihood + 10
    assert fit.config.sigma_l == pytest.approx(0.5e-3, rel=0.25)
    assert fit.config.noise_length_m < 0.01  # white noise: the correlation length shrinks
    kept = ("length_scale", "noise", "noise_white_m", "sigma_v", "jitter", "floor", "kernel")
    assert all(getattr(fit.config, k) == getattr(start, k) for k in kept)


def test_a_single_writing_conditions_with_white_noise_and_refusals_name_the_gp():
    """One writing is enough (σ_L² I on its waypoints); a broken writing is named by its number
    under ``gp``, by conditioning and by the evidence alike."""
    g = two_component_gmr()
    model = GMRGP(g, gp(sigma_l=7e-4))
    w = g.mean + np.random.default_rng(14).normal(size=(1, N, 2)) * 1e-3
    mean, cov = gaussian_posterior(model.prior.cov, g.mean.reshape(-1), list(range(2 * N)),
                                   w.reshape(-1), 7e-4**2 * np.eye(2 * N))
    post = model.given_writings(w)
    np.testing.assert_allclose(post.mean.reshape(-1), mean, rtol=0, atol=1e-14)
    np.testing.assert_allclose(post.cov, cov, rtol=0, atol=1e-18)
    bad = np.repeat(w, 2, axis=0)
    bad[1, 3, 0] = np.nan
    for call in (model.given_writings, model.log_marginal_likelihood):
        with pytest.raises(DataError, match=r"^gp: writing 2 contains NaN or infinite values"):
            call(bad)


def test_the_fit_models_a_short_stroke_with_the_components_it_allows():
    """A 6-waypoint stroke allows one component (6 // 4), not the protocol's two: the evidence
    the fit starts from is that of the one-component style model."""
    from teachingbot_cli.style.gmm import StyleModel

    w = LINE + np.random.default_rng(15).normal(size=(4, N, 2)) * 0.5e-3
    start = gp(sigma_l=1e-3, length_scale=0.2)
    fit = fit_hyperparameters([w], STYLE, start, fit=("sigma_l",))
    one = StyleModel.from_config(STYLE, 1).fit(w).regress()
    two = StyleModel.from_config(STYLE, 2).fit(w).regress()
    assert fit.start_log_marginal_likelihood == pytest.approx(
        GMRGP(one, start).log_marginal_likelihood(w), rel=1e-12)
    assert GMRGP(two, start).log_marginal_likelihood(w) != pytest.approx(
        fit.start_log_marginal_likelihood, rel=1e-6)


def test_the_fit_stays_within_a_factor_e7_of_its_start():
    """σ_L started at 1 m for writings of 0.5 mm noise: the fit stops at the bound 1 m · e⁻⁷
    (0.91 mm) instead of running off to wherever the evidence would take it."""
    w = LINE + np.random.default_rng(16).normal(size=(4, N, 2)) * 0.5e-3
    fit = fit_hyperparameters([w], STYLE, gp(sigma_l=1.0, length_scale=0.2), fit=("sigma_l",))
    assert fit.config.sigma_l == pytest.approx(np.exp(-7.0), rel=1e-9)
    low = fit_hyperparameters([w], STYLE, gp(sigma_l=1e-7, length_scale=0.2), fit=("sigma_l",))
    assert low.config.sigma_l == pytest.approx(1e-7 * np.exp(7.0), rel=1e-9)


def test_a_singular_prior_is_factorised_with_the_protocol_s_jitter():
    """A length-scale far beyond the stroke makes the prior over all its waypoints rank 2;
    with next to no observation noise, conditioning on every waypoint (writings or via-points)
    and the evidence factorise only with the ``[gp]`` jitter."""
    g = one_component_gmr(T, LINE, np.array([1e-6, 1e-6]))
    model = GMRGP(g, gp(length_scale=100.0, sigma_v=1e-13, sigma_l=1e-13, jitter=1e-12))
    assert model.t is g.t  # the model's phase grid is the style model's
    with pytest.raises(np.linalg.LinAlgError):
        np.linalg.cholesky(model.prior.cov + 1e-26 * np.eye(2 * N))
    idx = np.arange(N)
    post = model.given_viapoints(idx, LINE)
    ref = condition(model.prior, idx, LINE, 1e-26, 1e-12)
    np.testing.assert_array_equal(post.mean, ref.mean)
    np.testing.assert_array_equal(post.cov, ref.cov)
    w = LINE[None] + 1e-4
    assert np.all(np.isfinite(model.given_writings(w).mean))
    assert np.isfinite(model.log_marginal_likelihood(w))


def test_fusion_refuses_a_non_finite_covariance_naming_it():
    good = GaussianPath(np.zeros((2, 2)), np.eye(4) * 1e-6)
    for bad in (np.nan, np.inf):
        broken = GaussianPath(np.zeros((2, 2)), np.full((4, 4), bad))
        with pytest.raises(DataError, match="^gp fuse: cov_l contains NaN or infinite values$"):
            fuse(broken, good, np.zeros((2, 2)), 0.0)
        with pytest.raises(DataError, match="^gp fuse: cov_v contains NaN or infinite values$"):
            fuse(good, broken, np.zeros((2, 2)), 0.0)
