"""Parameter sweeps: one study per variant of a protocol and population, replicated, analysed.

A sweep spec is a TOML file::

    [sweep]
    name = "planner"                 # letters, digits, - _ .
    protocol = "paper"               # a protocol name or file (relative to the spec)
    participants = "../participants" # a folder of participant files (default: participants/)
    replicates = 1                   # studies per variant
    seed = 7                         # derives the replicates' seeds
    alpha = 0.05                     # for the significance shares (power) of the summary

    [base]                           # overrides of every variant (optional)
    "characters.set" = ["二", "十"]

    [grid]                           # every combination of these values (optional) ...
    "gp.sigma_v" = [5e-6, 2e-3]

    [[variant]]                      # ... and/or a list of named variants (optional)
    name = "paper-literal-gp"
    "gp.floor" = "none"
    "gp.noise" = "white"

Keys are dotted paths: a protocol value (``gp.sigma_v``, ``study.methods``), a population value
(``population.all.learning.passive_share``, ``population.level0.hand.stiffness_n_m``), or a value
of every simulated participant's ``[learner]`` table (``learner.learning.relevance_sd_m``: all
levels at once). Each variant's files are validated like the files they override — the
protocol by its model, each participant with the population by the participant factory's check
— and a problem is one line naming the spec, the variant and the key. A key set in
``population.all`` that a level's table sets again is refused (it would change nothing there).

With both a grid and variants, each variant is crossed with every grid point.

**Replicates.** Replicate 0 is the study the files describe (the participants' own seeds and the
protocol's ``study.seed``). Replicate r ≥ 1 gives every participant the seed
``seeding.stream(seed, "replicate", r, id, own seed)`` and the protocol the study seed
``seeding.stream(seed, "replicate", r, "study", study.seed)``: new learners and a new
randomisation. The seeds do not depend on the variant, so variants are compared on the same
simulated people (common random numbers): a difference between variants is the parameters',
not the draw's.

**On disk** (``--out DIR``)::

    DIR/spec.toml                      the spec as run
    DIR/variants/<variant>/variant.json    its overrides and the swept keys' values
    DIR/variants/<variant>/r<k>/inputs/    protocol.toml, participants/*.toml, population.toml
    DIR/variants/<variant>/r<k>/<protocol>/<participant>/   the sessions
    DIR/variants/<variant>/r<k>/analysis/  `tb analyze --out` of that study (no figures)
    DIR/sweep.csv, summary.csv, figures/, report.html, sweep.json   (analysis.sweep_report)

**Resumable**: every finished session and analysis is kept; a run again does only what is
missing (an interrupted session is resumed). A variant whose inputs changed is refused, never
overwritten. **Deterministic**: the sessions are pure functions of their input files, so the
files are the same whichever executor ran them (local processes or Dask; the manifests' wall-clock
times aside), and everything in DIR outside ``variants/`` is computed from the analyses.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import os
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pydantic import Field

from teachingbot_cli import config
from teachingbot_cli.config import Section, atomic_write_text
from teachingbot_cli.errors import ConfigError, TBError
from teachingbot_cli.study.participants import population_for

SPEC_TABLES = ("sweep", "base", "grid", "variant")
POPULATION = "population"
LEARNER = "learner"
LEVEL_TABLES = ("level0", "level1", "level2")
VARIANTS_DIR = "variants"
INPUTS_DIR = "inputs"
ANALYSIS_DIR = "analysis"
NAME = r"^[A-Za-z0-9_.-]+$"


class SweepInfo(Section):
    name: str = Field(min_length=1, max_length=64, pattern=NAME)
    description: str = ""
    protocol: str = Field(min_length=1)
    participants: str | None = None
    replicates: int = Field(default=1, ge=1, le=10_000)
    seed: int = Field(ge=0, lt=2**63)
    alpha: float = Field(default=0.05, gt=0, lt=1)
    document: str | None = Field(default=None, description="a Markdown template to fill in")


@dataclass
class Variant:
    """One point of the sweep: its name, folder name and every override (base included)."""

    name: str
    overrides: dict[str, Any]
    swept: dict[str, Any] = field(default_factory=dict)  #: the swept keys' own overrides
    values: dict[str, Any] = field(default_factory=dict)  #: every swept key's effective value


@dataclass
class Sweep:
    """A parsed, validated spec."""

    path: Path
    info: SweepInfo
    base: dict[str, Any]
    variants: list[Variant]
    swept_keys: list[str]
    protocol_file: Path
    participants_dir: Path
    text: str


# ---------------------------------------------------------------------------------------------
# Dotted keys


def flatten(table: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """``{"gp": {"sigma_v": 1}}`` and ``{"gp.sigma_v": 1}`` both → ``{"gp.sigma_v": 1}``."""
    out: dict[str, Any] = {}
    for key, value in table.items():
        full = f"{prefix}{key}"
        if isinstance(value, Mapping):
            out.update(flatten(value, full + "."))
        else:
            out[full] = value
    return out


def set_dotted(data: dict[str, Any], key: str, value: Any, where: str) -> None:
    """Set ``data[a][b][c] = value`` for ``key = "a.b.c"``; every part but the last must be a
    table of the file (a new table is an unknown key, reported by validation)."""
    parts = key.split(".")
    if not all(parts):
        raise ConfigError(f"{where}: {key!r}: empty part in a dotted key")
    node = data
    for i, part in enumerate(parts[:-1]):
        nxt = node.get(part)
        if nxt is None:
            nxt = node[part] = {}
        elif not isinstance(nxt, dict):
            raise ConfigError(f"{where}: {key}: {'.'.join(parts[:i + 1])} is a value, not a "
                              "table")
        node = nxt
    node[parts[-1]] = value


def get_dotted(data: Mapping[str, Any], key: str) -> Any:
    node: Any = data
    for part in key.split("."):
        if not isinstance(node, Mapping) or part not in node:
            return None
        node = node[part]
    return node


def target(key: str) -> str:
    """``protocol``, ``population`` or ``learner``: which file a dotted key overrides."""
    head = key.split(".", 1)[0]
    return head if head in (POPULATION, LEARNER) else "protocol"


# ---------------------------------------------------------------------------------------------
# The spec


def load_sweep(path: str | os.PathLike[str]) -> Sweep:
    """Read and validate a sweep spec and every variant's files (one-line errors)."""
    path = Path(path)
    raw = config.read_toml(path)
    text = path.read_text(encoding="utf-8")
    unknown = sorted(set(raw) - set(SPEC_TABLES))
    if unknown:
        raise ConfigError(f"{path}: {unknown[0]}: unknown table (expected {', '.join(SPEC_TABLES)})")
    if "sweep" not in raw:
        raise ConfigError(f"{path}: sweep: missing (the [sweep] table names the protocol, "
                          "participants, replicates and seed)")
    info = config.validate(SweepInfo, raw["sweep"], f"{path} [sweep]")
    for name in ("base", "grid"):
        if name in raw and not isinstance(raw[name], dict):
            raise ConfigError(f"{path}: {name} must be a table")
    base = flatten(raw.get("base", {}))
    grid = flatten(raw.get("grid", {}))
    for key, values in grid.items():
        if not isinstance(values, list) or not values:
            raise ConfigError(f"{path}: grid.{key} = {values!r}: give a non-empty list of values")
    listed = raw.get("variant", [])
    if not isinstance(listed, list) or not all(isinstance(v, dict) for v in listed):
        raise ConfigError(f"{path}: variant: use one table per variant (double brackets)")
    named: list[tuple[str, dict[str, Any]]] = []
    for i, v in enumerate(listed):
        over = flatten(v)
        name = over.pop("name", None)
        if not isinstance(name, str) or not re.match(NAME, name) or len(name) > 64:
            raise ConfigError(f"{path}: variant {i + 1}: name = {name!r}: give each variant a "
                              "name of letters, digits, - _ . (at most 64)")
        named.append((name, over))
    if not named:
        named = [("base", {})] if not grid else [("", {})]
    points = [dict(zip(grid, combo, strict=True)) for combo in itertools.product(*grid.values())]
    variants = []
    for vname, over in named:
        for point in points:
            gname = _grid_name(point, list(grid))
            name = "-".join(x for x in (vname, gname) if x) or "base"
            swept = {**over, **point}
            variants.append(Variant(name, {**base, **swept}, swept))
    names = [v.name for v in variants]
    dup = next((n for n in names if names.count(n) > 1), None)
    if dup is not None:
        raise ConfigError(f"{path}: variant {dup!r} appears twice; names must be unique")
    swept_keys = list(dict.fromkeys(k for v in variants for k in v.swept))
    protocol_file = _protocol_file(info.protocol, path)
    if info.participants is None:
        from teachingbot_cli.paths import PARTICIPANTS_DIR

        participants_dir = PARTICIPANTS_DIR
    else:
        participants_dir = (path.parent / info.participants).resolve()
    sweep = Sweep(path, info, base, variants, swept_keys, protocol_file, participants_dir, text)
    for v in variants:
        v.values = {k: _effective(sweep, v, k) for k in swept_keys}
    return sweep


