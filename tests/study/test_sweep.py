"""`tb sweep`: one tiny two-variant sweep run with local processes, on a local Dask cluster of two
worker processes (one of them killed mid-session), and again (resumed): the same files."""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import signal
from pathlib import Path

import pytest

from teachingbot_cli.simulation import FACTORY, check_participant
from teachingbot_cli.study.sweep import load_sweep, run_sweep
from tests.conftest import assert_one_line_error

pytest.importorskip("distributed", reason="the Dask tests need the [cluster] extra (in [dev])")

ROOT = Path(__file__).resolve().parents[2]

SPEC = """[sweep]
name = "tiny-sweep"
protocol = "{protocol}"
participants = "people"
replicates = 1
seed = 11
document = "page.md.in"

[base]
"study.methods" = ["TeachingBot", "FC"]
"characters.set" = ["一", "丨"]

[grid]
"gp.sigma_v" = [5e-6, 2e-3]
"""

TEMPLATE = """# tiny
| method | M1 | M2 | force | cells |
{{ table3 sigma_v=5e-06 }}

TeachingBot M1 at 2 mm: {{ value sigma_v=0.002 TeachingBot m1 mean .3f }};
TeachingBot − FC p = {{ value sigma_v=5e-06 TeachingBot-FC m1 p }}.
{{ block note }}
"""

MANIFEST_CLOCK = ("created", "updated", "recorded_at", "time")
"""Wall-clock fields of a session manifest: when the writing was made, not what it holds."""


def make_spec(folder: Path, protocol: Path) -> Path:
    people = folder / "people"
    people.mkdir(parents=True)
    for pid in ("P0-1", "P2-1"):
        shutil.copy(ROOT / "participants" / f"{pid}.toml", people)
    (folder / "page.md.in").write_text(TEMPLATE, encoding="utf-8")
    spec = folder / "spec.toml"
    spec.write_text(SPEC.format(protocol=protocol.as_posix()), encoding="utf-8")
    return spec


@pytest.fixture(scope="module")
def sweeps(tmp_path_factory, tiny_protocol_path):
    base = tmp_path_factory.mktemp("sweep")
    spec = make_spec(base, tiny_protocol_path)
    sweep = load_sweep(spec)
    blocks = {"note": "computed elsewhere"}
    local_events: list[dict] = []
    run_sweep(sweep, base / "local", factory=FACTORY, check=check_participant, jobs=2,
              progress=local_events.append, blocks=blocks)
    dask_events: list[dict] = []
    killed: list[int] = []

    def kill_first_worker(event: dict) -> None:
        dask_events.append(event)
        if event.get("kind") == "writing" and event.get("worker_pid") and not killed:
            killed.append(event["worker_pid"])
            os.kill(event["worker_pid"], signal.SIGKILL)  # a worker dies mid-session

    run_sweep(sweep, base / "dask", factory=FACTORY, check=check_participant,
              scheduler="local:2", progress=kill_first_worker, blocks=blocks)
    snapshot = tree(base / "local")
    again: list[dict] = []
    run_sweep(sweep, base / "local", factory=FACTORY, check=check_participant, jobs=2,
              progress=again.append, blocks=blocks)
    return {"base": base, "spec": spec, "sweep": sweep, "local_events": local_events,
            "dask_events": dask_events, "killed": killed, "snapshot": snapshot,
            "again": again}


def tree(folder: Path) -> dict[str, str]:
    """Every file under ``folder``: its SHA-256, or for session manifests the digest of the
    manifest without its wall-clock fields; a session lock only by its name (it records the
    runner — pid, host, start time — not the session)."""
    out = {}
    for f in sorted(folder.rglob("*")):
        if not f.is_file():
            continue
        rel = f.relative_to(folder).as_posix()
        if f.name == "session.lock":
            out[rel] = "lock"
        elif f.name == "manifest.json":
            out[rel] = hashlib.sha256(json.dumps(_no_clock(json.loads(f.read_text("utf-8"))),
                                                 sort_keys=True).encode()).hexdigest()
        else:
            out[rel] = hashlib.sha256(f.read_bytes()).hexdigest()
    return out


def _no_clock(v):
    if isinstance(v, dict):
        return {k: _no_clock(x) for k, x in v.items() if k not in MANIFEST_CLOCK}
    if isinstance(v, list):
        return [_no_clock(x) for x in v]
    return v


def test_local_processes_and_dask_give_the_same_files(sweeps):
    local, dask = tree(sweeps["base"] / "local"), tree(sweeps["base"] / "dask")
    assert set(local) == set(dask)
    assert [k for k in local if local[k] != dask[k]] == []
    assert sum(k.endswith(".mcap") for k in local) == 2 * 2 * 2 * 6  # variants × people × ...
    for name in ("sweep.csv", "summary.csv", "report.html", "sweep.json", "page.md",
                 "figures/m1_vs_gp.sigma_v.png", "figures/m2_by_variant.png"):
        assert name in local, name


