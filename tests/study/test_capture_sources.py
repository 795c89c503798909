"""The operator's terminal and the image sources of a session with a person: prompts show their
keys, a closed input stops the session cleanly, an unreadable image is reported and asked for
again (up to ``[capture] max_retries``), messages name options that exist, and a writing killed
twice keeps both unfinished files."""

from __future__ import annotations

import io
import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from teachingbot_cli.errors import TBError
from teachingbot_cli.study.capture import WritingRequest
from teachingbot_cli.study.operator import ConsoleOperator, SessionAborted
from teachingbot_cli.study.sources import PromptedImages, WatchedFolder
from tests.conftest import assert_one_line_error

REQUEST = WritingRequest("P9-1", "一", "pretest", 1, "FC", False, "一/pretest/1")


def _console(monkeypatch, typed: str):
    from rich.console import Console

    monkeypatch.setattr("sys.stdin", io.StringIO(typed))
    out = io.StringIO()
    return ConsoleOperator(Console(file=out, width=120, force_terminal=False)), out


def test_the_prompt_shows_its_keys(monkeypatch):
    op, out = _console(monkeypatch, "s\ntired\n")
    action = op.before_writing(REQUEST, guided=False)
    assert (action.kind, action.reason) == ("skip", "tired")
    text = out.getvalue()
    assert "[Enter] go, [p]ause, [s]kip, [a]bort" in text, text


@pytest.mark.parametrize("ask", [
    lambda op: op.before_writing(REQUEST, guided=True),
    lambda op: op.image_for(REQUEST),
])
def test_closed_input_stops_the_session_with_a_clear_message(monkeypatch, ask):
    op, _ = _console(monkeypatch, "")
    with pytest.raises(SessionAborted) as e:
        ask(op)
    msg = str(e.value)
    assert "input" in msg and "closed" in msg and REQUEST.key in msg and "--resume" in msg, msg


def test_closed_input_in_a_session_is_one_line_and_keeps_the_session(tb, tmp_path,
                                                                     tiny_protocol_path):
    person = tmp_path / "P9-1.toml"
    person.write_text('id = "P9-1"\nlevel = 1\nkind = "human"\nslot = 0\n', encoding="utf-8")
    res = tb("session", "run", "--protocol", str(tiny_protocol_path), "--participant",
             str(person), "--out", str(tmp_path / "runs"), "--capture", "prompt", input="")
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert lines[0].startswith("next: writing") and "[Enter] go" in lines[0], res.stderr
    assert_one_line_error(type(res)(res.exit_code, res.stdout, lines[-1]), "input", "closed")
    assert len(lines) == 2 and res.exit_code == 4
    manifest = json.loads((tmp_path / "runs" / "tiny" / "P9-1" / "manifest.json").read_text())
    assert manifest["status"] == "aborted"


def _png(path: Path) -> Path:
    img = np.full((128, 128), 255, np.uint8)
    cv2.line(img, (20, 64), (108, 64), 0, 6)
    cv2.imwrite(str(path), img)
    return path


class _Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self) -> float:
        return self.t

    def sleep(self, dt: float) -> None:
        self.t += dt


def _folder_source(folder, capture, drops, told):
    """A watched folder into which ``drops`` (callables) put a file, one per poll."""
    clock = _Clock()
    pending = list(drops)

    def sleep(dt):
        clock.sleep(dt)
        if pending:
            pending.pop(0)()

    return WatchedFolder(folder, capture, lambda c: 1, clock=clock, sleep=sleep,
                         announce=told.append)


def test_an_unreadable_scan_is_reported_and_asked_for_again(tmp_path, quick_protocol):
    capture = quick_protocol.capture
    assert capture.max_retries == 2
    told: list[str] = []
    bad = tmp_path / "scan1.png"
    src = _folder_source(tmp_path, capture, [lambda: bad.write_bytes(b"\x89PNG\r\n\x1a\nbroken"),
                                             lambda: _png(tmp_path / "scan2.png")], told)
    got = src.write(REQUEST)
    assert got.notes["image_file"] == str(tmp_path / "scan2.png")
    assert any(str(bad) in m and "again" in m for m in told), told
    assert src.snapshot()["seen"] == ["scan1.png", "scan2.png"]


