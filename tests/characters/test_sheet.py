"""The printable practice sheet: true scale, markers and labels read back from the printed file."""

from __future__ import annotations

import json
import re

import cv2
import numpy as np
import pytest

from teachingbot_cli.characters import sheet
from teachingbot_cli.errors import DataError
from tests.conftest import assert_one_line_error


def test_the_box_is_at_true_scale_and_fits_a4_and_letter():
    for paper in ("a4", "letter"):
        lay = sheet.sheet_layout(paper, 200.0)
        assert len(lay.origins) == 1
        x, y = lay.origins[0]
        w, h = sheet.PAPERS_MM[paper]
        x0, y0, x1, y1 = lay.geometry.cell
        assert x + x0 >= sheet.MIN_MARGIN_MM - 1e-9 and x + x1 <= w - sheet.MIN_MARGIN_MM + 1e-9
        assert y + y0 >= sheet.MIN_MARGIN_MM and y + y1 <= h - sheet.MIN_MARGIN_MM
    small = sheet.sheet_layout("a4", 50.0)  # small boxes share a page, without overlapping
    x0, y0, x1, y1 = small.geometry.cell
    cells = [(x + x0, y + y0, x + x1, y + y1) for x, y in small.origins]
    assert len(cells) == 9
    for i, a in enumerate(cells):
        assert a[0] >= sheet.MIN_MARGIN_MM and a[2] <= 210 - sheet.MIN_MARGIN_MM
        for b in cells[i + 1:]:
            assert a[2] <= b[0] or b[2] <= a[0] or a[3] <= b[1] or b[3] <= a[1]
    with pytest.raises(DataError, match="does not fit"):
        sheet.sheet_layout("letter", 260.0)
    with pytest.raises(DataError, match="paper"):
        sheet.sheet_layout("a3", 200.0)


def test_labels_round_trip_and_foreign_codes_are_not_labels():
    lab = sheet.SheetLabel("P0-1", "木/pretest/2", 200.0, 0)
    assert sheet.SheetLabel.decode(lab.encode()) == lab
    assert sheet.SheetLabel.decode("https://example.org") is None
    assert sheet.SheetLabel.decode("TB1|P0-1|木/pretest/2|x|0") is None
    assert sheet.base_key("木/pretest/1/retry2") == "木/pretest/1"
    assert sheet.base_key("木/teaching/3") == "木/teaching/3"
    with pytest.raises(DataError):
        sheet.SheetLabel("P|1", "木/pretest/1", 200.0, 0).encode()


@pytest.mark.parametrize("key, parts", [
    ("木/pretest/1", ("木", "pretest", 1, 0)),
    ("木/pretest/1/retry2", ("木", "pretest", 1, 2)),
    ("口/teaching/9", ("口", "teaching", 9, 0)),
    ("乙/evaluation/12/retry10", ("乙", "evaluation", 12, 10)),
])
def test_a_writing_key_parses_into_its_parts_and_back(key, parts):
    parsed = sheet.parse_key(key)
    assert parsed == parts and str(parsed) == key
    assert str(sheet.WritingKey(*parts)) == key
    assert sheet.base_key(key) == str(parsed._replace(attempt=0))


@pytest.mark.parametrize("key", ["木", "木/pretest", "木/pretest/x", "木/Pretest/1",
                                 "木/pretest/1/retry", "木/pretest/1/again1",
                                 "木/pretest/1/retry1/2", "/pretest/1", "木/pretest/1\n",
                                 "木/pretest/-1"])
def test_what_is_not_a_writing_key_is_said_so(key):
    assert sheet.parse_key(key) is None
    assert sheet.base_key(key) == key