def _protocol_file(name: str, spec: Path) -> Path:
    from teachingbot_cli.paths import PROTOCOLS_DIR

    p = (spec.parent / name)
    if p.is_file():
        return p.resolve()
    if not Path(name).suffix and (PROTOCOLS_DIR / f"{name}.toml").is_file():
        return PROTOCOLS_DIR / f"{name}.toml"
    raise ConfigError(f"{spec} [sweep]: protocol = {name!r}: no such file (relative to the spec) "
                      "and no protocol of that name in protocols/")


def _fmt_value(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:g}"
    if isinstance(v, list):
        return "+".join(_fmt_value(x) for x in v)
    return str(v)


def _grid_name(point: dict[str, Any], keys: list[str]) -> str:
    """``sigma_v=0.002-passive_share=0.1``: each key by its last part (or more if ambiguous)."""
    short = {}
    for k in keys:
        parts = k.split(".")
        n = 1
        while n < len(parts) and sum(1 for o in keys if o.split(".")[-n:] == parts[-n:]) > 1:
            n += 1
        short[k] = ".".join(parts[-n:])
    text = "-".join(f"{short[k]}={_fmt_value(v)}" for k, v in point.items())
    return re.sub(r"[^A-Za-z0-9_.=+-]+", "_", text)[:64]


