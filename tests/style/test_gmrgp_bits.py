"""The GP's shortcuts give the same bits as the forms they replace: K + s·I without forming I,
and the writings' condition without a second copy of K."""

from __future__ import annotations

import numpy as np

from teachingbot_cli.style.gmrgp import GaussianPath, _plus_diagonal, condition, robust_cholesky


def _spd(n, seed=0):
    rng = np.random.default_rng(seed)
    a = rng.standard_normal((n, n))
    m = a @ a.T / n + np.eye(n)
    m[0, 1] = m[1, 0] = -0.0  # signed zeros off the diagonal become +0 in m + s·I
    m[2, 3] = m[3, 2] = 0.0
    return m


def test_plus_diagonal_is_adding_a_scaled_identity_bit_for_bit():
    m = _spd(9)
    m[4, 4] = -0.0  # (not a covariance: only the sums are checked)
    for d in (1e-12, 0.25, 3.0):
        want = m + d * np.eye(9)
        got = _plus_diagonal(m, d)
        assert got.tobytes() == want.tobytes()
        assert got is not m and m[0, 1].tobytes() == np.float64(-0.0).tobytes()  # input kept
    m = _spd(9)
    chol, used = robust_cholesky(m, 1e-9, always=True)
    want = np.linalg.cholesky(m + 1e-9 * np.eye(9))
    assert used == 1e-9 and np.allclose(chol, want, rtol=0, atol=1e-14)


def test_conditioning_on_every_waypoint_matches_the_noise_given_as_a_matrix():
    n = 12
    cov = _spd(2 * n, 1)
    prior = GaussianPath(np.linspace(0, 1, 2 * n).reshape(n, 2), 0.5 * (cov + cov.T))
    values = np.random.default_rng(2).standard_normal((n, 2)) * 0.01
    s = 0.003**2
    scalar = condition(prior, np.arange(n), values, s, 1e-12)
    matrix = condition(prior, np.arange(n), values, s * np.eye(2 * n), 1e-12)
    assert scalar.mean.tobytes() == matrix.mean.tobytes()
    assert scalar.cov.tobytes() == matrix.cov.tobytes()
    # a subset (via-points) takes the copying path: still the textbook posterior
    idx = np.array([0, 5, 11])
    sub = condition(prior, idx, values[idx], s, 1e-12)
    flat = (2 * idx[:, None] + np.arange(2)).reshape(-1)
    k = prior.cov
    gain = k[:, flat] @ np.linalg.inv(k[np.ix_(flat, flat)] + s * np.eye(len(flat)))
    want = prior.mean.reshape(-1) + gain @ (values[idx].reshape(-1) - prior.mean.reshape(-1)[flat])
    np.testing.assert_allclose(sub.mean.reshape(-1), want, rtol=0, atol=1e-12)