def test_the_printed_png_gives_the_box_within_a_fifth_of_a_millimetre(tmp_path):
    """Matplotlib prints the sheet; OpenCV reads it back: the box corners the markers give
    agree with the layout (an independent renderer and reader)."""
    lab = sheet.SheetLabel("P0-1", "口/evaluation/1", 200.0, 0)
    page = sheet.SheetPage(sheet.sheet_layout("a4", 200.0), (lab,), "header", ("caption",))
    dpi = 150
    (png,) = sheet.write_sheets([page], tmp_path / "s.png", dpi=dpi)
    img = cv2.imread(str(png), cv2.IMREAD_GRAYSCALE)
    px_mm = dpi / 25.4
    assert abs(img.shape[0] - 297 * px_mm) < 1 and abs(img.shape[1] - 210 * px_mm) < 1
    markers = sheet.detect_markers(img)
    assert [m.id for m in markers] == [0, 1, 2, 3]
    fix = sheet.locate_box(markers, 0, 200.0, 128)
    corners = cv2.perspectiveTransform(np.array([[[0, 0], [128, 0], [128, 128], [0, 128]]],
                                                float), np.linalg.inv(fix.homography))[0]
    ox, oy = page.layout.origins[0]
    truth = np.array([[ox, oy], [ox + 200, oy], [ox + 200, oy + 200], [ox, oy + 200]]) * px_mm
    assert np.abs(corners - truth).max() / px_mm < 0.2
    assert sheet.read_label(img, fix.homography, 200.0, 128) == lab


def test_the_pdf_has_the_paper_size_in_points(tmp_path):
    lab = sheet.SheetLabel("P0-1", "口/evaluation/1", 150.0, 0)
    pages = [sheet.SheetPage(sheet.sheet_layout("letter", 150.0), (lab,))] * 2
    (pdf,) = sheet.write_sheets(pages, tmp_path / "s.pdf")
    text = pdf.read_bytes().decode("latin-1")
    boxes = re.findall(r"/MediaBox \[ 0 0 ([\d.]+) ([\d.]+) \]", text)
    assert len(boxes) == 2
    w, h = map(float, boxes[0])
    assert w == pytest.approx(215.9 / 25.4 * 72) and h == pytest.approx(279.4 / 25.4 * 72)


def test_the_sheets_hold_every_unguided_writing_in_session_order(quick_protocol):
    from teachingbot_cli.study.assignment import assign
    from teachingbot_cli.study.sheets import session_writings

    s = quick_protocol.study
    chars = quick_protocol.characters.set
    writings = session_writings(quick_protocol, "P0-1", 0)
    keys = [w.key for w in writings]
    # L pre-test + L evaluation per character; M practice writings for the unguided (FC) ones
    counts = {c: {"一": 1, "乙": 1, "丨": 1}.get(c, 3) for c in chars}
    plan = assign("P0-1", 0, chars, counts, s.methods, s.seed, s.counterbalance, s.block_order)
    fc = [c for c, m in plan.schedule if m == "FC"]
    assert len(keys) == len(chars) * 2 * s.repetitions + len(fc) * s.iterations
    assert [k.split("/")[0] for k in keys[::2 * s.repetitions]][:2] == \
        [c for c, _ in plan.schedule][:2]
    first = plan.schedule[0][0]
    assert keys[:2] == [f"{first}/pretest/1", f"{first}/pretest/2"]
    assert all(f"{c}/teaching/{m}" in keys for c in fc for m in range(1, s.iterations + 1))
    assert all("U+" in w.caption and w.char not in w.caption for w in writings)


def test_sheet_make_writes_the_chosen_sheets(tb, tmp_path):
    res = tb("sheet", "make", "--protocol", "quick", "--participant", "P0-1", "--out",
             str(tmp_path / "p.pdf"), "--writing", "口/pretest/1/retry1", "--writing",
             "口/evaluation/2", "--json")
    assert res.exit_code == 0, res.stderr
    doc = json.loads(res.stdout)
    assert doc["writings"] == ["口/pretest/1", "口/evaluation/2"] and doc["pages"] == 2
    assert doc["box_mm"] == 200.0 and (tmp_path / "p.pdf").is_file()
    png = tb("sheet", "make", "--protocol", "quick", "--participant", "P0-1", "--out",
             str(tmp_path / "r.png"), "--writing", "口/pretest/2", "--dpi", "80")
    assert png.exit_code == 0, png.stderr
    assert "actual size" in png.stdout and "200 mm" in png.stdout  # the printer must not scale
    assert cv2.imread(str(tmp_path / "r.png")).shape[:2] == (round(297 / 25.4 * 80),
                                                              round(210 / 25.4 * 80))


