"""GMM/GMR style model against analytic conditionals, least squares and numerical quadrature."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import multivariate_normal

from teachingbot_cli.errors import DataError, TBError
from teachingbot_cli.style.gmm import GMR, StyleModel, gmr

# x|t ~ N(a + b t, Σ_n): the conditional of a joint Gaussian, written as L writings on a grid
A = np.array([0.010, -0.020])
B = np.array([0.050, 0.030])
NOISE_COV = np.array([[1.0, 0.6], [0.6, 2.0]]) * 1e-6  # (1 mm)², correlated axes


def linear_gaussian_writings(rng, n_writings=60, n=80):
    t = np.linspace(0.0, 1.0, n)
    chol = np.linalg.cholesky(NOISE_COV)
    eps = rng.standard_normal((n_writings, n, 2)) @ chol.T
    return t, A + B * t[:, None] + eps


def test_z1_gmr_equals_least_squares_regression():
    """Z = 1: GMR mean is the OLS line of x on t and GMR covariance its residual covariance."""
    t, w = linear_gaussian_writings(np.random.default_rng(0), n_writings=5)
    model = StyleModel(1, reg_covar=1e-12, tol=1e-10).fit(w)
    res = model.regress()
    tt = np.tile(t, len(w))
    xx = w.reshape(-1, 2)
    design = np.column_stack([np.ones_like(tt), tt])
    coef, *_ = np.linalg.lstsq(design, xx, rcond=None)
    resid = xx - design @ coef
    np.testing.assert_allclose(res.mean, design[: len(t)] @ coef, atol=1e-9)
    np.testing.assert_allclose(res.cov, np.broadcast_to(resid.T @ resid / len(xx), res.cov.shape),
                               rtol=1e-6, atol=1e-15)
    np.testing.assert_allclose(res.responsibilities, 1.0)


@pytest.mark.parametrize("z", [1, 3, 5])
def test_gmr_recovers_the_analytic_conditional(z):
    """Z = 1 and Z > 1 on the same linear-Gaussian data: μ̂(t) ≈ a + b t, Σ̂(t) ≈ Σ_n."""
    t, w = linear_gaussian_writings(np.random.default_rng(1))
    res = StyleModel(z, reg_covar=1e-6, tol=1e-6).fit(w).regress()
    truth = A + B * t[:, None]
    noise_std = np.sqrt(np.diag(NOISE_COV))
    # sampling error of a mean over 60 writings of nearby phases: ~1/√60 ≈ 0.13 σ at worst
    assert np.max(np.abs(res.mean - truth) / noise_std) < 0.3
    rel = np.abs(res.cov - NOISE_COV) / np.sqrt(np.outer(np.diag(NOISE_COV), np.diag(NOISE_COV)))
    assert np.max(rel) < 0.25, np.max(rel)


def test_gmr_of_identical_components_is_the_gaussian_conditional():
    """Z copies of one Gaussian: GMR must give exactly that Gaussian's conditional."""
    rng = np.random.default_rng(2)
    m = rng.normal(size=3)
    a = rng.normal(size=(3, 3))
    s = a @ a.T + 0.5 * np.eye(3)
    t = np.linspace(-2, 2, 17)
    res = gmr(np.full(4, 0.25), np.tile(m, (4, 1)), np.tile(s, (4, 1, 1)), t)
    gain = s[1:, 0] / s[0, 0]
    np.testing.assert_allclose(res.mean, m[1:] + np.outer(t - m[0], gain), atol=1e-12)
    cond = s[1:, 1:] - np.outer(s[1:, 0], s[0, 1:]) / s[0, 0]
    np.testing.assert_allclose(res.cov, np.broadcast_to(cond, res.cov.shape), atol=1e-12)


def test_gmr_of_a_bimodal_mixture_matches_quadrature():
    """A 2-component mixture: GMR's conditional mean and covariance vs a grid integral of the
    joint density (scipy's normal pdf), a computation that shares nothing with the formulas."""
    w = np.array([0.4, 0.6])
    mu = np.array([[0.3, 0.0, 1.0], [0.7, 2.0, -1.0]])
    cov = np.array([
        [[0.04, 0.02, 0.0], [0.02, 0.5, 0.1], [0.0, 0.1, 0.3]],
        [[0.05, -0.03, 0.01], [-0.03, 0.4, -0.05], [0.01, -0.05, 0.6]],
    ])
    g = np.linspace(-6, 8, 561)
    xg, yg = np.meshgrid(g, g, indexing="ij")
    for t in (0.35, 0.5, 0.62):
        pts = np.stack([np.full(xg.size, t), xg.ravel(), yg.ravel()], axis=1)
        dens = sum(wk * multivariate_normal(mk, ck).pdf(pts) for wk, mk, ck in zip(w, mu, cov, strict=True))
        dens = dens / dens.sum()
        xy = pts[:, 1:]
        m_q = dens @ xy
        c_q = (xy - m_q).T @ ((xy - m_q) * dens[:, None])
        res = gmr(w, mu, cov, np.array([t]))
        np.testing.assert_allclose(res.mean[0], m_q, atol=2e-4)
        np.testing.assert_allclose(res.cov[0], c_q, atol=2e-4)