def _effective(sweep: Sweep, v: Variant, key: str) -> Any:
    """The value a variant runs with for a swept key (its override, else the files' value;
    None for a ``learner.*`` key it does not set: the population's per-level values)."""
    if key in v.overrides:
        return v.overrides[key]
    t = target(key)
    if t == "protocol":
        return get_dotted(config.read_toml(sweep.protocol_file), key)
    if t == POPULATION:
        return get_dotted(config.read_toml(population_for(sweep.participants_dir)),
                          key.split(".", 1)[1])
    return None


# ---------------------------------------------------------------------------------------------
# A variant's files


def derived_seed(seed: int, *parts: object) -> int:
    from teachingbot_cli.seeding import stream

    return int(stream(seed, *parts).integers(0, 2**63 - 1))


@dataclass
class ReplicateInputs:
    """The files of one replicate of one variant, as text (written under ``r<k>/inputs``)."""

    protocol: dict[str, Any]
    participants: dict[str, dict[str, Any]]  #: file name → table
    population: dict[str, Any]

    def texts(self) -> dict[str, str]:
        import tomli_w

        out = {"protocol.toml": tomli_w.dumps(self.protocol),
               "participants/population.toml": tomli_w.dumps(self.population)}
        for name, table in self.participants.items():
            out[f"participants/{name}"] = tomli_w.dumps(table)
        return out

    def digest(self) -> str:
        h = hashlib.sha256()
        for name, text in sorted(self.texts().items()):
            h.update(name.encode() + b"\0" + text.encode() + b"\0")
        return h.hexdigest()[:16]


