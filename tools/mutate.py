"""Mutation testing of TeachingBot, one module at a time: ``make mutate [MODULE=control/safety.py]``.

mutmut (3.x) makes the mutants and runs the tests; this driver only prepares what mutmut cannot
do by itself and scores what it found:

- **per module, its own tests.** ``[tool.teachingbot.mutation.modules]`` in ``pyproject.toml``
  names each module's test files and its bar; the driver stages a copy of the project for the
  module (``out/mutation/<module>/``) whose ``[tool.mutmut]`` mutates that module only and runs
  those tests only. The shared mutmut settings come from the project's own ``[tool.mutmut]``.
- **the numba kernels as plain Python.** mutmut leaves decorated functions alone, and a
  mutant could not be compiled anyway (its trampoline picks the mutant at run time). A module
  that defines ``@njit`` kernels is therefore staged with those decorator lines commented out
  and run under ``NUMBA_DISABLE_JIT=1``, which makes ``njit`` the identity: the staged code is
  what numba would have compiled, executed by Python. Its tests must not need compiled code
  (the MuJoCo simulation does); ``docs/mutation.md`` says how they are written.
- **the score a reviewer would take.** killed / (mutants − those judged equivalent), where a
  mutant that no test executes counts as a survivor, and a survivor is excluded only when
  ``tools/equivalent_mutants.toml`` lists it with a reason. Entries match by module, function
  and the changed code (not by mutmut's numbering, which moves when a function is edited).

Results: ``out/mutation/scores.json`` (every module measured so far, one entry per module) and,
per module, ``out/mutation/<module>/survivors.txt`` with the diff of every survivor not judged
equivalent. The exit status is non-zero when a module is below its bar or its tests fail
unmutated.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import time
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = "teachingbot_cli"
COPIED = (PACKAGE, "tests", "protocols", "participants")
"""What a staged copy holds besides its pyproject.toml (tests read protocols and participants)."""

NJIT_LINE = re.compile(r"^(?P<indent>[ \t]*)@(?:numba\.)?n?jit\b.*$", re.MULTILINE)

DETECTED = {"killed", "timeout", "segfault", "caught by type check"}
"""mutmut statuses in which the tests did not pass with the mutant."""
UNDETECTED = {"survived", "no tests"}
"""mutmut statuses in which the mutant went unnoticed (no test executes it, or all pass)."""


# ----------------------------------------------------------------------------- configuration
@dataclass(frozen=True)
class ModuleSpec:
    path: str
    """Module path inside the package, e.g. ``control/safety.py``."""
    tests: tuple[str, ...]
    min_score: float
    functions: dict[str, float] = field(default_factory=dict)
    """Optional bars on single functions (the controller's ``tick``), percent."""
    label: str = ""
    """The entry's name in pyproject.toml (the module path, or e.g. ``control/controller.py
    (loop)`` for a second entry on the same module with another scope)."""
    scope: tuple[str, ...] = ()
    """If given, only these functions are mutated (``Class.method`` for methods); the score is
    theirs, and the report says which functions were left out."""

    def patterns(self) -> list[str]:
        """mutmut's mutant-name patterns for ``scope`` (empty: the whole module)."""
        module = f"{PACKAGE}.{self.path.removesuffix('.py').replace('/', '.')}"
        out = []
        for fn in self.scope:
            mangled = "xǁ" + "ǁ".join(fn.split(".")) if "." in fn else f"x_{fn}"
            out.append(f"{module}.{mangled}__mutmut_*")
        return out

    @property
    def slug(self) -> str:
        name = (self.label or self.path).replace(".py", "").replace("/", ".")
        return re.sub(r"[^A-Za-z0-9_.-]+", "-", name).strip("-")

    @property
    def source(self) -> Path:
        return ROOT / PACKAGE / self.path


def load_settings() -> tuple[dict, dict, dict[str, ModuleSpec]]:
    """([tool.mutmut], [tool.pytest.ini_options], module specs) of the project's pyproject."""
    data = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    tool = data.get("tool", {})
    mut = tool.get("teachingbot", {}).get("mutation", {})
    specs = {}
    for label, entry in mut.get("modules", {}).items():
        specs[label] = ModuleSpec(entry.get("module", label), tuple(entry["tests"]),
                                  float(entry["min_score"]),
                                  {k: float(v) for k, v in entry.get("functions", {}).items()},
                                  label, tuple(entry.get("scope", ())))
    return tool.get("mutmut", {}), tool.get("pytest", {}).get("ini_options", {}), specs


def load_equivalents() -> list[dict]:
    path = ROOT / "tools" / "equivalent_mutants.toml"
    if not path.exists():
        return []
    entries = tomllib.loads(path.read_text(encoding="utf-8")).get("mutant", [])
    for i, e in enumerate(entries):
        missing = {"module", "function", "original", "mutant", "reason"} - set(e)
        if missing:
            sys.exit(f"error: {path.name} entry {i + 1} lacks {', '.join(sorted(missing))}")
        if not str(e["reason"]).strip():
            sys.exit(f"error: {path.name} entry {i + 1} ({e['module']}) gives no reason")
    return entries


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int | float):
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def _toml_table(name: str, table: dict) -> str:
    return f"[{name}]\n" + "".join(f"{k} = {_toml_value(v)}\n" for k, v in table.items())