def test_a_killed_worker_loses_only_its_session_which_is_run_again(sweeps):
    assert sweeps["killed"], "no worker was killed: the test did not test recovery"
    starts: dict[str, set] = {}
    for e in sweeps["dask_events"]:
        if e.get("kind") == "start":
            starts.setdefault(e["participant"], set()).add(e["worker_pid"])
    rerun = [p for p, pids in starts.items() if sweeps["killed"][0] in pids]
    assert rerun, starts
    assert any(len(starts[p]) > 1 for p in rerun)  # started on the killed worker, then again
    done = [e for e in sweeps["dask_events"] if e.get("kind") == "session_done"]
    assert len(done) == 4


def test_a_second_run_resumes_and_changes_nothing(sweeps):
    (first,) = [e for e in sweeps["again"] if e["kind"] == "sweep"]
    assert first["sessions_to_run"] == 0 and first["sessions"] == 4
    assert tree(sweeps["base"] / "local") == sweeps["snapshot"]


def test_progress_covers_the_whole_sweep(sweeps):
    (head,) = [e for e in sweeps["local_events"] if e["kind"] == "sweep"]
    assert head["variants"] == 2 and head["sessions_to_run"] == 4
    writings = sum(1 for e in sweeps["local_events"] if e["kind"] == "writing")
    assert writings == head["writings_to_run"] == 4 * 2 * 6
    assert sum(1 for e in sweeps["local_events"] if e["kind"] == "study_done") == 2


def test_the_tidy_table_holds_every_variant_method_and_contrast(sweeps):
    import pandas as pd

    out = sweeps["base"] / "local"
    df = pd.read_csv(out / "sweep.csv")
    methods = df[df["kind"] == "method"]
    assert set(methods["variant"]) == {"sigma_v=5e-06", "sigma_v=0.002"}
    assert set(methods["term"]) == {"TeachingBot", "FC"}
    assert set(df["value:gp.sigma_v"]) == {5e-6, 2e-3}
    results = json.loads((out / "variants/sigma_v=0.002/r0/analysis/results.json").read_text(
        encoding="utf-8"))
    row = methods[(methods["variant"] == "sigma_v=0.002") & (methods["term"] == "TeachingBot")
                  & (methods["metric"] == "m1")].iloc[0]
    t3 = next(r for r in results["table3"] if r["method"] == "TeachingBot")["m1"]
    assert row["mean"] == pytest.approx(t3["mean"]) and row["n"] == t3["n"]
    contrast = df[(df["kind"] == "contrast") & (df["metric"] == "m1")
                  & (df["variant"] == "sigma_v=0.002")].iloc[0]
    test = next(t for t in results["tests"]["results"] if t["metric"] == "m1")
    assert contrast["term"] == "TeachingBot − FC"
    assert (contrast["a"], contrast["b"]) == (test["a"], test["b"])
    assert contrast["p"] == pytest.approx(test["p"]) and contrast["d_z"] == pytest.approx(
        test["d_z"])
    page = (out / "page.md").read_text(encoding="utf-8")
    assert f"{t3['mean']:.3f}" in page and "computed elsewhere" in page
    assert "{{" not in page


def test_replicate_zero_keeps_the_files_seeds_and_variants_share_the_people(sweeps):
    out = sweeps["base"] / "local" / "variants"
    import tomllib

    for variant in ("sigma_v=5e-06", "sigma_v=0.002"):
        p = tomllib.loads((out / variant / "r0/inputs/participants/P0-1.toml").read_text("utf-8"))
        assert p["seed"] == 1001
        proto = tomllib.loads((out / variant / "r0/inputs/protocol.toml").read_text("utf-8"))
        assert proto["gp"]["sigma_v"] == float(variant.split("=")[1])
        assert proto["study"]["methods"] == ["TeachingBot", "FC"]


def test_plan_power_reads_a_sweep(tb, sweeps):
    res = tb("plan", "power", "--sweep", str(sweeps["base"] / "local"), "--json")
    assert res.exit_code == 0, res.stderr
    sim = json.loads(res.stdout)["simulated"]["results"]
    assert {s["variant"] for s in sim} == {"sigma_v=5e-06", "sigma_v=0.002"}
    assert all(s["replicates"] == 1 and s["interval"] == "clopper-pearson" for s in sim)


def test_changed_inputs_in_an_existing_output_are_refused(tb, sweeps, tmp_path):
    spec = sweeps["spec"]
    changed = tmp_path / "spec.toml"
    text = spec.read_text(encoding="utf-8").replace("seed = 11", "seed = 11\n")
    text = text.replace('"characters.set" = ["一", "丨"]', '"characters.set" = ["一", "乙"]')
    changed.write_text(text, encoding="utf-8")
    shutil.copytree(spec.parent / "people", tmp_path / "people")
    shutil.copy(spec.parent / "page.md.in", tmp_path)
    assert_one_line_error(tb("sweep", str(changed), "--out", str(sweeps["base"] / "local")),
                          "was run with other inputs")