def replicate_inputs(sweep: Sweep, v: Variant, r: int) -> ReplicateInputs:
    """Apply the variant's overrides (and replicate r's seeds) to the base files; validate."""
    from teachingbot_cli.study.participants import Participant, participant_files
    from teachingbot_cli.study.protocol import Protocol

    where = f"{sweep.path}: variant {v.name}"
    protocol = config.read_toml(sweep.protocol_file)
    population = config.read_toml(population_for(sweep.participants_dir))
    learner: dict[str, Any] = {}
    for key, value in v.overrides.items():
        t = target(key)
        if t == "protocol":
            set_dotted(protocol, key, value, where)
        elif t == POPULATION:
            rest = key.split(".", 1)[1] if "." in key else ""
            _check_population_key(population, rest, key, where)
            set_dotted(population, rest, value, where)
        else:
            rest = key.split(".", 1)[1] if "." in key else ""
            if not rest:
                raise ConfigError(f"{where}: {key}: name a learner value, e.g. "
                                  "learner.learning.passive_share")
            set_dotted(learner, rest, value, where)
    if r > 0:
        study = protocol.setdefault("study", {})
        study["seed"] = derived_seed(sweep.info.seed, "replicate", r, "study", study.get("seed"))
    config.validate(Protocol, protocol, where)
    participants: dict[str, dict[str, Any]] = {}
    files = participant_files(sweep.participants_dir)
    if not files:
        raise ConfigError(f"{sweep.participants_dir}: no participant files")
    for f in files:
        table = config.read_toml(f)
        p = config.validate(Participant, table, f)
        if p.kind != "simulated":
            raise ConfigError(f"{f}: participant {p.id} is a person; a sweep simulates its "
                              "participants")
        if r > 0:
            table["seed"] = derived_seed(sweep.info.seed, "replicate", r, p.id, p.seed)
        if learner:
            table["learner"] = config.merge(table.get("learner", {}), learner)
        config.validate(Participant, table, f"{where} ({f.name})")
        participants[f.name] = table
    return ReplicateInputs(protocol, participants, population)


def _check_population_key(population: dict[str, Any], rest: str, key: str, where: str) -> None:
    parts = rest.split(".")
    if len(parts) < 3 or parts[0] not in ("all", *LEVEL_TABLES):
        raise ConfigError(f"{where}: {key}: a population key is population.<all|level0|level1|"
                          "level2>.<table>.<value>, e.g. population.all.learning.passive_share")
    if parts[0] == "all":
        shadowed = [lv for lv in LEVEL_TABLES
                    if get_dotted(population.get(lv, {}), ".".join(parts[1:])) is not None]
        if shadowed:
            raise ConfigError(f"{where}: {key}: the population sets {'.'.join(parts[1:])} per "
                              f"level ({', '.join(shadowed)}), so the all table would change nothing "
                              f"there; use population.{shadowed[0]}.{'.'.join(parts[1:])} or "
                              f"learner.{'.'.join(parts[1:])} (every participant)")


def write_inputs(folder: Path, inputs: ReplicateInputs) -> None:
    """Write a replicate's files, or check that the ones there are the same."""
    texts = inputs.texts()
    stamp = folder / "inputs.json"
    digest = inputs.digest()
    if stamp.is_file():
        try:
            old = json.loads(stamp.read_text(encoding="utf-8")).get("digest")
        except (OSError, ValueError):
            old = None
        if old != digest:
            raise TBError(f"{folder} was run with other inputs (digest {old}, now {digest}): the "
                          "spec, protocol or participants changed; use another --out or delete "
                          "that folder")
        return
    for name, text in texts.items():
        atomic_write_text(folder / INPUTS_DIR / name, text)
    atomic_write_text(stamp, json.dumps({"digest": digest, "files": sorted(texts)}) + "\n")


# ---------------------------------------------------------------------------------------------
# Running


@dataclass
class ReplicateWork:
    variant: Variant
    replicate: int
    folder: Path  #: DIR/variants/<v>/r<k>
    jobs: list[Any]  #: sessions still to run
    sessions: int  #: sessions in this study
    writings: int  #: writings of this study (all sessions)


def variant_folder(out: Path, v: Variant) -> Path:
    return Path(out) / VARIANTS_DIR / v.name


def replicate_folder(out: Path, v: Variant, r: int) -> Path:
    return variant_folder(out, v) / f"r{r}"


def analysis_done(folder: Path) -> bool:
    return (folder / ANALYSIS_DIR / "results.json").is_file()