# ----------------------------------------------------------------------------- staging
def has_kernels(source: str) -> bool:
    return NJIT_LINE.search(source) is not None


def stage(spec: ModuleSpec, mutmut_cfg: dict, pytest_cfg: dict, out: Path) -> Path:
    """A fresh copy of the project in which mutmut mutates ``spec`` only."""
    folder = out / spec.slug
    if folder.exists():
        shutil.rmtree(folder)
    folder.mkdir(parents=True)
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc")
    for name in COPIED:
        shutil.copytree(ROOT / name, folder / name, ignore=ignore)
    target = folder / PACKAGE / spec.path
    text = target.read_text(encoding="utf-8")
    if has_kernels(text):  # the same lines, the decorators commented out: plain Python
        target.write_text(NJIT_LINE.sub(lambda m: f"{m['indent']}# {m[0].strip()}  "
                                        "(mutation run: plain Python)", text), encoding="utf-8")
    cfg = dict(mutmut_cfg)
    cfg["source_paths"] = [PACKAGE]
    cfg["only_mutate"] = [f"{PACKAGE}/{spec.path}"]
    cfg["pytest_add_cli_args_test_selection"] = list(spec.tests)
    cfg["also_copy"] = ["protocols", "participants"]
    (folder / "pyproject.toml").write_text(
        "# staged by tools/mutate.py for one module's mutation run; not the project's file\n"
        + _toml_table("tool.mutmut", cfg) + "\n" + _toml_table("tool.pytest.ini_options", pytest_cfg),
        encoding="utf-8")
    return folder


# ----------------------------------------------------------------------------- scoring
def function_of(mutant: str) -> str:
    """``teachingbot_cli.control.safety.x_record__mutmut_3`` → ``record``;
    ``…xǁSafetyEventǁdescribe__mutmut_1`` → ``SafetyEvent.describe``."""
    name = mutant.rpartition(".")[2].rpartition("__mutmut_")[0]
    if name.startswith("xǁ"):
        return ".".join(part for part in name[2:].split("ǁ") if part)
    return name.removeprefix("x_")


def changed_code(diff: str) -> tuple[str, str]:
    """The removed and the added lines of a mutant's diff, each stripped, newline-joined."""
    minus, plus = [], []
    for line in diff.splitlines():
        if line.startswith(("---", "+++", "@@")):
            continue
        if line.startswith("-"):
            minus.append(line[1:].strip())
        elif line.startswith("+"):
            plus.append(line[1:].strip())
    return "\n".join(minus), "\n".join(plus)


def _norm(code: str) -> str:
    return "\n".join(line.strip() for line in code.strip().splitlines())


def matches(entry: dict, module: str, function: str, diff: str) -> bool:
    original, mutant = changed_code(diff)
    return (entry["module"] == module and entry["function"] == function
            and _norm(entry["original"]) == original and _norm(entry["mutant"]) == mutant)


def read_results(folder: Path, spec: ModuleSpec) -> tuple[dict[str, str], dict[str, str]]:
    """(status by mutant, diff by mutant) of a finished run, through mutmut's own readers."""
    helper = (
        "import json, sys\n"
        "from mutmut.mutation.data import SourceFileMutationData\n"
        "from mutmut.mutation.diff_apply import get_diff_for_mutant\n"
        "from mutmut.stats import status_by_exit_code\n"
        "m = SourceFileMutationData(path=sys.argv[1]); m.load()\n"
        "status = {k: status_by_exit_code[v] for k, v in m.exit_code_by_key.items()}\n"
        "detected = set(sys.argv[2].split(','))\n"
        "diffs = {k: get_diff_for_mutant(k, path=sys.argv[1]) for k in m.exit_code_by_key\n"
        "         if status[k] not in detected}  # a diff is only shown for what was missed\n"
        "print(json.dumps({'status': status, 'diffs': diffs}))\n"
    )
    res = subprocess.run([sys.executable, "-c", helper, f"{PACKAGE}/{spec.path}",
                          ",".join(sorted(DETECTED))], cwd=folder,
                         capture_output=True, text=True, check=False)
    if res.returncode != 0:
        sys.exit(f"error: reading mutmut's results in {folder} failed:\n{res.stderr.strip()}")
    data = json.loads(res.stdout)
    return data["status"], data["diffs"]


