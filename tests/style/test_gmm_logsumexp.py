"""The GMR's responsibilities normalise with the style module's own ``logsumexp_rows``, which
must give SciPy's ``logsumexp(a, axis=1, keepdims=True)`` bit for bit (the study's results
rest on it), and a session must not import ``scipy.special`` for it."""

import numpy as np
import pytest
from scipy.special import logsumexp

from teachingbot_cli.style.gmm import logsumexp_rows
from tests.conftest import imported_in_a_fresh_process


def _same(a: np.ndarray) -> None:
    want = logsumexp(a, axis=1, keepdims=True)
    got = logsumexp_rows(a)
    assert got.shape == want.shape
    assert np.array_equal(got, want, equal_nan=True), (got, want)
    assert got.tobytes() == want.tobytes() or np.isnan(want).any()


@pytest.mark.parametrize("seed", range(20))
def test_random_rows_as_scipy(seed):
    rng = np.random.default_rng(seed)
    n, k = rng.integers(1, 60), rng.integers(1, 12)
    _same(rng.normal(scale=10.0 ** rng.integers(-3, 4), size=(n, k)) - rng.uniform(0, 800))


def test_ties_infinities_and_nan_as_scipy():
    inf, nan = np.inf, np.nan
    a = np.array([[0.0, 0.0, 0.0],           # three maxima
                  [-inf, -inf, -inf],        # a zero weight everywhere
                  [-inf, 1.0, 1.0],
                  [inf, 1.0, 2.0],
                  [nan, 1.0, 2.0],
                  [-745.0, -745.0, -1e308],  # exp underflows
                  [709.0, 709.0, 1.0],       # the direct sum overflows
                  [1e-300, -1e-300, 0.0]])
    _same(a)


@pytest.mark.filterwarnings("ignore:divide by zero")
def test_gmr_with_responsibilities_of_a_zero_weight():
    """A component of weight 0 (log −inf) still gives finite responsibilities."""
    from teachingbot_cli.style.gmm import gmr

    out = gmr(np.array([0.5, 0.5, 0.0]), np.array([[0.2, 0, 0], [0.8, 1, 1], [0.5, 2, 2]]),
              np.tile(np.eye(3) * 0.05, (3, 1, 1)), np.linspace(0, 1, 11))
    assert np.all(np.isfinite(out.responsibilities))
    assert np.allclose(out.responsibilities.sum(axis=1), 1.0)


def test_style_model_imports_no_scipy_special():
    code = ("import numpy as np\n"
            "from teachingbot_cli.style.gmm import gmr\n"
            "g = gmr(np.array([0.5, 0.5]), np.array([[0.2, 0, 0], [0.8, 1, 1]]),\n"
            "        np.tile(np.eye(3) * 0.05, (2, 1, 1)), np.linspace(0, 1, 11))\n"
            "assert np.all(np.isfinite(g.mean))\n")
    assert imported_in_a_fresh_process(code, ("scipy.special",)) == [False]
