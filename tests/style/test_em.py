"""The compiled EM (style.em) against scikit-learn's GaussianMixture on the same start.

Fits of every stroke of the 15 study characters (medians of the vendored data) with simulated
writings — smooth style and noise, extraction-like pixel jitter; L = 3 writings, and L = 12 on
each character's first stroke: 60 fits — each made twice from the same phase-bin start, by
``StyleModel`` and by scikit-learn with ``weights_init``/``means_init``/``precisions_init``. The two sum in different orders (BLAS), so
they agree to rounding, not bit for bit. Stated tolerances (docs/style.md): the same number of
iterations and convergence flag in every fit; lower bound within 1e-9 nats per sample;
weights within 1e-9; means within 1 nm; covariances within 1e-6 relative; GMR mean within
1 nm. (On 270 fits of two simulated paper sessions the largest differences were 4e-12 m in a
mean and 2e-13 m in the GMR mean; EM settings themselves move the GMR mean by 0.1–1 mm.)
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from sklearn.exceptions import ConvergenceWarning
from sklearn.mixture import GaussianMixture

from teachingbot_cli.errors import DataError
from teachingbot_cli.style.gmm import StyleModel, components_for, gmr
from tests.style.conftest import PAGE, reference_strokes, simulated_writings

CHARACTERS = "一乙丨二十人大口山王木日田白目"


def _sklearn_fit(model: StyleModel, writings: np.ndarray):
    """scikit-learn's EM from the model's own start, mapped back to phase and metres."""
    n_writings, n = writings.shape[:2]
    t = np.linspace(0.0, 1.0, n)
    data = np.column_stack([np.tile(t, n_writings), writings.reshape(-1, 2)])
    x = (data - model.offset_) / model.scale_
    means, precisions, weights = model._phase_bin_start(x, data[:, 0], model.n_components)
    gm = GaussianMixture(model.n_components, covariance_type="full", reg_covar=model.reg_covar,
                         tol=model.tol, max_iter=model.max_iter, init_params="random",
                         weights_init=weights, means_init=means, precisions_init=precisions,
                         random_state=0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        gm.fit(x)
    s = model.scale_
    return gm, model.offset_ + gm.means_ * s, gm.covariances_ * s[None, :, None] * s[None, None, :]


def _cases(char_source):
    rng = np.random.default_rng(15)
    for char in CHARACTERS:
        for i, stroke in enumerate(reference_strokes(char_source, char)):
            for n_writings in (3, 12) if i == 0 else (3,):
                w = simulated_writings(stroke, rng, n_writings, style_mm=rng.uniform(1, 6),
                                       noise_mm=rng.uniform(0.3, 1.5))
                # extraction-like jitter: a fraction of a pixel of the 128 px image
                w = w + rng.normal(0.0, 0.3 * PAGE.char_box_m / 128, w.shape)
                yield char, n_writings, w


def test_compiled_em_equals_scikit_learn_on_the_study_strokes(char_source, style_cfg):
    fits = 0
    worst = dict(lb=0.0, weights=0.0, means=0.0, covs=0.0, gmr=0.0)
    for char, n_writings, w in _cases(char_source):
        z = components_for(w.shape[1], n_writings, style_cfg)
        model = StyleModel.from_config(style_cfg, z).fit(w)
        gm, means, covs = _sklearn_fit(model, w)
        label = f"{char} L={n_writings} n={w.shape[1]} Z={z}"
        assert model.n_iter_ == gm.n_iter_, label
        assert model.converged_ == gm.converged_, label
        worst["lb"] = max(worst["lb"], abs(model.lower_bound_ - gm.lower_bound_))
        worst["weights"] = max(worst["weights"], np.abs(model.weights_ - gm.weights_).max())
        worst["means"] = max(worst["means"], np.abs(model.means_ - means).max())
        worst["covs"] = max(worst["covs"],
                            (np.abs(model.covariances_ - covs) / np.abs(covs).max()).max())
        mine = model.regress().mean
        theirs = gmr(gm.weights_, means, covs, model.t_).mean
        worst["gmr"] = max(worst["gmr"], np.abs(mine - theirs).max())
        fits += 1
    assert fits == 60
    assert worst["lb"] < 1e-9, worst
    assert worst["weights"] < 1e-9, worst
    assert worst["means"] < 1e-9, worst  # metres
    assert worst["covs"] < 1e-6, worst
    assert worst["gmr"] < 1e-9, worst  # metres


def test_em_stops_at_max_iter_like_scikit_learn(char_source, style_cfg):
    """A fit cut short by max_iter: same parameters as scikit-learn's after as many iterations."""
    w = simulated_writings(reference_strokes(char_source, "乙")[0], np.random.default_rng(3), 6)
    model = StyleModel(8, reg_covar=1e-4, tol=1e-12, max_iter=7).fit(w)
    gm, means, _ = _sklearn_fit(model, w)
    assert model.n_iter_ == gm.n_iter_ == 7
    assert not model.converged_ and not gm.converged_
    np.testing.assert_allclose(model.means_, means, rtol=0, atol=1e-12)


@pytest.mark.parametrize("reg_covar", [1e-300])
def test_a_singular_covariance_is_a_one_line_error(reg_covar):
    """Identical straight writings with no covariance floor: no positive-definite component."""
    t = np.linspace(0.0, 1.0, 50)
    w = np.stack([np.column_stack([0.01 * t, 0.02 * t])] * 3)
    with pytest.raises(DataError, match="singular.*reg_covar"):
        StyleModel(4, reg_covar=reg_covar).fit(w)
