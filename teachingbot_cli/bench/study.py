"""The study's own speed: the paper protocol for one participant and for fifteen.

- ``one_participant_s``: a fresh paper-protocol session of one simulated participant (P1-1) in
  a fresh process with one BLAS thread, as ``tb session run`` would run it (goal ≤ 15 s), with
  the share of the simulated time (guided writings) and the real-time factor of the whole
  session; the best of ``repeats`` runs (the machine's load moves single runs by ±2 s), each
  run's time listed, and the CPU time of each (this process's; on a shared machine the wall
  time also holds the waits for the other processes' turns). ``quick`` runs the quick protocol instead, once. A fresh process matters:
  run after the other benchmarks in their process, the same session took ~10 % longer.
- ``fifteen_participants_jobs2_s``: the wall time of the cached 15-participant paper study
  (``_paper_study``) made with two worker processes (goal ≤ 300 s) — measured when the cache was
  made in one go; the figure says when. Skipped with ``quick``.
"""

from __future__ import annotations

import json
import tempfile
import time
from pathlib import Path
from typing import Any

from teachingbot_cli.paths import PARTICIPANTS_DIR, PROTOCOLS_DIR

ONE_TARGET_S = 15.0
FIFTEEN_TARGET_S = 300.0


def _one_fresh(protocol: str, repeats: int) -> dict[str, Any]:
    """``_one`` in a fresh spawned process, ``repeats`` times; the fastest run, all times."""
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    from teachingbot_cli.threads import one_blas_thread

    one_blas_thread()  # inherited by the spawned process before it imports numpy
    runs = []
    for _ in range(repeats):
        with ProcessPoolExecutor(max_workers=1, mp_context=mp.get_context("spawn")) as pool:
            runs.append(pool.submit(_one, protocol).result())
    best = min(runs, key=lambda r: r["one_participant_s"])
    return {**best, "one_participant_runs_s": [r["one_participant_s"] for r in runs],
            "one_participant_runs_cpu_s": [r["one_participant_cpu_s"] for r in runs]}


def _one(protocol: str) -> dict[str, Any]:
    from teachingbot_cli.simulation import FACTORY
    from teachingbot_cli.study.runner import plan_jobs, run_session
    from teachingbot_cli.threads import one_blas_thread

    one_blas_thread()
    with tempfile.TemporaryDirectory() as tmp:
        jobs = plan_jobs(PROTOCOLS_DIR / f"{protocol}.toml", [PARTICIPANTS_DIR / "P1-1.toml"], tmp,
                         resume=False, robot="sim", capture=None, factory=FACTORY)
        t0, c0 = time.perf_counter(), time.process_time()
        result = run_session(jobs[0])
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        manifest = json.loads((result.folder / "manifest.json").read_text(encoding="utf-8"))
    guided = [w["summary"] for w in manifest["writings"] if "ticks" in w["summary"]]
    simulated_s = sum(g["ticks"] for g in guided) / 1000.0
    return {
        "protocol": protocol,
        "one_participant_s": round(wall, 2),
        "one_participant_cpu_s": round(cpu, 2),
        "one_participant_goal_s": ONE_TARGET_S,
        "writings": len(manifest["writings"]),
        "guided_writings": len(guided),
        "simulated_guidance_s": round(simulated_s, 1),
        "session_real_time_factor": round(simulated_s / wall, 2),
        "stopped_guided_writings": sum(1 for g in guided if g.get("stop_reason") != "completed"),
    }


def run(quick: bool) -> dict[str, Any]:
    out = _one_fresh("quick", 1) if quick else _one_fresh("paper", 3)
    if quick:
        return out
    from teachingbot_cli.bench._paper_study import paper_study

    info: dict[str, Any] = {}
    folder = paper_study(jobs=2, info=info)
    made = folder / "made.json"
    if made.is_file():
        doc = json.loads(made.read_text(encoding="utf-8"))
        out.update({"fifteen_participants_jobs2_s": doc["wall_s"],
                    "fifteen_participants_goal_s": FIFTEEN_TARGET_S,
                    "fifteen_measured_at": doc["made_at"],
                    "fifteen_measured_now": bool(info.get("made"))})
    else:
        out["fifteen_participants_jobs2_s"] = None
        out["fifteen_note"] = ("the cached study was completed piecewise (resumed), so its wall "
                               "time is not one measurement; delete " + str(Path(folder)) +
                               " to measure it")
    return out
