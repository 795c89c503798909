"""Capture with a person: a camera (a fake VideoCapture: no camera here) and a watched folder that
matches images to writings by the practice sheet's label."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from teachingbot_cli.characters import sheet
from teachingbot_cli.errors import TBError
from teachingbot_cli.study.capture import WritingRequest
from teachingbot_cli.study.sources import CameraSource, LabelMatcher, WatchedFolder

BOX_MM = 200.0


def _sheet_photo(participant: str, key: str) -> np.ndarray:
    """A printed sheet with a stroke on it, as a camera frame (BGR uint8)."""
    page = sheet.SheetPage(sheet.sheet_layout("a4", BOX_MM),
                           (sheet.SheetLabel(participant, key, BOX_MM, 0),))
    img = sheet.render_page(page, 3.2)
    ox, oy = page.layout.origins[0]
    cv2.line(img, (int((ox + 40) * 3.2), int((oy + 100) * 3.2)),
             (int((ox + 160) * 3.2), int((oy + 100) * 3.2)), (30, 30, 30), 9, cv2.LINE_AA)
    frame = np.full((1100, 900, 3), 70, np.uint8)  # the page on a dark desk
    frame[80:80 + img.shape[0], 100:100 + img.shape[1]] = img
    return frame


@pytest.fixture(scope="module")
def frames():
    return {
        "right": _sheet_photo("P1-1", "十/pretest/1"),
        "other writing": _sheet_photo("P1-1", "十/pretest/2"),
        "other person": _sheet_photo("P2-2", "十/pretest/1"),
        "blurred": cv2.GaussianBlur(_sheet_photo("P1-1", "十/pretest/1"), (0, 0), 9),
        "no sheet": np.full((720, 1280, 3), 90, np.uint8),
    }


def _request(key: str) -> WritingRequest:
    char, phase, trial = key.split("/")[:3]
    return WritingRequest("P1-1", char, phase, int(trial), "FC", False, key)


class FakeCamera:
    """cv2.VideoCapture's interface: isOpened, read, release; frames from a list."""

    def __init__(self, frames, opened=True):
        self.frames = list(frames)
        self.opened = opened
        self.reads = 0
        self.released = False

    def isOpened(self):  # noqa: N802 - OpenCV's name
        return self.opened

    def read(self):
        self.reads += 1
        if not self.frames:
            return False, None
        return True, self.frames[0]

    def advance(self):
        self.frames.pop(0)

    def release(self):
        self.released = True


def _camera(quick_protocol, cam, answers=None, **kw):
    said, prompts = [], []
    script = list(answers or [])

    def confirm(msg):
        prompts.append(msg)
        ok = script.pop(0) if script else True
        if len(prompts) > 1:
            cam.advance()  # the operator fixed what was wrong before confirming again
        return ok

    src = CameraSource(0, quick_protocol.capture, lambda c: 2, confirm, BOX_MM, "P1-1",
                       video=lambda n: cam, announce=said.append, **kw)
    return src, said, prompts


def test_the_camera_retakes_until_the_right_sheet_is_in_view_and_sharp(quick_protocol, frames):
    cam = FakeCamera([frames["no sheet"], frames["blurred"], frames["other writing"],
                      frames["other person"], frames["right"]])
    src, said, prompts = _camera(quick_protocol, cam)
    got = src.write(_request("十/pretest/1"))
    assert got.notes["attempts"] == 5 and got.notes["label"].endswith("十/pretest/1|200|0")
    assert got.image is frames["right"] and got.duration_s >= 2 * quick_protocol.capture.duration_per_stroke_s
    assert "sheet" in said[0] and "blurred" in said[1]
    assert "十/pretest/2" in said[2] and "P2-2" in said[3]
    assert prompts[1].endswith("confirm to retake")
    # the warm-up frames are dropped: each picture reads 1 + camera_warmup_frames frames
    assert cam.reads == 5 * (1 + quick_protocol.capture.camera_warmup_frames)
    src.close()
    assert cam.released