@pytest.mark.parametrize("args, needle", [
    (("--writing", "木/pretest/9"), "not an unguided writing"),
    (("--grid", "dots"), "--grid"),
    (("--paper", "a5"), "a5"),
])
def test_sheet_make_bad_options_are_one_line_errors(tb, tmp_path, args, needle):
    res = tb("sheet", "make", "--participant", "P0-1", "--out", str(tmp_path / "x.pdf"), *args)
    assert_one_line_error(res, needle)


def test_sheet_make_refuses_other_file_types(tb, tmp_path):
    res = tb("sheet", "make", "--participant", "P0-1", "--out", str(tmp_path / "x.svg"),
             "--writing", "十/pretest/1")
    assert_one_line_error(res, ".pdf or .png")


def test_sheet_make_follows_the_slot_recorded_at_enrolment(tb, tmp_path, quick_protocol):
    """The sheets come in the session's order, which the participant file's slot fixes — not
    the participant's place among the files of its folder."""
    from teachingbot_cli.study.sheets import session_writings

    folder = tmp_path / "people"
    folder.mkdir()
    (folder / "Q9-1.toml").write_text('id = "Q9-1"\nlevel = 0\nkind = "human"\nslot = 3\n',
                                      encoding="utf-8")
    res = tb("sheet", "make", "--protocol", "quick", "--participant", str(folder / "Q9-1.toml"),
             "--out", str(tmp_path / "s.pdf"), "--json")
    assert res.exit_code == 0, res.stderr
    doc = json.loads(res.stdout)
    assert doc["slot"] == 3
    assert doc["writings"] == [w.key for w in session_writings(quick_protocol, "Q9-1", 3)]
    assert doc["writings"] != [w.key for w in session_writings(quick_protocol, "Q9-1", 0)]
    (folder / "Q9-2.toml").write_text('id = "Q9-2"\nlevel = 0\nkind = "human"\n',
                                      encoding="utf-8")
    res = tb("sheet", "make", "--protocol", "quick", "--participant", "Q9-2", "--participants",
             str(folder), "--out", str(tmp_path / "t.pdf"))
    assert_one_line_error(res, "Q9-2", "no counterbalancing slot", "--slot")


def test_a_blurred_marker_is_recovered_where_the_layout_puts_it_and_none_is_invented():
    """The top-left marker blurred: by 3.5 px (1.2 mm) its cells still read, taken from their
    middles, and the plain search finds it, its corners within half a millimetre; by 4.5 px the
    plain search rejects its cells, and with the box size it is found again where the other
    three put it (its corners within 1 mm: so blurred a square's corners are round); painted
    out, it is not found at all."""
    lab = sheet.SheetLabel("P0-1", "口/pretest/1", 200.0, 0)
    page = sheet.SheetPage(sheet.sheet_layout("a4", 200.0), (lab,))
    px = 3.0
    img = cv2.cvtColor(sheet.render_page(page, px), cv2.COLOR_BGR2GRAY)
    ox, oy = page.layout.origins[0]
    square = page.layout.geometry.markers[0] + (ox, oy)
    (xa, ya), (xb, yb) = ((square[0] - 3) * px).astype(int), ((square[2] + 3) * px).astype(int)

    def blurred(sigma):
        out = img.copy()
        out[ya:yb, xa:xb] = cv2.GaussianBlur(img, (0, 0), sigma)[ya:yb, xa:xb]
        return out

    found = sheet.detect_markers(blurred(3.5))
    assert [m.id for m in found] == [0, 1, 2, 3]
    assert np.abs(found[0].corners - square * px).max() <= 1.5
    assert [m.id for m in sheet.detect_markers(blurred(4.5))] == [1, 2, 3]
    found = sheet.detect_markers(blurred(4.5), 200.0)
    assert [m.id for m in found] == [0, 1, 2, 3]
    assert np.abs(found[0].corners - square * px).max() <= 3.0
    blank = img.copy()
    blank[ya:yb, xa:xb] = 255
    assert [m.id for m in sheet.detect_markers(blank, 200.0)] == [1, 2, 3]