def test_responsibilities_and_component_covariances_are_well_formed(char_source):
    from tests.style.conftest import reference_strokes, simulated_writings

    ref = reference_strokes(char_source, "乙")[0]
    w = simulated_writings(ref, np.random.default_rng(3))
    model = StyleModel(8).fit(w)
    res = model.regress()
    assert isinstance(res, GMR) and res.n_components == 8
    np.testing.assert_allclose(res.responsibilities.sum(axis=1), 1.0)
    assert np.all(np.linalg.eigvalsh(res.component_covs) > 0)
    assert np.all(np.linalg.eigvalsh(res.cov) > 0)
    # the regression follows the writings; with 8 components on 乙's four turns it cuts the
    # sharpest corner by ~3 mm (the GP on top conditions on the writings themselves)
    err = np.linalg.norm(res.mean - w.mean(axis=0), axis=1)
    assert np.median(err) < 1e-3 and np.max(err) < 4e-3
    assert model.converged_ and model.n_iter_ >= 1
    assert model.means_.shape == (8, 3) and model.covariances_.shape == (8, 3, 3)


def test_fit_is_deterministic_and_independent_of_random_state(char_source):
    from tests.style.conftest import reference_strokes, simulated_writings

    ref = reference_strokes(char_source, "口")[1]
    w = simulated_writings(ref, np.random.default_rng(4))
    a = StyleModel(8, random_state=0).fit(w).predict()
    b = StyleModel(8, random_state=123).fit(w).predict()
    np.testing.assert_array_equal(a, b)


def test_metre_scale_data_with_no_spread_does_not_go_singular():
    """Identical, perfectly straight writings: zero residual variance in metres."""
    t = np.linspace(0.0, 1.0, 40)
    line = np.column_stack([0.05 * t, np.full_like(t, 0.01)])
    res = StyleModel(4).fit(np.stack([line] * 3)).regress()
    assert np.all(np.isfinite(res.mean)) and np.all(np.isfinite(res.cov))
    assert np.all(np.linalg.eigvalsh(res.component_covs) > 0)
    np.testing.assert_allclose(res.mean, line, atol=2e-4)


@pytest.mark.parametrize(
    "writings, needle",
    [
        (np.zeros((1, 20, 2)) + np.linspace(0, 1, 20)[None, :, None], "at least 2"),
        (np.full((3, 20, 2), np.nan), "NaN"),
        ([np.zeros((20, 2)), np.zeros((18, 2))], "different lengths"),
        (np.zeros((3, 20, 3)), "(L, n, 2)"),
    ],
)
def test_bad_writings_are_one_line_errors(writings, needle):
    with pytest.raises(DataError) as e:
        StyleModel(2).fit(writings)
    assert needle in str(e.value) and "\n" not in str(e.value)


def test_too_many_components_is_a_one_line_error():
    t = np.linspace(0, 1, 10)
    w = np.stack([np.column_stack([t, t**2])] * 3) * 0.05
    with pytest.raises(DataError, match="too many") as e:
        StyleModel(8).fit(w)
    assert "n_components" in str(e.value)


def test_impossible_hyper_parameters_are_one_line_errors():
    w = np.stack([np.column_stack([np.linspace(0, 0.05, 30), np.zeros(30)])] * 2)
    with pytest.raises(TBError, match="reg_covar"):
        StyleModel(2, reg_covar=-1.0).fit(w)
    with pytest.raises(TBError, match="n_components"):
        StyleModel(0).fit(w)
    with pytest.raises(TBError, match="not fitted"):
        StyleModel(2).regress()


def test_a_single_point_is_rejected():
    with pytest.raises(DataError, match="no spatial extent"):
        StyleModel(1).fit(np.zeros((3, 10, 2)))


@pytest.mark.parametrize("bad", [np.nan, np.inf])
@pytest.mark.parametrize("where", ["weights", "means", "covariances", "t"])
def test_gmr_refuses_non_finite_input(bad, where):
    """The low-level GMR refuses NaN and infinity as StyleModel.fit and regress do."""
    args = {"weights": np.array([0.5, 0.5]),
            "means": np.array([[0.2, 0.0, 0.0], [0.8, 0.01, 0.0]]),
            "covariances": np.tile(np.eye(3) * 1e-2, (2, 1, 1)),
            "t": np.linspace(0, 1, 5)}
    gmr(**args)  # finite: fine
    args[where] = np.array(args[where], dtype=float)
    args[where].flat[0] = bad
    with pytest.raises(DataError, match=f"{where}.*NaN or infinite"):
        gmr(**args)
