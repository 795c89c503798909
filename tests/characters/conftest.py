"""Fixtures of the characters tests: references of the study set from the vendored data."""

from __future__ import annotations

import numpy as np
import pytest

STUDY = "一乙丨二十人大口山王木日田白目"


@pytest.fixture(scope="session")
def refs(char_source):
    """Reference characters (N = 200, S = 128) of the 15 study characters."""
    from teachingbot_cli.characters.reference import load_reference

    return {c: load_reference(c, char_source, 200, 128) for c in STUDY}


def random_lines(rng: np.random.Generator, shape: tuple[int, int], fewest: int, most: int,
                 widest: int) -> np.ndarray:
    """A uint8 mask (0/1) of ``shape`` with ``fewest`` to ``most`` straight lines, 1 to
    ``widest`` px wide, their ends up to 5 px beyond the picture: ink that may touch or cross
    its edges (for comparing an operation on the ink's box with the whole picture's)."""
    import cv2

    u8 = np.zeros(shape, np.uint8)
    for _ in range(int(rng.integers(fewest, most + 1))):
        a = (int(rng.integers(-5, shape[1] + 5)), int(rng.integers(-5, shape[0] + 5)))
        b = (int(rng.integers(-5, shape[1] + 5)), int(rng.integers(-5, shape[0] + 5)))
        cv2.line(u8, a, b, 1, int(rng.integers(1, widest + 1)))
    return u8


def compiled_or_numpy(request, monkeypatch, compiled, owner=None) -> str:
    """For a fixture with params ``["compiled", "numpy"]``: a module's compiled loops
    (``compiled()``, the module's own check, must then find them; skipped when numba's JIT is
    disabled) or its plain ones (``owner._compiled`` made to find none; by default the
    registration's, ``register._compiled``)."""
    from teachingbot_cli.characters import register

    if request.param == "compiled":
        import numba

        if numba.config.DISABLE_JIT:
            pytest.skip("numba's JIT is disabled (NUMBA_DISABLE_JIT): no compiled loops to test")
        assert compiled() is not None
    else:
        monkeypatch.setattr(owner or register, "_compiled", lambda: None)
    return request.param