@pytest.mark.parametrize("line,needle", [
    ('"gp.sigma_vv" = 1', "gp.sigma_vv: unknown key"),
    ('"gp.sigma_v" = -1', "gp.sigma_v = -1"),
    ('"population.all.learning.passive_share" = 2.0', "learning.passive_share = 2.0"),
    ('"population.all.learning.relevance_sd_m" = 0.01', "per level"),
    ('"population.level9.hand.damping_ns_m" = 1.0', "population.<all|level0"),
    ('"learner.hand.stiffness_n_m" = "stiff"', "hand.stiffness_n_m"),
    ('"study.methods" = ["XYZ"]', "unknown method"),
])
def test_bad_overrides_are_one_line_errors_naming_spec_variant_and_key(tb, tmp_path, line,
                                                                      needle, tiny_protocol_path):
    spec = tmp_path / "bad.toml"
    spec.write_text(f'[sweep]\nname = "bad"\nprotocol = "{tiny_protocol_path.as_posix()}"\n'
                    f'seed = 1\n\n[[variant]]\nname = "v1"\n{line}\n', encoding="utf-8")
    res = tb("sweep", str(spec), "--out", str(tmp_path / "out"), "--dry-run")
    assert_one_line_error(res, "bad.toml", "variant v1", needle)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("text,needle", [
    ('[sweep]\nname = "x"\nprotocol = "nope.toml"\nseed = 1\n', "no such file"),
    ('[sweep]\nname = "x"\nprotocol = "paper"\n', "seed: missing"),
    ('[sweep]\nname = "x"\nprotocol = "paper"\nseed = 1\n[grid]\n"gp.sigma_v" = 1\n',
     "non-empty list"),
    ('[sweep]\nname = "x"\nprotocol = "paper"\nseed = 1\n[grids]\n', "unknown table"),
    ('[sweep]\nname = "x"\nprotocol = "paper"\nseed = 1\n[[variant]]\n"gp.sigma_v" = 1.0\n',
     "give each variant a name"),
])
def test_bad_specs_are_one_line_errors(tb, tmp_path, text, needle):
    spec = tmp_path / "spec.toml"
    spec.write_text(text, encoding="utf-8")
    assert_one_line_error(tb("sweep", str(spec), "--out", str(tmp_path / "o"), "--dry-run"),
                          needle)


def test_the_consistency_spec_is_valid(tb):
    res = tb("sweep", str(ROOT / "protocols/sweeps/consistency.toml"), "--out", "unused",
             "--dry-run", "--json")
    assert res.exit_code == 0, res.stderr
    names = [v["variant"] for v in json.loads(res.stdout)["variants"]]
    assert names[0] == "baseline" and len(names) == len(set(names)) >= 5


def test_the_consistency_template_fills_from_its_sweep():
    """Every tag of docs/consistency.md.in names a variant, term and field the
    consistency sweep produces (checked on a summary of that shape, without running it)."""
    import itertools

    from teachingbot_cli.analysis.sweep_report import render_document

    sweep = load_sweep(ROOT / "protocols/sweeps/consistency.toml")
    summary = []
    for i, v in enumerate(sweep.variants):
        methods = v.overrides.get("study.methods", ["TeachingBot", "FC", "RGW"])
        guided = [m for m in methods if m != "FC"]
        for metric in ("m1", "m2", "force"):
            have = guided if metric == "force" else methods
            for m in have:
                summary.append({"variant": v.name, "kind": "method", "term": m, "a": m, "b": "",
                                "metric": metric, "n": 75.0, "mean": 10.0 + i, "sd": 2.0,
                                "ci_low": 9.0, "ci_high": 11.0, "p": float("nan"),
                                "p_holm": float("nan"), "d_z": float("nan")})
            for a, b in itertools.combinations(have, 2):
                summary.append({"variant": v.name, "kind": "contrast", "term": f"{a} − {b}",
                                "a": a, "b": b, "metric": metric, "n": 15.0, "mean": 1.5,
                                "sd": 3.0, "ci_low": 0.1, "ci_high": 2.9, "p": 0.0004,
                                "p_holm": 0.001, "d_z": 0.5})
    blocks = {"steady": "| 0 | 3 mm | 1 | 1 | 1 | 1 |", "steady_gain": "1.1",
              "steady_gain_passive_0.1": "2.4"}
    text = (ROOT / "docs/consistency.md.in").read_text(encoding="utf-8")
    page = render_document(text, sweep, summary, blocks, where="consistency.md.in")
    assert "{{" not in page and "< 0.001" in page and "+1.5" in page