def _score(detected: int, counted: int) -> float | None:
    return round(100.0 * detected / counted, 1) if counted else None


def score(spec: ModuleSpec, status: dict[str, str], diffs: dict[str, str],
          equivalents: list[dict]) -> dict:
    entries = [e for e in equivalents if e["module"] == spec.path
               and (not spec.scope or e["function"] in spec.scope)]
    left_out = sorted({function_of(n) for n in status} - set(spec.scope)) if spec.scope else []
    if spec.scope:
        status = {n: s for n, s in status.items() if function_of(n) in spec.scope}
    used: set[int] = set()
    buckets: dict[str, int] = {}
    per_function: dict[str, dict[str, int]] = {}
    survivors, equivalent = [], []
    for name in sorted(status, key=_mutant_order):
        st = status[name]
        fn = function_of(name)
        f = per_function.setdefault(fn, {"mutants": 0, "killed": 0, "equivalent": 0})
        f["mutants"] += 1
        buckets[st] = buckets.get(st, 0) + 1
        if st in DETECTED:
            f["killed"] += 1
            continue
        hit = next((i for i, e in enumerate(entries) if matches(e, spec.path, fn, diffs[name])),
                   None)
        if st in UNDETECTED and hit is not None:
            used.add(hit)
            f["equivalent"] += 1
            equivalent.append({"mutant": name, "function": fn, "reason": entries[hit]["reason"]})
        else:
            survivors.append({"mutant": name, "function": fn, "status": st, "diff": diffs[name]})
    total = len(status)
    killed = sum(n for st, n in buckets.items() if st in DETECTED)
    counted = total - len(equivalent)
    functions = {fn: {**f, "score": _score(f["killed"], f["mutants"] - f["equivalent"])}
                 for fn, f in sorted(per_function.items())}
    bars = {"module": spec.min_score, **{f"function {k}": v for k, v in spec.functions.items()}}
    module_score = _score(killed, counted)
    failed = []
    if module_score is None or module_score < spec.min_score:
        failed.append("module")
    for fn, bar in spec.functions.items():
        s = functions.get(fn, {}).get("score")
        if s is None or s < bar:
            failed.append(f"function {fn}")
    return {
        "module": spec.label or spec.path,
        "tests": list(spec.tests),
        "scope": list(spec.scope) or "whole module",
        "functions_left_out": left_out,
        "mutants": total,
        "killed": killed,
        "survived": len(survivors),
        "equivalent": len(equivalent),
        "score": module_score,
        "bars": bars,
        "below_bar": failed,
        "statuses": dict(sorted(buckets.items())),
        "functions": functions,
        "survivors": survivors,
        "equivalents": equivalent,
        "stale_equivalents": [{k: e[k] for k in ("function", "original", "mutant")}
                              for i, e in enumerate(entries) if i not in used],
    }


def _mutant_order(name: str) -> tuple[str, int]:
    base, _, n = name.rpartition("__mutmut_")
    return base, int(n) if n.isdigit() else 0


# ----------------------------------------------------------------------------- running
def run_module(spec: ModuleSpec, mutmut_cfg: dict, pytest_cfg: dict, out: Path, jobs: int,
               equivalents: list[dict], rescore: dict | None = None) -> dict:
    source = spec.source.read_text(encoding="utf-8")
    kernels = has_kernels(source)
    if rescore is not None:  # score the last run again (after editing the equivalent list)
        folder = out / spec.slug
        log = folder / "mutmut.log"
        if not (folder / "mutants").exists() or not log.exists():
            return {"module": spec.label or spec.path, "error": "no earlier run to rescore",
                    "log": str(log), "seconds": 0.0, "below_bar": ["module"]}
        status, diffs = read_results(folder, spec)
        result = score(spec, status, diffs, equivalents)
        # the run's time: from the staged copy being made to mutmut's last word
        result["seconds"] = round(log.stat().st_mtime
                                  - (folder / "pyproject.toml").stat().st_mtime, 1)
        result["kernels_as_python"] = kernels
        _write_survivors(folder, result)
        return result
    folder = stage(spec, mutmut_cfg, pytest_cfg, out)
    env = dict(os.environ)
    env.setdefault("TB_CACHE_DIR", str(ROOT / ".cache"))  # the downloaded character data
    env["PYTHONDONTWRITEBYTECODE"] = "1"
    if kernels:
        env["NUMBA_DISABLE_JIT"] = "1"
    print(f"== {spec.label or spec.path}: {len(spec.tests)} test file(s)"
          + (f", functions {', '.join(spec.scope)}" if spec.scope else "")
          + (", kernels as plain Python (NUMBA_DISABLE_JIT=1)" if kernels else ""), flush=True)
    start = time.monotonic()
    log = folder / "mutmut.log"
    with log.open("w", encoding="utf-8") as f:
        res = subprocess.run([sys.executable, "-m", "mutmut", "run", "--max-children", str(jobs),
                              *spec.patterns()],
                             cwd=folder, env=env, stdout=f, stderr=subprocess.STDOUT, check=False)
    seconds = round(time.monotonic() - start, 1)
    meta = folder / "mutants" / PACKAGE / (spec.path + ".meta")
    if res.returncode != 0 or not meta.exists():
        tail = "\n".join(log.read_text(encoding="utf-8", errors="replace").splitlines()[-30:])
        return {"module": spec.label or spec.path, "error": f"mutmut exited with {res.returncode}", "log": str(log),
                "log_tail": tail, "seconds": seconds, "below_bar": ["module"]}
    status, diffs = read_results(folder, spec)
    result = score(spec, status, diffs, equivalents)
    result["seconds"] = seconds
    result["kernels_as_python"] = kernels
    _write_survivors(folder, result)
    return result


