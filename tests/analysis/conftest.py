"""A small simulated study, made once per test session: 2 participants of a protocol that
extends ``quick.toml`` with three one-stroke characters (one per method), L = 2 and M = 1."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from tests.conftest import FIXTURE_DATA, one_stroke_protocol

ROOT = Path(__file__).resolve().parents[2]
PARTICIPANTS = ("P0-1", "P2-3")

@pytest.fixture(scope="session")
def tiny_study(tmp_path_factory) -> Path:
    """The ``--out`` folder of the study (sessions in ``<out>/tiny/<id>``); do not modify it —
    copy it (``study_copy``) to damage files."""
    from teachingbot_cli.simulation import FACTORY
    from teachingbot_cli.study.runner import plan_jobs, run_study

    base = tmp_path_factory.mktemp("tiny")
    proto = one_stroke_protocol(base / "tiny.toml", "tiny", "Test study: three one-stroke "
                                "characters, L = 2, M = 1.", "repetitions = 2\niterations = 1\n")
    out = base / "runs"
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("TB_CHARACTER_DATA", str(FIXTURE_DATA))  # inherited by the workers
        jobs = plan_jobs(proto, [ROOT / "participants" / f"{p}.toml" for p in PARTICIPANTS], out,
                         resume=False, robot="sim", capture=None, factory=FACTORY)
        run_study(jobs, jobs=2)
    return out


@pytest.fixture
def study_copy(tiny_study, tmp_path) -> Path:
    """A private copy of the study to damage."""
    dest = tmp_path / "runs"
    shutil.copytree(tiny_study, dest)
    return dest


@pytest.fixture(scope="session")
def tiny_results(tiny_study):
    from teachingbot_cli.analysis.results import analyse

    return analyse([tiny_study], jobs=1)


# -- an independent DTW (anti-diagonal recursion in numpy) ---------------------------------------


def dtw_truth(a: np.ndarray, b: np.ndarray) -> float:
    """√ of the cheapest monotone warping path's sum of squared distances, computed by
    anti-diagonals (no library)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    n, m = len(a), len(b)
    cost = ((a[:, None, :] - b[None, :, :]) ** 2).sum(-1)
    acc = np.full((n + 1, m + 1), np.inf)
    acc[0, 0] = 0.0
    for d in range(2, n + m + 1):
        i = np.arange(max(1, d - m), min(n, d - 1) + 1)
        j = d - i
        best = np.minimum(np.minimum(acc[i - 1, j], acc[i, j - 1]), acc[i - 1, j - 1])
        acc[i, j] = cost[i - 1, j - 1] + best
    return float(np.sqrt(acc[n, m]))
