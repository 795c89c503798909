"""Benchmark of the photo pipeline on the generated set (``characters.photoset``).

Per photo: the time ``characters.photo.extract_photo`` takes on the decoded picture (median
and p90 per family; the goal is ≤ 100 ms), and how it did against the truth: per family, with
and without markers, the share of drawn strokes found, the right way round and within 3 % of
the box (DTW per step), for the development seeds and for a held-out seed set, plus the
judgement cases (blank → no_ink, missing reported, extra reported, false extra). Also the wall
time of one ``tb characters extract`` call on a photo, start-up included (goal ≤ 0.5 s), next
to ``tb --version`` (the interpreter and the CLI alone), as medians of repeated calls.

The cases are generated in two worker processes; the extraction is timed inside them, one
photo at a time.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time

import numpy as np

BOX_MM = 200.0


def _one(spec):
    from teachingbot_cli.characters import photoset
    from teachingbot_cli.characters.photo import extract_photo
    from teachingbot_cli.characters.reference import load_reference
    from teachingbot_cli.characters.source import open_source
    from teachingbot_cli.errors import DataError

    src = open_source()
    case = photoset.make_case(spec, src.get(spec.char))
    ref = load_reference(spec.char, src)
    t0 = time.perf_counter()
    try:
        w = extract_photo(case.image, ref, BOX_MM)
    except DataError as e:
        w = e
    ms = (time.perf_counter() - t0) * 1e3
    out = photoset.score(case, w)
    out["ms"] = ms
    out["megapixels"] = case.image.shape[0] * case.image.shape[1] / 1e6
    return out


def evaluate(seeds, chars: str | None = None, processes: int = 2) -> list[dict]:
    """Score every case of ``seeds`` (all families, with and without markers)."""
    from multiprocessing import get_context

    from teachingbot_cli.characters import photoset

    specs = photoset.case_specs(seeds, chars=chars) if chars else photoset.case_specs(seeds)
    if processes <= 1:
        return [_one(s) for s in specs]
    with get_context("spawn").Pool(processes, initializer=_single_thread) as pool:
        return pool.map(_one, specs, chunksize=2)


def _single_thread() -> None:
    os.environ["OMP_NUM_THREADS"] = "1"
    import cv2

    cv2.setNumThreads(1)


def _timing(scores: list[dict]) -> dict:
    out = {}
    for fam in ("scan", "photo", "hard"):
        ms = [s["ms"] for s in scores if s["family"] == fam]
        if ms:
            out[fam] = {"median_ms": round(float(np.median(ms)), 1),
                        "p90_ms": round(float(np.percentile(ms, 90)), 1), "photos": len(ms),
                        "megapixels_median": round(float(np.median(
                            [s["megapixels"] for s in scores if s["family"] == fam])), 2)}
    ms = [s["ms"] for s in scores]
    out["all"] = {"median_ms": round(float(np.median(ms)), 1),
                  "p90_ms": round(float(np.percentile(ms, 90)), 1), "photos": len(ms)}
    return out


def cli_wall(repeats: int = 5) -> dict:
    """Median wall time of ``tb characters extract`` on a generated photo, and of
    ``tb --version``, each a fresh process."""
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
            walls = []
            for _ in range(repeats):
                t0 = time.perf_counter()
                subprocess.run(cmd, capture_output=True, check=True)
                walls.append(time.perf_counter() - t0)
            out[f"{name}_wall_s_median"] = round(float(np.median(walls)), 3)
    out["photo_megapixels"] = round(case.image.shape[0] * case.image.shape[1] / 1e6, 2)
    return out


def run(quick: bool) -> dict:
    from teachingbot_cli.characters import photoset

    dev = list(photoset.DEV_SEEDS[:1 if quick else 3])
    held = list(photoset.HELD_OUT_SEEDS[:1 if quick else 3])
    chars = "乙十口王田" if quick else None
    dev_scores = evaluate(dev, chars)
    held_scores = evaluate(held, chars)
    return {
        "seeds": {"development": dev, "held_out": held},
        "extract_ms": _timing(dev_scores + held_scores),
        "development": photoset.summarise(dev_scores),
        "held_out": photoset.summarise(held_scores),
        "cli": cli_wall(3 if quick else 5),
    }