def _heic_header() -> bytes:
    """The first box of an iPhone photo (``ftyp``, major brand ``heic``), then some bytes."""
    ftyp = b"ftypheic" + b"\x00\x00\x00\x00" + b"mif1heic"
    return (8 + len(ftyp)).to_bytes(4, "big") + ftyp + bytes(64)


@pytest.mark.parametrize("name, content, words", [
    ("IMG_0001.HEIC", _heic_header(), ("HEIC", "JPEG")),  # an iPhone's photo
    ("scan0001.pdf", b"%PDF-1.4\n1 0 obj\n<<>>\nendobj\n", ("PDF", "PNG or JPEG")),  # a scanner's
])
def test_a_photo_or_scan_of_a_kind_not_read_here_is_reported_not_waited_past(
        tmp_path, quick_protocol, name, content, words):
    told: list[str] = []
    bad = tmp_path / name
    src = _folder_source(tmp_path, quick_protocol.capture,
                         [lambda: bad.write_bytes(content),
                          lambda: _png(tmp_path / "IMG_0001.png")], told)
    got = src.write(REQUEST)
    assert got.notes["image_file"] == str(tmp_path / "IMG_0001.png")
    said = [m for m in told if str(bad) in m]
    assert said and all(w in said[0] for w in (*words, "again")), told


def test_an_unreadable_image_put_in_again_under_its_name_is_read(tmp_path, quick_protocol):
    """Asked to put the image in again, the operator copies it once more under the same name
    (the first copy was cut short): the file, changed since, is read, not waited past."""
    told: list[str] = []
    scan = tmp_path / "scan1.png"
    src = _folder_source(tmp_path, quick_protocol.capture,
                         [lambda: scan.write_bytes(b"\x89PNG\r\n\x1a\nbroken"),
                          lambda: None, lambda: _png(scan)], told)
    got = src.write(REQUEST)
    assert got.notes["image_file"] == str(scan)
    assert sum(str(scan) in m and "again" in m for m in told) == 1, told
    assert src.snapshot() == {"seen": ["scan1.png"], "unreadable": {}}


def test_an_unreadable_image_left_as_it_was_is_not_read_again(tmp_path, quick_protocol):
    """... while the same unreadable file, untouched, is not counted twice, also after a
    resume (the session's manifest keeps what was unreadable)."""
    capture = quick_protocol.capture
    scan = tmp_path / "scan1.png"
    scan.write_bytes(b"\x89PNG\r\n\x1a\nbroken")
    told: list[str] = []
    src = _folder_source(tmp_path, capture, [lambda: None, lambda: None,
                                             lambda: _png(tmp_path / "scan2.png")], told)
    src._seen.discard("scan1.png")  # as if it had arrived after the start
    got = src.write(REQUEST)
    assert got.notes["image_file"] == str(tmp_path / "scan2.png")
    assert sum(str(scan) in m for m in told) == 1, told
    snap = src.snapshot()
    assert snap["unreadable"] == {"scan1.png": [scan.stat().st_size, scan.stat().st_mtime_ns]}
    resumed = _folder_source(tmp_path, capture, [], [])
    resumed.restore(json.loads(json.dumps(snap)))  # through the manifest
    assert resumed._new() == []


def test_a_macs_appledouble_companion_is_not_taken_for_a_scan(tmp_path, quick_protocol):
    """Copied from a Mac to a share or a stick, IMG_0001.png arrives with ._IMG_0001.png (its
    metadata, not an image): that one is not read, reported or counted as a retry."""
    told: list[str] = []
    companion = tmp_path / "._IMG_0001.png"
    src = _folder_source(tmp_path, quick_protocol.capture,
                         [lambda: companion.write_bytes(b"\x00\x05\x16\x07" + bytes(60)),
                          lambda: _png(tmp_path / "IMG_0001.png")], told)
    got = src.write(REQUEST)
    assert got.notes["image_file"] == str(tmp_path / "IMG_0001.png")
    assert not any("._IMG" in m for m in told), told
    assert src.snapshot()["seen"] == ["IMG_0001.png"]