def check_inputs(folder: Path, check: Callable[[Path, Path], None] | None, where: str) -> None:
    """The participant factory's check of every participant file of a replicate's inputs."""
    if check is None:
        return
    people = Path(folder) / "participants"
    for p in sorted(people.glob("*.toml")):
        if p.name == "population.toml":
            continue
        try:
            check(p, people / "population.toml")
        except ConfigError as e:
            # name the generated files by what they are, not by where they were written
            text = str(e).replace(f"{people}{os.sep}population.toml", "population")
            text = text.replace(f"{people}{os.sep}", "participant ")
            raise ConfigError(f"{where}: {text.replace('[', '').replace(']', '')}") from None


def validate_sweep(sweep: Sweep, check: Callable[[Path, Path], None] | None = None,
                   factory: str = "") -> int:
    """Build and check every variant's files without running anything (``--dry-run``): each
    participant by ``check``, each study as the runner plans it (methods, stroke-count groups);
    returns how many studies the sweep holds."""
    import tempfile

    from teachingbot_cli.study.runner import plan_jobs

    n = 0
    with tempfile.TemporaryDirectory(prefix="tb-sweep-check-") as tmp:
        for v in sweep.variants:
            for r in range(sweep.info.replicates):
                inputs = replicate_inputs(sweep, v, r)
                folder = Path(tmp) / v.name / f"r{r}"
                for name, text in inputs.texts().items():
                    atomic_write_text(folder / name, text)
                where = f"{sweep.path}: variant {v.name}"
                check_inputs(folder, check, where)
                people = [p for p in sorted((folder / "participants").glob("*.toml"))
                          if p.name != "population.toml"]
                try:
                    plan_jobs(folder / "protocol.toml", people, folder / "out", resume=True,
                              robot="sim", capture=None, factory=factory)
                except TBError as e:
                    raise type(e)(f"{where}: {e}") from None
                n += 1
    return n


def prepare(sweep: Sweep, out: Path, *, factory: str,
            check: Callable[[Path, Path], None] | None = None) -> list[ReplicateWork]:
    """Validate every variant, write its inputs, and list the sessions still to run."""
    from teachingbot_cli.record.manifest import MANIFEST_NAME, load_manifest
    from teachingbot_cli.study.protocol import load_protocol
    from teachingbot_cli.study.runner import plan_jobs
    from teachingbot_cli.study.session import session_folder, writings_per_character

    out = Path(out)
    validate_sweep(sweep, check, factory)  # every problem of every variant before anything is written
    all_inputs = {(v.name, r): replicate_inputs(sweep, v, r)
                  for v in sweep.variants for r in range(sweep.info.replicates)}
    spec_copy = out / "spec.toml"
    out.mkdir(parents=True, exist_ok=True)
    if spec_copy.is_file() and spec_copy.read_text(encoding="utf-8") != sweep.text:
        # a changed spec may add variants or replicates; a changed variant is caught per folder
        atomic_write_text(out / "spec.previous.toml", spec_copy.read_text(encoding="utf-8"))
    atomic_write_text(spec_copy, sweep.text)
    work = []
    for v in sweep.variants:
        vf = variant_folder(out, v)
        atomic_write_text(vf / "variant.json", json.dumps(
            {"name": v.name, "overrides": v.overrides, "swept": v.swept, "values": v.values},
            ensure_ascii=False, indent=1, sort_keys=True) + "\n")
        for r in range(sweep.info.replicates):
            folder = replicate_folder(out, v, r)
            write_inputs(folder, all_inputs[(v.name, r)])
            inp = folder / INPUTS_DIR
            paths = sorted((inp / "participants").glob("*.toml"))
            paths = [p for p in paths if p.name != "population.toml"]
            protocol = load_protocol(inp / "protocol.toml")
            n_writings = len(protocol.characters.set) * writings_per_character(protocol)
            jobs = plan_jobs(inp / "protocol.toml", paths, folder, resume=True, robot="sim",
                             capture=None, factory=factory)
            todo = []
            for job in jobs:
                from teachingbot_cli.study.participants import load_participant

                sf = session_folder(folder, protocol, load_participant(job.participant_path,
                                                                       warn=False))
                if (sf / MANIFEST_NAME).is_file():
                    try:
                        if load_manifest(sf).status == "complete":
                            continue
                    except TBError:
                        pass  # a damaged manifest: the session's own resume reports it
                todo.append(job)
            work.append(ReplicateWork(v, r, folder, todo, len(jobs), len(jobs) * n_writings))
    return work


