"""EM for a Gaussian mixture with full covariances, compiled: the style model's fit (§III-C).

This is scikit-learn's ``GaussianMixture(covariance_type="full")`` EM — the same E-step
(log-densities through the Cholesky factors of the precisions, normalised by log-sum-exp), the
same M-step (responsibility sums + 10 ε, weighted means and covariances + ``reg_covar`` on the
diagonal, weights normalised), the same lower bound (mean log-likelihood per sample, computed in
the E-step of each iteration from the parameters before its M-step) and the same stopping rule
(``|Δ lower bound| < tol``, at most ``max_iter`` iterations; the parameters are those after the
last M-step) — written as compiled loops over samples and components. scikit-learn loops
over the components in Python in every E- and M-step; on the study's data (Z = 8 components,
a few hundred to a few thousand samples of [t, x, y]) that loop is most of the fit's time, and
the paper protocol makes 135 fits per participant (measured in ``docs/style.md``). The samples
are held as rows of one dimension each, so that the E-step's loops over samples compile to
vector instructions, and the M-step makes a component's sums side by side; every sum is still
taken term by term in the samples' order, so the fit does not depend on that layout (the
layout changed the study's results in no bit).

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
UNDERFLOW = -746.0
"""Below this, exp underflows to exactly 0 (its smallest non-zero result is exp(−744.44), and
exp(u) < half of it from u = −745.14 on)."""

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
def _e_step(xt, weights, means, pchol, logdet, resp, s, q, top, acc):
    """Responsibilities into ``resp`` (Z, N), from the samples ``xt`` (d, N); returns the mean
    log-likelihood per sample. ``s``, ``q``, ``top``, ``acc``: (N,) work arrays.

    Every sample's log-density is the same sum, term for term and in the same order, as a loop
    over samples would make; the loops run over the samples innermost, so that they compile to
    vector instructions (nothing is reassociated: the sums across samples stay sequential)."""
    d, n = xt.shape
    z_n = weights.shape[0]
    mu_p = np.empty((z_n, d))
    for z in range(z_n):
        for e in range(d):
            m = 0.0
            for k in range(d):
                m += means[z, k] * pchol[z, k, e]
            mu_p[z, e] = m
    log_w = np.log(weights)
    c_d = d * LOG_2PI
    for z in range(z_n):
        q[:] = 0.0
        for e in range(d):
            s[:] = 0.0
            for k in range(d):
                p = pchol[z, k, e]
                for i in range(n):
                    s[i] += xt[k, i] * p
            m = mu_p[z, e]
            for i in range(n):
                y = s[i] - m
                q[i] += y * y
        ld, lw = logdet[z], log_w[z]
        row = resp[z]
        for i in range(n):
            row[i] = -0.5 * (c_d + q[i]) + ld + lw
    top[:] = -np.inf
    for z in range(z_n):
        row = resp[z]
        for i in range(n):
            if row[i] > top[i]:
                top[i] = row[i]
    # exp(u) = 0 exactly for u <= UNDERFLOW: the call is skipped there (adding 0 to the sum,
    # which starts at +0 and only grows, changes nothing); NaN still goes through exp
    acc[:] = 0.0
    for z in range(z_n):
        row = resp[z]
        for i in range(n):
            u = row[i] - top[i]
            if not u <= UNDERFLOW:
                acc[i] += math.exp(u)
    total = 0.0
    for i in range(n):
        norm = top[i] + math.log(acc[i])
        total += norm
        top[i] = norm
    for z in range(z_n):
        row = resp[z]
        for i in range(n):
            u = row[i] - top[i]
            row[i] = 0.0 if u <= UNDERFLOW else math.exp(u)
    return total / n


@njit(cache=True)
def _m_step(xt, resp, reg_covar, weights, means, cov):
    """Weights, means and covariances from the responsibilities ``resp`` (Z, N) of the samples
    ``xt`` (3, N). Each sum over the samples is taken in their order, term for term as in
    scikit-learn's M-step; the sums of one component are made side by side in one pass (means)
    and a second (covariances), rather than one pass each."""
    n = xt.shape[1]
    z_n = resp.shape[0]
    x0, x1, x2 = xt[0], xt[1], xt[2]
    nk_sum = 0.0
    for z in range(z_n):
        r = resp[z]
        nk = 10.0 * EPS
        s0 = s1 = s2 = 0.0
        for i in range(n):
            ri = r[i]
            nk += ri
            s0 += ri * x0[i]
            s1 += ri * x1[i]
            s2 += ri * x2[i]
        m0, m1, m2 = s0 / nk, s1 / nk, s2 / nk
        c00 = c10 = c11 = c20 = c21 = c22 = 0.0
        for i in range(n):
            ri = r[i]
            u0, u1, u2 = x0[i] - m0, x1[i] - m1, x2[i] - m2
            c00 += ri * u0 * u0
            c10 += ri * u1 * u0
            c11 += ri * u1 * u1
            c20 += ri * u2 * u0
            c21 += ri * u2 * u1
            c22 += ri * u2 * u2
        means[z, 0], means[z, 1], means[z, 2] = m0, m1, m2
        cov[z, 0, 0] = c00 / nk + reg_covar
        cov[z, 1, 1] = c11 / nk + reg_covar
        cov[z, 2, 2] = c22 / nk + reg_covar
        cov[z, 1, 0] = cov[z, 0, 1] = c10 / nk
        cov[z, 2, 0] = cov[z, 0, 2] = c20 / nk
        cov[z, 2, 1] = cov[z, 1, 2] = c21 / nk
        weights[z] = nk
        nk_sum += nk
    for z in range(z_n):
        weights[z] /= nk_sum


@njit(cache=True)
def em_full(x, weights, means, pchol, reg_covar, tol, max_iter):
    """EM on the samples ``x`` (N, 3) from ``weights`` (Z,), ``means`` (Z, 3) and precision
    Cholesky factors ``pchol`` (Z, 3, 3), updated in place; returns (status, n_iter, converged,
    lower_bound, covariances)."""
    n, d = x.shape
    if d != 3:
        raise ValueError("em_full: the samples must be (N, 3) rows of [t, x, y]")
    z_n = weights.shape[0]
    xt = np.ascontiguousarray(x.T)
    resp = np.empty((z_n, n))
    s, q, top, acc = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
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
        lower = _e_step(xt, weights, means, pchol, logdet, resp, s, q, top, acc)
        _m_step(xt, resp, reg_covar, weights, means, cov)
        if not _precision_cholesky(cov, pchol, logdet):
            return NOT_PD, it, False, lower, cov
        if abs(lower - prev) < tol:
            converged = True
            break
    return OK, it, converged, lower, cov