def test_a_shared_pyramid_gives_what_each_search_makes_alone():
    """The marker search and the sheet's shrinking read the levels of one pyramid: each level
    is the pyrDown chain's, and the markers found and the shrunk copy are what each step
    makes on its own, whichever step asks first (with markers, and with none to find)."""
    lab = sheet.SheetLabel("P0-1", "口/pretest/1", 200.0, 0)
    page = sheet.SheetPage(sheet.sheet_layout("a4", 200.0), (lab,))
    img = cv2.cvtColor(sheet.render_page(page, 9.0), cv2.COLOR_BGR2GRAY)  # 1890 × 2673 px
    desk = np.full((img.shape[0] + 400, img.shape[1] + 300), 60, np.uint8)
    desk[150:150 + img.shape[0], 100:100 + img.shape[1]] = img
    blank = np.full_like(desk, 60)
    blank[150:150 + img.shape[0], 100:100 + img.shape[1]] = 250
    for grey in (desk, blank):
        pyr = sheet.Pyramid(grey)
        chain = grey
        for i in range(4):
            assert np.array_equal(pyr.level(i), chain)
            chain = cv2.pyrDown(chain)
        for first_markers in (True, False):
            pyr = sheet.Pyramid(grey)
            steps = [lambda p, g=grey: sheet.detect_markers(g, 200.0, p),
                     lambda p, g=grey: sheet.shrink(g, 720 / max(g.shape), p)]
            if not first_markers:
                steps.reverse()
            for step in steps:
                shared, alone = step(pyr), step(None)
                if isinstance(alone, np.ndarray):
                    assert np.array_equal(shared, alone)
                else:
                    assert [(m.id, m.corners.tolist()) for m in shared] == \
                        [(m.id, m.corners.tolist()) for m in alone]
    assert [m.id for m in sheet.detect_markers(desk, 200.0, sheet.Pyramid(desk))] == [0, 1, 2, 3]
    assert sheet.detect_markers(blank, 200.0, sheet.Pyramid(blank)) == []


@pytest.mark.parametrize("char, seed", [("口", 0), ("王", 0), ("口", 3), ("田", 3)])
def test_a_hard_photos_label_reads_where_opencvs_reader_did_not(char, seed):
    """Generated hard photos of the printed sheet (tilt, blur, dim uneven light, JPEG) whose
    label OpenCV's QR reader could not read, even given the code's corners: it reads, and it is
    the writing's own (the photo set's truth)."""
    from teachingbot_cli.characters import photo, photoset
    from teachingbot_cli.characters.source import open_source

    case = photoset.make_case(photoset.CaseSpec("hard", True, char, "normal", seed),
                              open_source().get(char))
    labels = photo.read_labels(case.image, 200.0)
    assert [lab.key for lab in labels] == [case.params["key"]]


def test_a_code_that_is_no_label_or_is_painted_out_reads_as_none():
    """A page whose label square holds a foreign QR code (a web address) or nothing: no label,
    whichever reading of the square is tried."""
    lab = sheet.SheetLabel("P0-1", "口/pretest/1", 200.0, 0)
    page = sheet.SheetPage(sheet.sheet_layout("a4", 200.0), (lab,))
    px = 3.0
    img = cv2.cvtColor(sheet.render_page(page, px), cv2.COLOR_BGR2GRAY)
    fix = sheet.locate_box(sheet.detect_markers(img), 0, 200.0, 128)
    assert sheet.read_label(img, fix.homography, 200.0, 128) == lab
    ox, oy = page.layout.origins[0]
    qx, qy, qs = page.layout.geometry.qr
    x0, y0 = int(round((ox + qx) * px)), int(round((oy + qy) * px))
    side = int(round(qs * px))
    foreign = sheet.qr_modules("https://example.org/a/b")
    cells = cv2.resize((~foreign).astype(np.uint8) * 255, (side, side),
                       interpolation=cv2.INTER_NEAREST)
    other = img.copy()
    other[y0:y0 + side, x0:x0 + side] = cells
    assert sheet.decode_label(cells) is None
    assert sheet.read_label(other, fix.homography, 200.0, 128) is None
    blank = img.copy()
    blank[y0:y0 + side, x0:x0 + side] = 255
    assert sheet.read_label(blank, fix.homography, 200.0, 128) is None