def test_a_retry_is_taken_from_a_fresh_copy_of_the_same_sheet(quick_protocol, frames):
    src, _, _ = _camera(quick_protocol, FakeCamera([frames["right"]]))
    assert src.write(_request("十/pretest/1/retry1")).notes["attempts"] == 1


def test_the_camera_gives_up_with_one_line_and_the_operator_may_cancel(quick_protocol, frames):
    src, _, _ = _camera(quick_protocol, FakeCamera([frames["no sheet"]] * 10))
    with pytest.raises(TBError) as e:
        src.write(_request("十/pretest/1"))
    assert "after 5 tries" in str(e.value) and "\n" not in str(e.value)
    src, _, _ = _camera(quick_protocol, FakeCamera([frames["right"]]), answers=[False])
    with pytest.raises(TBError, match="cancelled"):
        src.write(_request("十/pretest/1"))
    src, _, _ = _camera(quick_protocol, FakeCamera([], opened=False))
    with pytest.raises(TBError, match="cannot be opened"):
        src.write(_request("十/pretest/1"))


def _drop(folder, name, image):
    ok, buf = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, 85])
    (folder / name).write_bytes(buf.tobytes())


def test_the_watched_folder_matches_by_label_not_arrival_order(tmp_path, quick_protocol, frames):
    _drop(tmp_path, "a.jpg", frames["other writing"])  # arrives first, for a later request
    _drop(tmp_path, "b.jpg", frames["other person"])
    _drop(tmp_path, "c.jpg", frames["right"])
    said = []
    src = WatchedFolder(tmp_path, quick_protocol.capture, lambda c: 2, sleep=lambda s: None,
                        announce=said.append, matcher=LabelMatcher("P1-1", BOX_MM))
    src._seen.clear()  # the three are new to this session
    got = src.write(_request("十/pretest/1"))
    assert got.notes["image_file"].endswith("c.jpg") and got.notes["matched_by"] == "label"
    assert any("b.jpg: refused" in m and "P2-2" in m for m in said)
    assert any("a.jpg shows writing 十/pretest/2" in m for m in said)
    second = src.write(_request("十/pretest/2"))
    assert second.notes["image_file"].endswith("a.jpg")
    assert "b.jpg" in src.snapshot()["seen"]


def test_an_unlabelled_image_is_taken_in_arrival_order(tmp_path, quick_protocol):
    img = np.full((600, 500), 235, np.uint8)
    cv2.line(img, (100, 300), (400, 300), 20, 12)
    _drop(tmp_path, "scan.jpg", img)
    src = WatchedFolder(tmp_path, quick_protocol.capture, lambda c: 1, sleep=lambda s: None,
                        matcher=LabelMatcher("P1-1", BOX_MM))
    src._seen.clear()
    got = src.write(_request("一/pretest/1"))
    assert got.notes["label"] is None and "arrival order" in got.notes["matched_by"]


def test_camera_capture_is_offered_for_people(quick_protocol, tmp_path):
    from teachingbot_cli.simulation import human_parts
    from teachingbot_cli.study.participants import Participant

    person = Participant(id="P7-1", kind="human", level=0)
    parts = human_parts(person, quick_protocol, "camera:2", "sim")
    assert isinstance(parts.source, CameraSource) and parts.source.device == 2
    with pytest.raises(TBError, match="camera is a number"):
        human_parts(person, quick_protocol, "camera:front", "sim")


def test_unreadable_images_in_a_labelled_folder_count_against_max_retries(tmp_path,
                                                                          quick_protocol, frames):
    """A corrupt file and one whose header declares 30000 × 30000 pixels (refused before it
    is decoded) are set aside and asked for again; one more than ``max_retries`` stops."""
    from tests.characters.test_image_bounds import png_declaring

    capture = quick_protocol.capture
    assert capture.max_retries == 2
    (tmp_path / "a.png").write_bytes(b"\x89PNG\r\n\x1a\nbroken")
    (tmp_path / "b.png").write_bytes(png_declaring(30000, 30000))
    _drop(tmp_path, "c.jpg", frames["right"])
    said: list[str] = []
    src = WatchedFolder(tmp_path, capture, lambda c: 2, sleep=lambda s: None,
                        announce=said.append, matcher=LabelMatcher("P1-1", BOX_MM))
    src._seen.clear()
    got = src.write(_request("十/pretest/1"))
    assert got.notes["image_file"].endswith("c.jpg")
    assert any("a.png" in m and "again" in m for m in said), said
    assert any("b.png" in m and "megapixels" in m for m in said), said
    for i in range(capture.max_retries + 1):
        (tmp_path / f"bad{i}.png").write_bytes(b"not an image")
    with pytest.raises(TBError) as e:
        src.write(_request("十/pretest/2"))
    assert "bad0.png" in str(e.value) and "max_retries" in str(e.value)


