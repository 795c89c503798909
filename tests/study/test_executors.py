"""The Dask executor outside a sweep: `tb session run --scheduler`, its errors, and the SLURM
example of docs/sweeps.md, whose batch script is run here by bash (the one step a cluster adds is
sbatch) against the example's own scheduler."""

from __future__ import annotations

import hashlib
import importlib.util
import json
import subprocess
from pathlib import Path

import pytest

from tests.conftest import assert_one_line_error

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("value,needle", [
    ("local:0", "local:N needs a worker count"),
    ("local:two", "local:N needs a worker count"),
    ("somewhere", "give a Dask scheduler address"),
])
def test_a_bad_scheduler_is_one_line(tb, tmp_path, participants_dir, tiny_protocol_path, value,
                                     needle):
    res = tb("session", "run", "--protocol", str(tiny_protocol_path), "--participant",
             str(participants_dir / "P0-1.toml"), "--out", str(tmp_path), "--scheduler", value)
    assert_one_line_error(res, needle)


def test_an_unreachable_scheduler_is_one_line(tb, tmp_path, participants_dir,
                                              tiny_protocol_path, monkeypatch):
    pytest.importorskip("distributed", reason="needs the [cluster] extra (in [dev])")
    from teachingbot_cli.study import executors

    monkeypatch.setattr(executors, "CONNECT_TIMEOUT", "3s")  # Dask retries a refused port
    res = tb("session", "run", "--protocol", str(tiny_protocol_path), "--participant",
             str(participants_dir / "P0-1.toml"), "--out", str(tmp_path), "--scheduler",
             "tcp://127.0.0.1:9")
    assert_one_line_error(res, "cannot reach the Dask scheduler")


def test_a_person_is_not_sent_to_a_cluster(tb, tmp_path, tiny_protocol_path):
    pytest.importorskip("distributed", reason="needs the [cluster] extra (in [dev])")
    person = tmp_path / "people" / "H1-1.toml"
    person.parent.mkdir()
    person.write_text('id = "H1-1"\nlevel = 1\nkind = "human"\nslot = 0\n', encoding="utf-8")
    res = tb("session", "run", "--protocol", str(tiny_protocol_path), "--participant",
             str(person), "--capture", "prompt", "--out", str(tmp_path / "o"),
             "--scheduler", "local:1")
    assert_one_line_error(res, "simulated participants only")


def _slurm_example():
    spec = importlib.util.spec_from_file_location("slurm_sweep",
                                                  ROOT / "docs/examples/slurm_sweep.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_the_slurm_example_runs_a_session_on_the_worker_its_batch_script_starts(
        tb, tmp_path, participants_dir, tiny_protocol_path, monkeypatch):
    pytest.importorskip("dask_jobqueue", reason="needs dask-jobqueue (in [dev])")
    import os

    mod = _slurm_example()
    args = mod.argparse.Namespace(queue="work", account="lab", memory="2GB",
                                  walltime="00:30:00", venv=str(ROOT / ".venv"),
                                  data=os.environ.get("TB_CHARACTER_DATA") or str(
                                      ROOT / ".cache" / "hanzi-writer-data-2.0.1.tgz"),
                                  dashboard=None)
    cluster = mod.make_cluster(args)
    worker = None
    try:
        script = cluster.job_script()
        assert "#SBATCH -p work" in script and "--nthreads 1" in script
        assert "OMP_NUM_THREADS=1" in script and "TB_CHARACTER_DATA=" in script
        worker = subprocess.Popen(["bash", "-c", script], stdout=subprocess.DEVNULL,
                                  stderr=subprocess.DEVNULL, start_new_session=True)
        res = tb("session", "run", "--protocol", str(tiny_protocol_path), "--participant",
                 str(participants_dir / "P2-1.toml"), "--out", str(tmp_path / "dask"),
                 "--scheduler", cluster.scheduler_address, "--json")
        assert res.exit_code == 0, res.stderr
        (session,) = json.loads(res.stdout)["sessions"]
        assert session["status"] == "complete"
    finally:
        if worker is not None:
            import signal

            os.killpg(worker.pid, signal.SIGTERM)
            worker.wait(timeout=30)
        cluster.close()
    res = tb("session", "run", "--protocol", str(tiny_protocol_path), "--participant",
             str(participants_dir / "P2-1.toml"), "--out", str(tmp_path / "local"))
    assert res.exit_code == 0, res.stderr

    def digests(out: str) -> dict[str, str]:
        folder = tmp_path / out / "tiny" / "P2-1"
        return {f.name: hashlib.sha256(f.read_bytes()).hexdigest()
                for f in folder.glob("*.mcap")}

    assert digests("dask") == digests("local") and len(digests("local")) == 18
