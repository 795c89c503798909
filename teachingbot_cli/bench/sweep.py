"""A sweep's throughput: the same small sweep with ``--jobs 2`` (local processes) and on a local
Dask cluster of two worker processes, in one run so that the machine's load hits both alike.

The sweep: the quick protocol's six characters (``quick``: three one-stroke characters), two
variants (σ_V), four participants (P0-1, P1-1, P2-1, P0-2) — eight sessions. Measured: wall time
of ``run_sweep`` (sessions, their analyses and the sweep's outputs; the Dask figure includes
starting and stopping the cluster) and sessions per minute; ``dask_over_local`` is the ratio of
the wall times (goal: within 10 %, i.e. ≤ 1.10). The order of the two runs alternates between
repeats, and the best of each is kept.

Beside them, the same sweep sent to a two-worker cluster that is already running (started
before the clock, as a lab's cluster would be, reached by its ``tcp://`` address):
``dask_running2_s`` and ``dask_running_over_local`` — the executor's throughput without the
cluster's start and stop, which a sweep of eight short sessions does not amortise. That
cluster's workers have the settings a lab's should have (``executors.WORKER_CONFIG``).
"""

from __future__ import annotations

import shutil
import tempfile
import time
from pathlib import Path
from typing import Any

from teachingbot_cli.paths import PARTICIPANTS_DIR, PROTOCOLS_DIR

PEOPLE = ("P0-1", "P1-1", "P2-1", "P0-2")
GOAL_RATIO = 1.10

SPEC = """[sweep]
name = "bench"
protocol = "{protocol}"
participants = "people"
replicates = 1
seed = 3
{base}
[grid]
"gp.sigma_v" = [5e-6, 2e-3]
"""


def _spec(folder: Path, quick: bool) -> Path:
    people = folder / "people"
    people.mkdir(parents=True)
    for pid in PEOPLE[:2] if quick else PEOPLE:
        shutil.copy(PARTICIPANTS_DIR / f"{pid}.toml", people)
    base = '[base]\n"characters.set" = ["一", "乙", "丨"]\n' if quick else ""
    spec = folder / "spec.toml"
    spec.write_text(SPEC.format(protocol=(PROTOCOLS_DIR / "quick.toml").as_posix(), base=base),
                    encoding="utf-8")
    return spec


def _timed(sweep, out: Path, **how) -> float:
    from teachingbot_cli.simulation import FACTORY, check_participant
    from teachingbot_cli.study.sweep import run_sweep

    t0 = time.perf_counter()
    run_sweep(sweep, out, factory=FACTORY, check=check_participant, **how)
    return time.perf_counter() - t0


def _on_a_running_cluster(sweep, root: Path, repeats: int) -> list[float]:
    """Wall times of the sweep on a two-worker local cluster started beforehand."""
    import os

    import dask
    import distributed

    from teachingbot_cli.study.executors import WORKER_CONFIG
    from teachingbot_cli.threads import THREAD_ENV

    env = {k: "1" for k in THREAD_ENV}
    if os.environ.get("TB_CHARACTER_DATA"):
        env["TB_CHARACTER_DATA"] = os.environ["TB_CHARACTER_DATA"]
    times = []
    with dask.config.set(WORKER_CONFIG), distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
            worker_dashboard_address=None, env=env, silence_logs=40) as cluster:
        for i in range(repeats):
            out = root / f"running-{i}"
            times.append(round(_timed(sweep, out, scheduler=cluster.scheduler_address), 2))
            shutil.rmtree(out)
    return times


def run(quick: bool) -> dict[str, Any]:
    try:
        import distributed  # noqa: F401
    except ImportError:
        return {"skipped": "needs the [cluster] extra (dask[distributed])"}
    from teachingbot_cli.study.sweep import load_sweep
    from teachingbot_cli.threads import one_blas_thread

    one_blas_thread()
    repeats = 1 if quick else 2
    local, dask = [], []
    with tempfile.TemporaryDirectory(prefix="tb-bench-sweep-") as tmp:
        root = Path(tmp)
        sweep = load_sweep(_spec(root, quick))
        sessions = len(sweep.variants) * len(list((root / "people").glob("*.toml")))
        for i in range(repeats):
            order = (("local", {"jobs": 2}), ("dask", {"scheduler": "local:2"}))
            for name, how in order if i % 2 == 0 else order[::-1]:
                out = root / f"{name}-{i}"
                (local if name == "local" else dask).append(round(_timed(sweep, out, **how), 2))
                shutil.rmtree(out)
        running = _on_a_running_cluster(sweep, root, repeats)
    best_local, best_dask = min(local), min(dask)
    return {
        "sessions": sessions,
        "jobs2_s": best_local,
        "dask_local2_s": best_dask,
        "jobs2_runs_s": local,
        "dask_local2_runs_s": dask,
        "jobs2_sessions_per_min": round(60 * sessions / best_local, 2),
        "dask_local2_sessions_per_min": round(60 * sessions / best_dask, 2),
        "dask_over_local": round(best_dask / best_local, 3),
        "dask_running2_s": min(running),
        "dask_running2_runs_s": running,
        "dask_running_over_local": round(min(running) / best_local, 3),
        "goal_ratio": GOAL_RATIO,
    }