def analyse_replicate(folder: Path, protocol_name: str, jobs: int | None = 1) -> Path:
    """``tb analyze`` of one replicate's sessions (no figures) into ``r<k>/analysis``."""
    from teachingbot_cli.analysis.outputs import write_outputs
    from teachingbot_cli.analysis.results import analyse

    results = analyse([folder / protocol_name], jobs=jobs, holm=True)
    target = folder / ANALYSIS_DIR
    write_outputs(results, target, figures=False)
    return target


def run_sweep(sweep: Sweep, out: str | os.PathLike[str], *, factory: str,
              check: Callable[[Path, Path], None] | None = None, jobs: int = 1,
              scheduler: str | None = None,
              progress: Callable[[dict[str, Any]], None] | None = None,
              blocks: dict[str, str] | None = None) -> dict[str, Any]:
    """Run what is missing of the sweep, analyse each study as it completes, and write the
    sweep's tables, figures and report. ``progress`` receives the sessions' events (tagged with
    participant only) and ``{"kind": "sweep", ...}`` events of the whole sweep."""
    from teachingbot_cli.study.executors import iter_sessions
    from teachingbot_cli.study.protocol import load_protocol

    progress = progress or (lambda _e: None)
    out = Path(out)
    work = prepare(sweep, out, factory=factory, check=check)
    per_session = {id(w): w.writings // max(w.sessions, 1) for w in work}
    progress({"kind": "sweep", "variants": len(sweep.variants),
              "replicates": sweep.info.replicates, "studies": len(work),
              "sessions": sum(w.sessions for w in work),
              "sessions_to_run": sum(len(w.jobs) for w in work),
              "writings_to_run": sum(per_session[id(w)] * len(w.jobs) for w in work),
              "per_variant": {v.name: sum(w.sessions for w in work if w.variant is v)
                              for v in sweep.variants},
              "per_variant_done": {v.name: sum(w.sessions - len(w.jobs) for w in work
                                               if w.variant is v) for v in sweep.variants}})
    names = {id(w): load_protocol(w.folder / INPUTS_DIR / "protocol.toml").protocol.name
             for w in work}
    flat = [(w, job) for w in work for job in w.jobs]
    remaining = {id(w): len(w.jobs) for w in work}
    analysed = []

    def finish(w: ReplicateWork) -> None:
        if not analysis_done(w.folder) or w.jobs:
            analyse_replicate(w.folder, names[id(w)])
        analysed.append(w)
        progress({"kind": "study_done", "variant": w.variant.name, "replicate": w.replicate})

    for w in work:  # complete studies whose analysis is missing (or all of a resumed sweep)
        if remaining[id(w)] == 0:
            finish(w)
    by_index = [w for w, _ in flat]
    for i, _result in iter_sessions([j for _, j in flat], jobs=jobs, scheduler=scheduler,
                                    progress=progress):
        w = by_index[i]
        remaining[id(w)] -= 1
        progress({"kind": "session_done", "variant": w.variant.name, "replicate": w.replicate,
                  "participant": Path(flat[i][1].participant_path).stem})
        if remaining[id(w)] == 0:
            finish(w)
    from teachingbot_cli.analysis.sweep_report import write_sweep_outputs

    return write_sweep_outputs(sweep, out, blocks)


# ---------------------------------------------------------------------------------------------
# Reading a sweep's results


def read_tests(folder: str | os.PathLike[str]):
    """The per-replicate paired tests of a sweep output folder (``sweep.csv``'s contrasts)."""
    import pandas as pd

    from teachingbot_cli.errors import DataError

    path = Path(folder) / "sweep.csv"
    if Path(folder).is_file():
        path = Path(folder)
    if not path.is_file():
        raise DataError(f"{path}: not found (give the --out folder of a finished `tb sweep`)")
    try:
        df = pd.read_csv(path)
    except Exception as e:  # pandas' parser errors have many types
        raise DataError(f"{path}: not a sweep table ({e})") from None
    need = {"kind", "variant", "replicate", "metric", "a", "b", "n", "p", "p_holm", "d_z"}
    missing = sorted(need - set(df.columns))
    if missing:
        raise DataError(f"{path}: not a sweep table (no column {missing[0]})")
    return df[df["kind"] == "contrast"].reset_index(drop=True)
