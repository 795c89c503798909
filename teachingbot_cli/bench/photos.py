"""Benchmark of the photo pipeline on the generated set (``characters.photoset``).

Per photo: the time ``characters.photo.extract_photo`` takes on the decoded picture (median
and p90 per family; the goal is ≤ 100 ms) — as a process without numba runs it (``tb
characters extract``: numba's import would cost more than its loops save on one photo) and, in
``extract_in_session_ms``, as a session's process runs it (numba loaded for the 1 kHz kernels,
so the registration's and the stroke search's compiled loops in use; the two results
compared) — and how it did against the truth: per family, with
and without markers, the share of drawn strokes found, the right way round and within 3 % of
the box (DTW per step), for the development seeds and for a held-out seed set, plus the
judgement cases (blank → no_ink, missing reported, extra reported, false extra) and the
conditions (turned photos turned back or refused; grid or ruled paper, small writing, dry
pen). Also the wall
time of one ``tb characters extract`` call on a photo, start-up included (goal ≤ 0.5 s), next
to ``tb --version`` (the interpreter and the CLI alone), as medians of repeated calls.

The cases are generated in two worker processes; the extraction is timed inside them, one
photo at a time.
"""

from __future__ import annotations

import contextlib
import os
import resource
import subprocess
import sys
import tempfile
import time
import zlib

import numpy as np

BOX_MM = 200.0


def _same(a, b) -> bool:
    """Whether two extractions of one photo agree: the same refusal, or the same statuses,
    frame and issues and waypoints within 1e-6 px (the compiled loops differ from numpy's by
    float rounding only)."""
    if isinstance(a, Exception) or isinstance(b, Exception):
        return type(a) is type(b) and str(a) == str(b)
    return (a.status == b.status and a.frame == b.frame and list(a.issues) == list(b.issues)
            and [s.status for s in a.statuses] == [s.status for s in b.statuses]
            and all(np.array_equal(np.isfinite(p), np.isfinite(q))
                    and np.allclose(p, q, rtol=0, atol=1e-6, equal_nan=True)
                    for p, q in zip(a.waypoints, b.waypoints, strict=True)))


def _one(spec, session: bool = False):
    from teachingbot_cli.characters import photoset
    from teachingbot_cli.characters.photo import extract_photo
    from teachingbot_cli.characters.reference import load_reference
    from teachingbot_cli.characters.source import open_source
    from teachingbot_cli.errors import DataError
    from teachingbot_cli.jit_cache import numba_loaded, numpy_only

    session = session and numba_loaded()  # False under NUMBA_DISABLE_JIT
    src = open_source()
    case = photoset.make_case(spec, src.get(spec.char))
    ref = load_reference(spec.char, src)

    def timed(compiled: bool):
        with contextlib.nullcontext() if compiled else numpy_only():
            t0, c0 = time.perf_counter(), time.process_time()
            try:
                w = extract_photo(case.image, ref, BOX_MM)
            except DataError as e:
                w = e
            return w, (time.perf_counter() - t0) * 1e3, (time.process_time() - c0) * 1e3

    if session:  # both paths, in turn: which first by the case (a second run of a photo
        # finds its memory warm)
        first = zlib.crc32(spec.name.encode()) % 2 == 0
        runs = dict((c, timed(c)) for c in ((True, False) if first else (False, True)))
    else:
        runs = {False: timed(False)}
    w, ms, cpu_ms = runs[False]
    out = photoset.score(case, w)
    if session:
        out["session_ms"], out["session_cpu_ms"] = runs[True][1], runs[True][2]
        out["session_same"] = _same(w, runs[True][0])
    pen = case.params.get("pen", {})
    out["conditions"] = {"turn_deg": case.params.get("turn_deg", 0),
                         "sheet": case.params.get("sheet", "plain"),
                         "small": bool(case.params.get("small")),
                         "dry": float(pen.get("dry", 0.0)) > 0, "pen": pen.get("kind")}
    out["ms"] = ms
    out["cpu_ms"] = cpu_ms
    out["megapixels"] = case.image.shape[0] * case.image.shape[1] / 1e6
    return out