def _write_survivors(folder: Path, result: dict) -> None:
    with (folder / "survivors.txt").open("w", encoding="utf-8") as f:
        for s in result["survivors"]:
            f.write(f"# {s['mutant']} ({s['status']}) in {s['function']}\n{s['diff']}\n\n")


def report_line(r: dict) -> str:
    if "error" in r:
        return f"{r['module']:<34} ERROR {r['error']} (see {r['log']})"
    bar = r["bars"]["module"]
    flag = "ok" if not r["below_bar"] else "BELOW " + ", ".join(r["below_bar"])
    s = "n/a" if r["score"] is None else f"{r['score']:.1f} %"
    return (f"{r['module']:<34} {s:>8}  killed {r['killed']:>4}/{r['mutants'] - r['equivalent']:<4}"
            f" equivalent {r['equivalent']:>3}  survivors {r['survived']:>3}  "
            f"{r['seconds']:>6.0f} s  bar {bar:g} %  {flag}")


def main(argv: list[str] | None = None) -> int:
    mutmut_cfg, pytest_cfg, specs = load_settings()
    ap = argparse.ArgumentParser(description="Mutation testing per module (mutmut).")
    ap.add_argument("modules", nargs="*", metavar="MODULE",
                    help=f"module paths inside {PACKAGE}/ (default: every configured module): "
                         + ", ".join(specs))
    ap.add_argument("--jobs", type=int, default=2, help="mutants tested in parallel")
    ap.add_argument("--out", type=Path, default=ROOT / "out" / "mutation")
    ap.add_argument("--rescore", action="store_true",
                    help="score the last run of each module again without running mutmut "
                         "(after editing tools/equivalent_mutants.toml)")
    args = ap.parse_args(argv)
    chosen = args.modules or list(specs)
    unknown = [m for m in chosen if m not in specs]
    if unknown:
        print(f"error: {', '.join(unknown)} not configured in [tool.teachingbot.mutation.modules] "
              f"of pyproject.toml (configured: {', '.join(specs)})", file=sys.stderr)
        return 2
    equivalents = load_equivalents()
    args.out.mkdir(parents=True, exist_ok=True)
    scores_path = args.out / "scores.json"
    scores = json.loads(scores_path.read_text(encoding="utf-8")) if scores_path.exists() else {}
    bad = False
    for path in chosen:
        r = run_module(specs[path], mutmut_cfg, pytest_cfg, args.out, args.jobs, equivalents,
                       scores.get(path, {}) if args.rescore else None)
        # another run may have finished meanwhile: read the file again, replace this entry only
        scores = json.loads(scores_path.read_text(encoding="utf-8")) if scores_path.exists() \
            else {}
        scores[path] = r
        scores_path.write_text(json.dumps(scores, indent=2, ensure_ascii=False) + "\n",
                               encoding="utf-8")
        print(report_line(r), flush=True)
        for s in r.get("survivors", []):
            print(f"   survivor {s['mutant'].rpartition('.')[2]} in {s['function']}")
        for e in r.get("stale_equivalents", []):
            print(f"   listed as equivalent but not a survivor now: {e['function']}: "
                  f"{e['original']!r} -> {e['mutant']!r}")
        if "log_tail" in r:
            print(r["log_tail"])
        bad |= bool(r["below_bar"])
    print(f"scores: {scores_path.relative_to(ROOT) if scores_path.is_relative_to(ROOT) else scores_path}")
    for path in scores:
        print("  " + report_line(scores[path]))
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
