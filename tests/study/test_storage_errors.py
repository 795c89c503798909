"""The file system says no (read-only, permission, disk full, file too large): one line naming
the path and what to do, and nothing recorded before is lost.

The faults are injected at the operating-system boundary (``os.mkdir``, the recorder's ``open``,
a file whose ``write`` fails as a full disk's does, with no file name), so every layer above
handles the error exactly as it would a real one.
"""

from __future__ import annotations

import errno
import json
import os

import pytest

from teachingbot_cli.record import writer as writer_mod
from tests.conftest import assert_one_line_error, fail_mkdir_under


def _run(tb, protocol, out, participant, *extra):
    return tb("session", "run", "--protocol", str(protocol), "--participant", str(participant),
              "--out", str(out), *extra)


class _FailingFile:
    """A file that raises ``OSError(code)`` (no file name, as a real failed write) once more
    than ``budget`` bytes were written to it."""

    def __init__(self, f, code: int, budget: int):
        self._f, self._code, self._left = f, code, budget

    def write(self, data):
        self._left -= len(data)
        if self._left < 0:
            raise OSError(self._code, os.strerror(self._code))
        return self._f.write(data)

    def __getattr__(self, name):
        return getattr(self._f, name)


def _fail_writing(monkeypatch, code: int, from_file: int, budget: int = 0):
    """The ``from_file``-th recording (1-based) and later ones fail after ``budget`` bytes."""
    opened = []

    def fake_open(path, mode="r", *args, **kwargs):
        f = open(path, mode, *args, **kwargs)  # noqa: SIM115 - handed to the recorder
        opened.append(path)
        return _FailingFile(f, code, budget) if len(opened) >= from_file else f

    monkeypatch.setattr(writer_mod, "open", fake_open, raising=False)
    return opened


def test_read_only_output_folder(tb, tmp_path, tiny_protocol_path, participants_dir, monkeypatch):
    out = tmp_path / "ro"
    fail_mkdir_under(monkeypatch, out, errno.EROFS)
    res = _run(tb, tiny_protocol_path, out, participants_dir / "P0-1.toml")
    assert_one_line_error(res, str(out), "read-only", "writable")
    assert res.exit_code == 5


def test_permission_denied_names_the_file(tb, tmp_path, tiny_protocol_path, participants_dir,
                                          monkeypatch):
    def fake_open(path, *args, **kwargs):
        raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), str(path))

    monkeypatch.setattr(writer_mod, "open", fake_open, raising=False)
    res = _run(tb, tiny_protocol_path, tmp_path, participants_dir / "P0-1.toml")
    assert_one_line_error(res, "001_", ".mcap.partial", "permission denied")


@pytest.mark.parametrize("code, words, at", [(errno.ENOSPC, "no space left", 4),
                                             (errno.EFBIG, "too large", 3)])
def test_a_full_disk_or_file_limit_mid_session_loses_nothing(tb, tmp_path, tiny_protocol_path,
                                                             participants_dir, monkeypatch,
                                                             code, words, at):
    from teachingbot_cli.record.manifest import check_files, load_manifest

    participant = participants_dir / "P0-1.toml"
    opened = _fail_writing(monkeypatch, code, from_file=at, budget=20_000)
    res = _run(tb, tiny_protocol_path, tmp_path, participant)
    failed = opened[at - 1]
    assert_one_line_error(res, str(failed), words, "--resume", f"{at - 1} writing(s)")
    folder = tmp_path / "tiny" / "P0-1"
    manifest = load_manifest(folder)
    assert len(manifest.writings) == at - 1
    assert check_files(folder, manifest) == []
    assert os.path.exists(failed)  # the unfinished recording is kept for inspection
    if code == errno.ENOSPC:  # space freed: the session continues where it stopped
        monkeypatch.undo()
        res = _run(tb, tiny_protocol_path, tmp_path, participant, "--resume")
        assert res.exit_code == 0, res.stderr
        doc = json.loads((folder / "manifest.json").read_text(encoding="utf-8"))
        assert doc["status"] == "complete"


def test_the_session_files_share_one_mode(tmp_path, tiny_protocol_path, participants_dir):
    """The manifest is as readable as the recordings: a colleague who can read the data can
    analyse it (a private temporary file must not become the manifest's mode)."""
    import stat

    from teachingbot_cli.study.operator import SessionAborted
    from teachingbot_cli.study.runner import plan_jobs, run_session
    from tests.study.factories import ONE_WRITING

    old = os.umask(0o027)
    try:
        job = plan_jobs(tiny_protocol_path, [participants_dir / "P0-1.toml"], tmp_path,
                        resume=False, robot="sim", capture=None, factory=ONE_WRITING)[0]
        with pytest.raises(SessionAborted):
            run_session(job)
    finally:
        os.umask(old)
    folder = tmp_path / "tiny" / "P0-1"
    modes = {p.name: stat.S_IMODE(p.stat().st_mode) for p in folder.iterdir()}
    assert {"manifest.json", "protocol.json", "session.lock"} <= set(modes)
    assert any(n.endswith(".mcap") for n in modes)
    assert set(modes.values()) == {0o640}, modes