def evaluate(seeds, chars: str | None = None, processes: int = 2, session: bool = False
             ) -> list[dict]:
    """Score every case of ``seeds`` (all families, with and without markers), each extracted
    as a process without numba does; with ``session`` also timed as a session's process does
    (with its compiled kernels), the two results compared."""
    from functools import partial
    from multiprocessing import get_context

    from teachingbot_cli.characters import photoset

    specs = photoset.case_specs(seeds, chars=chars) if chars else photoset.case_specs(seeds)
    one = partial(_one, session=session)
    if processes <= 1:
        _worker(session)
        return [one(s) for s in specs]
    with get_context("spawn").Pool(processes, initializer=_worker, initargs=(session,)) as pool:
        return pool.map(one, specs, chunksize=2)


def _worker(session: bool) -> None:
    """A worker: one thread; with ``session`` also numba loaded and the character kernels read
    from their cache, as in a session's process (the scored extraction still runs as a process
    without numba does, :func:`~teachingbot_cli.jit_cache.numpy_only`)."""
    os.environ["OMP_NUM_THREADS"] = "1"
    import cv2

    cv2.setNumThreads(1)
    if not session:
        return
    import numba  # noqa: F401 - loaded: the character code's kernels are used from here on

    from teachingbot_cli.characters import photoset
    from teachingbot_cli.characters.photo import extract_photo
    from teachingbot_cli.characters.reference import load_reference
    from teachingbot_cli.characters.source import open_source
    from teachingbot_cli.jit_cache import numba_loaded

    if not numba_loaded():  # NUMBA_DISABLE_JIT: nothing compiled to time
        return
    src = open_source()  # the kernels' first call (their cache read) outside the timings
    case = photoset.make_case(photoset.CaseSpec("scan", False, "十", "normal", 0), src.get("十"))
    extract_photo(case.image, load_reference("十", src), BOX_MM)


def _timing(scores: list[dict], prefix: str = "") -> dict:
    """Wall and CPU time of the extraction (median, p90) per family and over all photos. The
    workers run single-threaded, so on a shared machine the CPU time is the figure an idle
    machine would show; the wall time includes waiting for a core. ``prefix`` ``session_``:
    the times of the same photos extracted as in a session's process."""
    def stats(rows):
        out = {}
        for key in ("ms", "cpu_ms"):
            v = [s[prefix + key] for s in rows]
            name = "" if key == "ms" else "cpu_"
            out[f"{name}median_ms"] = round(float(np.median(v)), 1)
            out[f"{name}p90_ms"] = round(float(np.percentile(v, 90)), 1)
        out["photos"] = len(rows)
        return out

    out = {}
    for fam in ("scan", "photo", "hard"):
        rows = [s for s in scores if s["family"] == fam]
        if rows:
            out[fam] = {**stats(rows), "megapixels_median": round(float(np.median(
                [s["megapixels"] for s in rows])), 2)}
    out["all"] = stats(scores)
    return out


def _session_timing(scores: list[dict]) -> dict:
    """The photos timed again as a session's process extracts them (numba loaded for the
    1 kHz kernels, so the character code's compiled loops in use), and in how many the two
    extractions agreed."""
    if not scores or "session_ms" not in scores[0]:
        return {"skipped": "numba's JIT is disabled (NUMBA_DISABLE_JIT)"}
    out = _timing(scores, "session_")
    out["same_result"] = f"{sum(s['session_same'] for s in scores)}/{len(scores)}"
    return out


def _printed_lines(sheet: str) -> bool:
    """A 田/米 grid (printed sheet or grid paper), ruled or squared paper."""
    return sheet in ("lined", "squared") or sheet.startswith("grid") or (
        sheet.startswith("markers") and not sheet.endswith("none"))


