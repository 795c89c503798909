"""EM for a Gaussian mixture with full covariances, compiled: the style model's fit (§III-C).

This is scikit-learn's ``GaussianMixture(covariance_type="full")`` EM — the same E-step
(log-densities through the Cholesky factors of the precisions, normalised by log-sum-exp), the
same M-step (responsibility sums + 10 ε, weighted means and covariances + ``reg_covar`` on the
diagonal, weights normalised), the same lower bound (mean log-likelihood per sample, computed in
the E-step of each iteration from the parameters before its M-step) and the same stopping rule
(``|Δ lower bound| < tol``, at most ``max_iter`` iterations; the parameters are those after the
last M-step) — written as one compiled loop over samples and components. scikit-learn loops
over the components in Python in every E- and M-step; on the study's data (Z = 8 components,
a few hundred to a few thousand samples in three dimensions) that loop is most of the fit's
time, and the paper protocol makes 135 fits per participant (measured in ``docs/style.md``).

It is not bit-identical to scikit-learn (BLAS sums in another order), so ``tests/style/
test_em.py`` holds it to scikit-learn on fits of simulated learners' writings with the same
start: the tolerances are stated there and in ``docs/style.md``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

LOG_2PI = math.log(2.0 * math.pi)
EPS = float(np.finfo(np.float64).eps)

OK, NOT_PD = 0, 1
"""Status codes of :func:`em_full`: fitted, or a component's covariance lost positive definiteness."""


@njit(cache=True)
def _precision_cholesky(cov, pchol, logdet):
    """Per component: the Cholesky factor L of Σ_z (lower), P_z = L⁻ᵀ (so Σ_z⁻¹ = P_z P_zᵀ, as
    scikit-learn's ``precisions_cholesky_``) and log|P_z|. False if a Σ_z is not positive
    definite."""
    z_n, d = cov.shape[0], cov.shape[1]
    low = np.empty((d, d))
    inv = np.empty((d, d))
    for z in range(z_n):
        for i in range(d):
            for j in range(i + 1):
                s = cov[z, i, j]
                for k in range(j):
                    s -= low[i, k] * low[j, k]
                if i == j:
                    if not s > 0.0:
                        return False
                    low[i, i] = math.sqrt(s)
                else:
                    low[i, j] = s / low[j, j]
        # L⁻¹ by forward substitution, column by column (lower triangular)
        for c in range(d):
            for i in range(d):
                if i < c:
                    inv[i, c] = 0.0
                    continue
                s = 1.0 if i == c else 0.0
                for k in range(c, i):
                    s -= low[i, k] * inv[k, c]
                inv[i, c] = s / low[i, i]
        ld = 0.0
        for i in range(d):
            ld -= math.log(low[i, i])
            for j in range(d):
                pchol[z, i, j] = inv[j, i]
        logdet[z] = ld
    return True


@njit(cache=True)
def _e_step(x, weights, means, pchol, logdet, resp):
    """Responsibilities into ``resp`` (N, Z); returns the mean log-likelihood per sample."""
    n, d = x.shape
    z_n = weights.shape[0]
    mu_p = np.empty((z_n, d))
    for z in range(z_n):
        for e in range(d):
            s = 0.0
            for k in range(d):
                s += means[z, k] * pchol[z, k, e]
            mu_p[z, e] = s
    log_w = np.log(weights)
    row = np.empty(z_n)
    total = 0.0
    for i in range(n):
        top = -np.inf
        for z in range(z_n):
            q = 0.0
            for e in range(d):
                s = 0.0
                for k in range(d):
                    s += x[i, k] * pchol[z, k, e]
                y = s - mu_p[z, e]
                q += y * y
            v = -0.5 * (d * LOG_2PI + q) + logdet[z] + log_w[z]
            row[z] = v
            if v > top:
                top = v
        acc = 0.0
        for z in range(z_n):
            acc += math.exp(row[z] - top)
        norm = top + math.log(acc)
        total += norm
        for z in range(z_n):
            resp[i, z] = math.exp(row[z] - norm)
    return total / n


@njit(cache=True)
def _m_step(x, resp, reg_covar, weights, means, cov):
    n, d = x.shape
    z_n = resp.shape[1]
    nk_sum = 0.0
    for z in range(z_n):
        nk = 10.0 * EPS
        for i in range(n):
            nk += resp[i, z]
        for k in range(d):
            s = 0.0
            for i in range(n):
                s += resp[i, z] * x[i, k]
            means[z, k] = s / nk
        for a in range(d):
            for b in range(a + 1):
                s = 0.0
                for i in range(n):
                    s += resp[i, z] * (x[i, a] - means[z, a]) * (x[i, b] - means[z, b])
                c = s / nk
                cov[z, a, b] = c
                cov[z, b, a] = c
            cov[z, a, a] += reg_covar
        weights[z] = nk
        nk_sum += nk
    for z in range(z_n):
        weights[z] /= nk_sum


@njit(cache=True)
def em_full(x, weights, means, pchol, reg_covar, tol, max_iter):
    """EM from ``weights`` (Z,), ``means`` (Z, d) and precision Cholesky factors ``pchol``
    (Z, d, d), updated in place; returns (status, n_iter, converged, lower_bound, covariances).
    """
    n, d = x.shape
    z_n = weights.shape[0]
    resp = np.empty((n, z_n))
    cov = np.zeros((z_n, d, d))
    logdet = np.empty(z_n)
    for z in range(z_n):
        ld = 0.0
        for i in range(d):
            ld += math.log(pchol[z, i, i])
        logdet[z] = ld
    lower = -np.inf
    converged = False
    it = 0
    for it in range(1, max_iter + 1):
        prev = lower
        lower = _e_step(x, weights, means, pchol, logdet, resp)
        _m_step(x, resp, reg_covar, weights, means, cov)
        if not _precision_cholesky(cov, pchol, logdet):
            return NOT_PD, it, False, lower, cov
        if abs(lower - prev) < tol:
            converged = True
            break
    return OK, it, converged, lower, cov