def test_a_labelled_sheet_put_in_again_under_the_same_name_is_read(tmp_path, quick_protocol,
                                                                   frames):
    """The first copy of c.jpg was cut short; the operator copies it again under its name."""
    (tmp_path / "c.jpg").write_bytes(b"\xff\xd8\xff\xe0 cut short")
    said: list[str] = []
    calls = {"n": 0, "t": 0.0}

    def sleep(s):  # a clock of its own: waiting past the image fails at once, not in minutes
        calls["n"] += 1
        calls["t"] += s
        if calls["n"] == 3:  # after the cut copy was found unreadable
            _drop(tmp_path, "c.jpg", frames["right"])

    src = WatchedFolder(tmp_path, quick_protocol.capture, lambda c: 2, sleep=sleep,
                        clock=lambda: calls["t"], announce=said.append,
                        matcher=LabelMatcher("P1-1", BOX_MM))
    src._seen.clear()
    got = src.write(_request("十/pretest/1"))
    assert got.notes["image_file"].endswith("c.jpg") and got.notes["matched_by"] == "label"
    assert sum("c.jpg" in m and "again" in m for m in said) == 1, said


def test_a_prompted_image_of_another_writing_or_person_is_refused_and_asked_again(
        tmp_path, quick_protocol, frames):
    """The operator types IMG_0013 for IMG_0012: the label says so, and the right one is asked
    for; an unlabelled image is taken as the operator's choice."""
    from teachingbot_cli.study.operator import ScriptedOperator
    from teachingbot_cli.study.sources import PromptedImages

    for name in ("right", "other writing", "other person"):
        _drop(tmp_path, f"{name}.jpg", frames[name])
    op = ScriptedOperator(images=[tmp_path / "other writing.jpg", tmp_path / "other person.jpg",
                                  tmp_path / "right.jpg"])
    said: list[str] = []
    src = PromptedImages(op, quick_protocol.capture, lambda c: 2, announce=said.append,
                         matcher=LabelMatcher("P1-1", BOX_MM))
    got = src.write(_request("十/pretest/1"))
    assert got.notes["image_file"].endswith("right.jpg") and got.notes["matched_by"] == "label"
    assert any("shows writing 十/pretest/2, not 十/pretest/1" in m for m in said), said
    assert any("refused" in m and "P2-2" in m for m in said), said
    img = np.full((600, 500), 235, np.uint8)
    cv2.line(img, (100, 300), (400, 300), 20, 12)
    _drop(tmp_path, "plain.jpg", img)
    src.operator = ScriptedOperator(images=[tmp_path / "plain.jpg"])
    got = src.write(_request("一/pretest/1"))
    assert got.notes["label"] is None and "operator" in got.notes["matched_by"]


def test_a_person_prompted_for_images_gets_label_matching(quick_protocol):
    from teachingbot_cli.simulation import human_parts
    from teachingbot_cli.study.participants import Participant
    from teachingbot_cli.study.sources import PromptedImages

    parts = human_parts(Participant(id="P7-1", kind="human", level=0), quick_protocol,
                        "prompt", "sim")
    assert isinstance(parts.source, PromptedImages)
    assert quick_protocol.capture.match_labels
    assert isinstance(parts.source.matcher, LabelMatcher)
    off = quick_protocol.model_copy(update={"capture": quick_protocol.capture.model_copy(
        update={"match_labels": False})})
    assert human_parts(Participant(id="P7-1", kind="human", level=0), off, "prompt",
                       "sim").source.matcher is None
