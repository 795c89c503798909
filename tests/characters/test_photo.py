"""Photos and scans of written sheets: located, rectified, cleaned and judged honestly.

Every case is generated (``characters.photoset``: a simulated pen on a printed sheet, a desk, a
camera or scanner, JPEG) with the truth of every drawn stroke; ``force`` pins the condition a
test is about. The full generated set runs in the slow test and in ``tb bench``.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from teachingbot_cli.characters import photo, photoset
from teachingbot_cli.characters.photoset import CaseSpec, make_case
from teachingbot_cli.errors import DataError

BOX_MM = 200.0


def _case(char_source, family, markers, char, kind="normal", seed=1, **force):
    """A generated case; upright (no turn, portrait frame) unless the test turns it."""
    force = {"turn": 0, "portrait": True, **force}
    return make_case(CaseSpec(family, markers, char, kind, seed), char_source.get(char),
                     force=force)


def _extract(refs, case, **kw):
    try:
        return photo.extract_photo(case.image, refs[case.spec.char], BOX_MM, **kw)
    except DataError as e:
        return e


def _passed(case, w) -> list[bool]:
    return [s["passed"] for s in photoset.score(case, w)["strokes"]]


@pytest.fixture(scope="module")
def marked(char_source):
    """One careful phone photo of a marked sheet (王), reused for the turn tests."""
    return _case(char_source, "photo", True, "王", seed=3, turn=0)


def test_a_marked_photo_gives_the_box_and_every_stroke(refs, marked):
    w = _extract(refs, marked)
    assert w.frame == "markers" and w.status == "ok", (w.statuses, w.issues)
    assert all(_passed(marked, w))
    # the box corners the markers give agree with the truth within 0.5 % of the box
    got = np.array(w.detection["box_corners_px"])
    side = np.linalg.norm(marked.box_corners_image[1] - marked.box_corners_image[0])
    assert np.abs(got - marked.box_corners_image).max() < 0.005 * side
    assert w.detection["label"].startswith("TB1|P9-9|王/")


@pytest.mark.parametrize("turn", [1, 2, 3])
def test_a_turned_photo_with_markers_is_turned_back(refs, marked, turn):
    upright = _extract(refs, marked)
    turned = np.ascontiguousarray(np.rot90(marked.image, -turn))
    w = photo.extract_photo(turned, refs["王"], BOX_MM)
    assert w.status == "ok"
    assert w.detection["turned_deg"] == (upright.detection["turned_deg"] + 90 * turn) % 360
    for a, b in zip(w.waypoints, upright.waypoints, strict=True):
        assert np.abs(a - b).max() < 0.75


@pytest.mark.parametrize("family, char, turn", [("photo", "人", 1), ("hard", "山", 2)])
def test_a_turned_photo_without_markers_is_turned_back(char_source, refs, family, char, turn):
    case = _case(char_source, family, False, char, seed=4, turn=turn, sheet="box")
    w = _extract(refs, case)
    assert not isinstance(w, Exception), w
    assert all(_passed(case, w)), (w.statuses, w.detection)


def test_a_landscape_close_up_that_cannot_show_up_from_down_is_refused(refs):
    """A cross with equal arms, its bar a little high and its post a little left, in a
    landscape picture filled by paper: no sheet edge, no markers; it fits 十 about as well
    upright as turned by 90°, and the two readings put the strokes in different places —
    refused, in one line, rather than read sideways."""
    img = np.full((600, 900), 238, np.uint8)
    cv2.line(img, (270, 250), (630, 250), 30, 14)
    cv2.line(img, (420, 120), (420, 480), 30, 14)
    with pytest.raises(photo.Refused) as e:
        photo.extract_photo(img, refs["十"], BOX_MM)
    assert "which way is up" in str(e.value) and "\n" not in str(e.value)
    # the same picture in portrait is read as photographed, and says it could not be sure
    w = photo.extract_photo(np.ascontiguousarray(img[:, 150:750]), refs["十"], BOX_MM)
    assert w.status == "ok" and w.detection["orientation"]


def test_a_turned_close_up_whose_writing_shows_up_is_turned_back(refs):
    ref = refs["十"]
    img = np.full((600, 600), 238, np.uint8)
    img[80:520, 80:520] = cv2.resize(ref.image, (440, 440), interpolation=cv2.INTER_CUBIC)
    upright = photo.extract_photo(img, ref, BOX_MM)
    turned = photo.extract_photo(np.ascontiguousarray(np.rot90(img, -1)), ref, BOX_MM)
    assert turned.detection["turned_deg"] == 270 and turned.status == "ok"
    for a, b in zip(turned.waypoints, upright.waypoints, strict=True):
        assert np.abs(a - b).max() < 1.0


@pytest.mark.parametrize("markers", [True, False])
def test_a_blank_sheet_is_no_ink(char_source, refs, markers):
    case = _case(char_source, "photo", markers, "口", kind="blank", seed=2)
    w = _extract(refs, case)
    assert w.status == "no_ink" and w.no_ink
    assert all(s.status == "missing" and "retake" in s.reason for s in w.statuses)


@pytest.mark.parametrize("markers", [True, False])
def test_a_missing_stroke_is_reported_missing_and_the_others_found(char_source, refs, markers):
    case = _case(char_source, "photo", markers, "王", kind="missing", seed=5, sheet="box")
    gone = [k for k, t in enumerate(case.truth_box) if t is None]
    w = _extract(refs, case)
    assert [w.statuses[k].status for k in gone] == ["missing"]
    assert w.statuses[gone[0]].reason  # says what to do
    assert all(_passed(case, w))  # the drawn ones


@pytest.mark.parametrize("markers", [True, False])
def test_an_extra_stroke_is_reported_and_a_clean_writing_is_not(char_source, refs, markers):
    extra = _case(char_source, "photo", markers, "口", kind="extra", seed=6, sheet="box")
    w = _extract(refs, extra)
    assert any("belong to no stroke" in i for i in w.issues), w.issues
    clean = _case(char_source, "photo", markers, "口", seed=6, sheet="box")
    w = _extract(refs, clean)
    assert w.status == "ok" and not w.issues, (w.statuses, w.issues)


@pytest.mark.parametrize("markers, grid", [(True, "mi"), (False, "grid"), (False, "lined")])
def test_printed_grids_and_ruled_lines_are_ignored(char_source, refs, markers, grid):
    force = {"grid": grid} if markers else {"sheet": grid}
    case = _case(char_source, "photo", markers, "木", seed=7, **force)
    w = _extract(refs, case)
    assert w.status == "ok" and not w.issues, (case.params["sheet"], w.statuses, w.issues)
    assert all(_passed(case, w))


@pytest.mark.parametrize("force", [{"pen": "ball", "dry": 0.2}, {"pen": "pencil"},
                                   {"small": True, "pen": "felt"}])
def test_dry_faint_and_small_writing_is_read(char_source, refs, force):
    case = _case(char_source, "photo", True, "田", seed=8, **force)
    w = _extract(refs, case)
    assert all(_passed(case, w)), (case.params["pen"], w.statuses, w.issues)


def test_the_wrong_writing_or_several_boxes_are_refused(char_source, refs, marked):
    with pytest.raises(photo.Refused, match="not 王/evaluation/9"):
        photo.extract_photo(marked.image, refs["王"], BOX_MM, key="王/evaluation/9")
    key = marked.params.get("key") or photo.read_labels(marked.image, BOX_MM)[0].key
    assert photo.extract_photo(marked.image, refs["王"], BOX_MM, key=key).status == "ok"
    with pytest.raises(photo.Refused, match="150 mm"):
        photo.extract_photo(marked.image, refs["王"], 150.0)


def test_a_small_sample_of_the_generated_set(char_source, refs):
    """Two writings per family, with and without markers (the full set: the slow test)."""
    scores = []
    for fam in photoset.FAMILIES:
        for markers in (False, True):
            for char in ("乙", "目"):
                case = _case(char_source, fam, markers, char, seed=11)
                scores.append(photoset.score(case, _extract(refs, case)))
    passed = [s["passed"] for sc in scores for s in sc["strokes"]]
    assert len(passed) == 36
    assert sum(passed) / len(passed) >= 0.9


def test_a_session_reads_a_photo_as_a_single_call_does(char_source, refs):
    """A session's process has numba loaded, so the registration and the stroke search run
    their compiled loops; ``tb characters extract`` runs numpy's. The same photo must give the
    same statuses, frame and issues, and waypoints equal to float rounding."""
    import numba

    from teachingbot_cli.jit_cache import numpy_only

    if numba.config.DISABLE_JIT:
        pytest.skip("numba's JIT is disabled (NUMBA_DISABLE_JIT): no compiled loops to compare")
    for fam, markers, char in (("hard", False, "木"), ("photo", True, "田"), ("scan", False, "人")):
        case = _case(char_source, fam, markers, char, seed=5)
        compiled = _extract(refs, case)
        with numpy_only():
            plain = _extract(refs, case)
        assert compiled.status == plain.status and compiled.frame == plain.frame, fam
        assert compiled.issues == plain.issues, fam
        assert [s.status for s in compiled.statuses] == [s.status for s in plain.statuses], fam
        for a, b in zip(compiled.waypoints, plain.waypoints, strict=True):
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-6)


def _working_scale(grey):
    from teachingbot_cli.characters import sheet

    small = grey
    while max(small.shape) * sheet.DETECT_AS_IS > sheet.DETECT_SIDE:
        small = cv2.pyrDown(small)
    assert small.shape != grey.shape
    return small


def test_blurred_markers_are_read_from_the_middles_of_their_cells(char_source, refs):
    """A dark, blurred photo (generated, development seed 3) in which OpenCV's marker search,
    as it comes, sees none of the four markers at the working scale (it reads each cell from
    4 × 4 px of the candidate, 74 % of the cell, where blur has greyed its edges); read from
    the middle of cells of 10 × 10 px all four are seen there, and the writing is read in the
    markers frame with both strokes passed, not in the ink frame with both missing. An
    unmarked photo finds none at any scale."""
    from teachingbot_cli.characters import sheet

    case = make_case(CaseSpec("hard", True, "十", "normal", 3), char_source.get("十"))
    small = _working_scale(cv2.cvtColor(case.image, cv2.COLOR_BGR2GRAY))
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    as_it_comes = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(
        getattr(cv2.aruco, sheet.ARUCO_DICT)), params)
    ids = sheet._detect(as_it_comes, small, BOX_MM)[1]
    assert ids is None or len(ids) == 0  # none at that scale
    assert sorted(sheet._detect(sheet._detector(), small, BOX_MM)[1].ravel()) == [0, 1, 2, 3]
    w = _extract(refs, case)
    assert w.frame == "markers" and w.detection["markers_used"] == 4
    assert _passed(case, w) == [True, True]
    plain = make_case(CaseSpec("hard", False, "十", "normal", 3), char_source.get("十"))
    assert sheet.detect_markers(cv2.cvtColor(plain.image, cv2.COLOR_BGR2GRAY), BOX_MM) == []


def test_markers_seen_only_sharpened_are_found(char_source, refs):
    """A dark, blurred photo (generated, development seed 9) whose markers the search at the
    working scale misses, all four, and finds once the picture is sharpened (unsharp mask):
    read in the markers frame with every stroke passed (in the ink frame, none passed)."""
    from teachingbot_cli.characters import sheet

    case = make_case(CaseSpec("hard", True, "田", "normal", 9), char_source.get("田"))
    grey = cv2.cvtColor(case.image, cv2.COLOR_BGR2GRAY)
    small = _working_scale(grey)
    ids = sheet._detect(sheet._detector(), small, BOX_MM)[1]
    assert ids is None or len(ids) == 0
    ids = sheet._detect(sheet._detector(), sheet.sharpened(small), BOX_MM)[1]
    assert sorted(ids.ravel()) == [0, 1, 2, 3]
    assert [m.id for m in sheet.detect_markers(grey, BOX_MM)] == [0, 1, 2, 3]
    w = _extract(refs, case)
    assert w.frame == "markers" and w.detection["markers_used"] == 4
    assert all(_passed(case, w))


def test_two_markers_along_one_side_take_the_box_from_the_sheet_outline(char_source, refs,
                                                                        monkeypatch):
    """A hard photo (generated, development seed 1) whose two lower markers are taken away, as
    if lost in shadow: the top two's corners, a tenth of the box across, put its far side
    more than 3 % of the box off; the sheet's outline and layout, which the printed border
    follows as well, put every corner within 1 %, and every stroke passes."""
    from teachingbot_cli.characters import sheet

    case = make_case(CaseSpec("hard", True, "丨", "normal", 1), char_source.get("丨"))
    grey = cv2.cvtColor(case.image, cv2.COLOR_BGR2GRAY)
    markers = sheet.detect_markers(grey, BOX_MM)
    assert [m.id for m in markers] == [0, 1, 2, 3]
    top = [m for m in markers if m.role in (0, 1)]
    truth = np.asarray(case.box_corners_image, float)
    side = np.linalg.norm(truth[1] - truth[0])
    own = sheet.locate_box(top, 0, BOX_MM, 128).homography
    refined = photo.refine_by_border(case.image, own, BOX_MM, 128)
    alone = photo._apply(np.linalg.inv(refined if refined is not None else own),
                         photo._BOX_CORNERS * 128)
    assert np.abs(alone - truth).max() > 0.03 * side
    monkeypatch.setattr(sheet, "detect_markers", lambda *a, **k: top)
    w = _extract(refs, case)
    assert w.detection["method"] == "two markers + sheet layout"
    assert np.abs(np.asarray(w.detection["box_corners_px"]) - truth).max() < 0.01 * side
    assert all(_passed(case, w))