def test_too_many_unreadable_scans_stop_with_their_names(tmp_path, quick_protocol):
    capture = quick_protocol.capture
    drops = [lambda i=i: (tmp_path / f"scan{i}.png").write_bytes(b"not an image")
             for i in range(capture.max_retries + 1)]
    src = _folder_source(tmp_path, capture, drops, [])
    with pytest.raises(TBError) as e:
        src.write(REQUEST)
    msg = str(e.value)
    assert "scan0.png" in msg and f"scan{capture.max_retries}.png" in msg and "max_retries" in msg


def test_a_missing_watched_folder_names_the_real_option(tmp_path, quick_protocol):
    with pytest.raises(TBError) as e:
        WatchedFolder(tmp_path / "nope", quick_protocol.capture, lambda c: 1)
    assert "--capture folder:" in str(e.value) and "--watch" not in str(e.value)


def test_an_unreadable_prompted_image_is_asked_for_again(tmp_path, quick_protocol):
    bad, good = tmp_path / "a.png", _png(tmp_path / "b.png")
    bad.write_bytes(b"\x89PNG\r\n\x1a\nbroken")
    told: list[str] = []

    class Operator:
        paths = [bad, good]

        def image_for(self, request):
            return self.paths.pop(0)

    src = PromptedImages(Operator(), quick_protocol.capture, lambda c: 1, announce=told.append)
    assert src.write(REQUEST).notes["image_file"] == str(good)
    assert any(str(bad) in m for m in told), told


def test_a_writing_killed_twice_keeps_both_unfinished_files(tmp_path, tiny_protocol_path,
                                                           participants_dir):
    from teachingbot_cli.study.operator import SessionAborted as Aborted
    from teachingbot_cli.study.runner import plan_jobs, run_session
    from tests.study.factories import PLAN_ONLY

    def start(resume):
        job = plan_jobs(tiny_protocol_path, [participants_dir / "P0-2.toml"], tmp_path,
                        resume=resume, robot="sim", capture=None, factory=PLAN_ONLY)[0]
        with pytest.raises(Aborted):
            run_session(job)

    start(False)
    folder = tmp_path / "tiny" / "P0-2"
    partial = folder / "001_一_pretest_1.mcap.partial"
    partial.write_bytes(b"first kill")
    start(True)
    partial.write_bytes(b"second kill")
    start(True)
    kept = sorted(p.read_bytes() for p in folder.glob("*.partial*"))
    assert kept == [b"first kill", b"second kill"], list(folder.iterdir())


@pytest.mark.parametrize("typed", [
    "{p}", "  {p}  ", "'{p}' ", '"{p}"', "{escaped} ", "file://{uri}", "file://{uri}\n",
])
def test_a_path_dropped_onto_the_terminal_is_read_as_the_file(tmp_path, typed):
    """Paths as file managers drop them: quoted, backslash-escaped (macOS), or a file:// URI."""
    from urllib.parse import quote

    from teachingbot_cli.study.operator import typed_path

    folder = tmp_path / "My scans (day 1)"
    folder.mkdir()
    image = _png(folder / "IMG 0001.png")
    escaped = str(image).replace(" ", "\\ ").replace("(", "\\(").replace(")", "\\)")
    text = typed.format(p=image, escaped=escaped, uri=quote(str(image)))
    assert typed_path(text) == image


def test_a_path_that_names_no_file_is_said_as_typed(tmp_path):
    from teachingbot_cli.study.operator import typed_path

    assert typed_path(f"  '{tmp_path}/missing.png' ") == tmp_path / "missing.png"
    assert typed_path("~/x-missing.png").is_absolute()
    assert typed_path("a 'b") == Path("a 'b")  # an unbalanced quote: as typed


def test_the_console_asks_until_a_dropped_path_names_a_file(monkeypatch, tmp_path):
    image = _png(tmp_path / "IMG 0001.png")
    escaped = str(image).replace(" ", "\\ ")
    op, out = _console(monkeypatch, f"{tmp_path}/nope.png\n{escaped} \n")
    assert op.image_for(REQUEST) == image
    assert "no such file" in out.getvalue() and "nope.png" in out.getvalue()