def conditions(scores: list[dict]) -> dict:
    """The judgement conditions across the families, with and without markers: turned photos
    (turned back: every stroke passed; refused; neither), and the strokes passed on printed
    grid or ruled paper, small writing and dry pen against the rest, with the share of those
    normal writings reported as having extra ink."""
    out: dict = {}
    for mk in (False, True):
        rows = [s for s in scores if s["markers"] == mk and s["kind"] == "normal"]
        turned = [s for s in rows if s["conditions"]["turn_deg"]]
        back = sum(s["status"] != "refused" and all(st["passed"] for st in s["strokes"])
                   for s in turned)
        refused = sum(s["status"] == "refused" for s in turned)
        groups = {
            "grid_or_ruled": [s for s in rows if _printed_lines(s["conditions"]["sheet"])],
            "small": [s for s in rows if s["conditions"]["small"]],
            "dry_pen": [s for s in rows if s["conditions"]["dry"]],
            "upright": [s for s in rows if not s["conditions"]["turn_deg"]],
        }
        table = {"turned": {"writings": len(turned), "turned_back": back, "refused": refused,
                            "neither": len(turned) - back - refused}}
        for name, group in groups.items():
            strokes = [st for s in group for st in s["strokes"]]
            table[name] = {
                "writings": len(group),
                "strokes_passed": round(sum(st["passed"] for st in strokes) / len(strokes), 4)
                if strokes else None,
                "false_extra": f"{sum(bool(s.get('extra_reported')) for s in group)}/{len(group)}"}
        table["sheets"] = sorted({s["conditions"]["sheet"] for s in rows})
        out["markers" if mk else "plain"] = table
    return out


def cli_wall(repeats: int = 5) -> dict:
    """Median wall time of ``tb characters extract`` on a generated photo, and of
    ``tb --version``, each a fresh process, with its CPU time (user + system: what an idle
    machine's wall time would be, near enough, for a single-threaded call)."""
    from teachingbot_cli.characters.photoset import CaseSpec, make_case
    from teachingbot_cli.characters.source import open_source

    case = make_case(CaseSpec("photo", True, "木", "normal", 1), open_source().get("木"))
    tb = [sys.executable, "-m", "teachingbot_cli"]
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "photo" + case.suffix)
        with open(path, "wb") as f:
            f.write(case.encoded)
        runs = {"extract": tb + ["characters", "extract", path, "--char", "木", "--json"],
                "version": tb + ["--version"]}
        out = {}
        for name, cmd in runs.items():
            subprocess.run(cmd, capture_output=True, check=True)  # warm the file cache
            walls, cpus = [], []
            for _ in range(repeats):
                r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
                t0 = time.perf_counter()
                subprocess.run(cmd, capture_output=True, check=True)
                walls.append(time.perf_counter() - t0)
                r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
                cpus.append(r1.ru_utime - r0.ru_utime + r1.ru_stime - r0.ru_stime)
            out[f"{name}_wall_s_median"] = round(float(np.median(walls)), 3)
            out[f"{name}_cpu_s_median"] = round(float(np.median(cpus)), 3)
    out["photo_megapixels"] = round(case.image.shape[0] * case.image.shape[1] / 1e6, 2)
    out["package_byte_compiled"] = _byte_compiled()
    return out


def _byte_compiled() -> bool:
    """Whether every module of the package has its up-to-date bytecode on disk (``make setup``
    writes it): without, each call compiles the package's modules anew (about 0.15 s)."""
    import importlib.util
    from pathlib import Path

    import teachingbot_cli

    for src in Path(teachingbot_cli.__file__).parent.rglob("*.py"):
        pyc = Path(importlib.util.cache_from_source(str(src)))
        if not pyc.is_file() or pyc.stat().st_mtime < src.stat().st_mtime:
            return False
    return True


def run(quick: bool) -> dict:
    from teachingbot_cli.characters import photoset

    dev = list(photoset.DEV_SEEDS[:1 if quick else 3])
    held = list(photoset.HELD_OUT_SEEDS[:1 if quick else 3])
    chars = "乙十口王田" if quick else None
    dev_scores = evaluate(dev, chars, session=True)
    held_scores = evaluate(held, chars, session=True)
    return {
        "seeds": {"development": dev, "held_out": held},
        "extract_ms": _timing(dev_scores + held_scores),
        "extract_in_session_ms": _session_timing(dev_scores + held_scores),
        "development": photoset.summarise(dev_scores),
        "held_out": photoset.summarise(held_scores),
        "conditions": {"development": conditions(dev_scores),
                       "held_out": conditions(held_scores)},
        "cli": cli_wall(3 if quick else 5),
    }
