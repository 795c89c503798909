"""``tb characters``: every command through the CLI, and one-line errors for bad input."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from tests.conftest import assert_one_line_error, assert_usage_error


def _png(path, image):
    ok, buf = cv2.imencode(".png", image)
    assert ok
    path.write_bytes(buf.tobytes())
    return str(path)


def test_list_shows_the_study_set_with_stroke_counts(tb, quick_protocol):
    res = tb("characters", "list", "--json")
    assert res.exit_code == 0, res.stderr
    doc = json.loads(res.stdout)
    counts = {r["char"]: r["strokes"] for r in doc["characters"]}
    assert list(counts) == list("一乙丨二十人大口山王木日田白目")
    assert [counts[c] for c in "一二大王田"] == [1, 2, 3, 4, 5]
    table = tb("characters", "list", "--protocol", "quick")
    assert table.exit_code == 0
    for c in quick_protocol.characters.set:
        assert f"U+{ord(c):04X}" in table.stdout


def test_show_writes_one_figure(tb, tmp_path):
    out = tmp_path / "fig" / "mu.png"
    res = tb("characters", "show", "木", "--out", str(out))
    assert res.exit_code == 0, res.stderr
    img = cv2.imread(str(out))
    assert img is not None and img.shape[0] > 200 and img.shape[1] > 600


def test_validate_reports_every_stroke_against_the_medians(tb):
    res = tb("characters", "validate", "--json", "木", "十", "乙")
    assert res.exit_code == 0, res.stdout
    doc = json.loads(res.stdout)
    assert doc["summary"]["strokes"] == 7 and doc["summary"]["failed"] == 0
    for s in doc["strokes"]:
        assert s["direction_right"] and s["mean_step_px"] <= 1.0 and s["max_deviation_px"] <= 4
    strict = tb("characters", "validate", "木", "--max-mean", "0.05")
    assert strict.exit_code == 1 and "FAIL" in strict.stdout


def test_validate_the_whole_study_set(tb):
    res = tb("characters", "validate", "--json")
    doc = json.loads(res.stdout)
    assert doc["summary"]["strokes"] == 45
    assert doc["summary"]["directions_right"] == 45
    failed = [(s["char"], s["stroke"]) for s in doc["strokes"] if not s["passed"]]
    # 目's 横折: the data's median follows the stroke's foot (see test_reference.py)
    assert failed == [("目", 1)]
    assert res.exit_code == 1


def test_render_writes_images_waypoints_and_figures(tb, tmp_path, quick_protocol, char_source):
    res = tb("characters", "render", "--out", str(tmp_path), "--protocol", "quick")
    assert res.exit_code == 0, res.stderr
    for c in quick_protocol.characters.set:
        n = char_source.get(c).n_strokes
        folder = tmp_path / c
        assert (folder / "character.png").is_file() and (folder / "figure.png").is_file()
        assert sorted(p.name for p in folder.glob("stroke-*.png")) == \
            [f"stroke-{k}.png" for k in range(1, n + 1)]
        doc = json.loads((folder / "waypoints.json").read_text(encoding="utf-8"))
        assert sum(doc["counts"]) == 200 and len(doc["waypoints"]) == n
        img = cv2.imdecode(np.fromfile(folder / "character.png", np.uint8), cv2.IMREAD_UNCHANGED)
        assert img.shape == (128, 128) and img.dtype == np.uint8


def test_extract_a_rendered_writing(tb, tmp_path, refs):
    from teachingbot_cli.characters.distort import Distortion

    ref = refs["王"]
    d = Distortion.random(np.random.default_rng(4), 128)
    path = _png(tmp_path / "wang.png", d.render(ref.data))
    res = tb("characters", "extract", path, "--char", "王", "--json")
    assert res.exit_code == 0, res.stderr
    doc = json.loads(res.stdout)
    assert doc["ok"] and [s["status"] for s in doc["strokes"]] == ["found"] * 4
    assert [s["n_waypoints"] for s in doc["strokes"]] == list(ref.counts)
    table = tb("characters", "extract", path, "--char", "王", "--strict",
               "--figure", str(tmp_path / "f.png"))
    assert table.exit_code == 0 and "found" in table.stdout
    assert (tmp_path / "f.png").is_file()


def test_extract_reports_a_missing_stroke_and_strict_fails(tb, tmp_path, refs):
    ref = refs["王"]
    from teachingbot_cli.characters import render

    path = _png(tmp_path / "wang3.png", render.render_strokes(ref.data.strokes[:3], 128))
    res = tb("characters", "extract", path, "--char", "王", "--json")
    assert res.exit_code == 0
    doc = json.loads(res.stdout)
    assert not doc["ok"] and doc["strokes"][3]["status"] != "found"
    assert doc["strokes"][3]["reason"]
    strict = tb("characters", "extract", path, "--char", "王", "--strict")
    assert strict.exit_code == 1


def test_extract_a_photo_in_the_ink_frame(tb, tmp_path, refs):
    from teachingbot_cli.characters.distort import photograph

    ref = refs["口"]
    path = _png(tmp_path / "kou.jpg.png", photograph(ref.image, np.random.default_rng(2)))
    res = tb("characters", "extract", path, "--char", "口", "--frame", "ink", "--json")
    assert res.exit_code == 0, res.stderr
    doc = json.loads(res.stdout)
    assert doc["ok"] and doc["binarisation"] == "adaptive" and doc["frame"] == "ink"


@pytest.fixture
def bad_files(tmp_path):
    files = {}
    files["empty"] = tmp_path / "empty.png"
    files["empty"].write_bytes(b"")
    files["corrupt"] = tmp_path / "corrupt.png"
    files["corrupt"].write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(range(256)) * 4)
    files["text"] = tmp_path / "notes.txt"
    files["text"].write_text("not an image\n", encoding="utf-8")
    files["blank"] = tmp_path / "blank.png"
    _png(files["blank"], np.full((128, 128), 255, np.uint8))
    rng = np.random.default_rng(0)
    files["no ink"] = tmp_path / "noise.png"
    _png(files["no ink"], np.clip(rng.normal(210, 5, (256, 256)), 0, 255).astype(np.uint8))
    ok, buf = cv2.imencode(".png", np.full((64, 64), 255, np.uint8))
    files["truncated"] = tmp_path / "truncated.png"
    files["truncated"].write_bytes(buf.tobytes()[:40])
    files["folder"] = tmp_path
    files["missing"] = tmp_path / "nothing-here.png"
    return files


@pytest.mark.parametrize("kind, needle", [
    ("empty", "empty"), ("corrupt", "corrupt"), ("text", "not an image"),
    ("truncated", "corrupt"),
    ("folder", "directory"), ("missing", "not found"),
])
def test_extract_bad_images_are_one_line_errors(tb, bad_files, kind, needle):
    res = tb("characters", "extract", str(bad_files[kind]), "--char", "木")
    assert_one_line_error(res, needle)


@pytest.mark.parametrize("kind", ["blank", "no ink"])
def test_extract_a_blank_page_is_no_ink_not_an_error(tb, bad_files, kind):
    res = tb("characters", "extract", str(bad_files[kind]), "--char", "木", "--json")
    assert res.exit_code == 0, res.stderr
    doc = json.loads(res.stdout)
    assert doc["status"] == "no_ink" and not doc["ok"]
    assert [s["status"] for s in doc["strokes"]] == ["missing"] * 4
    strict = tb("characters", "extract", str(bad_files[kind]), "--char", "木", "--strict")
    assert strict.exit_code == 1 and "no_ink" in strict.stdout


@pytest.mark.parametrize("args, needle", [
    (("show", "犬", "--out", "x.png"), "犬"),
    (("validate", "犬"), "犬"),
    (("validate", "木木"), "single character"),
    (("list", "--protocol", "nope"), "nope"),
])
def test_unknown_characters_and_protocols_are_one_line_errors(tb, tmp_path, args, needle):
    args = tuple(str(tmp_path / a) if a == "x.png" else a for a in args)
    assert_one_line_error(tb("characters", *args), needle)


def test_extract_unknown_character_and_bad_frame(tb, tmp_path, refs):
    path = _png(tmp_path / "mu.png", refs["木"].image)
    assert_one_line_error(tb("characters", "extract", path, "--char", "犬"), "犬")
    assert_usage_error(tb("characters", "extract", path, "--char", "木", "--frame", "page"),
                       "--frame")


@pytest.mark.parametrize("frame", ["auto", "markers"])
def test_extract_refuses_a_photo_declaring_too_many_pixels_before_decoding(tb, tmp_path,
                                                                           monkeypatch, frame):
    from tests.characters.test_image_bounds import png_declaring

    path = tmp_path / "bomb.png"
    path.write_bytes(png_declaring(30000, 30000))

    def refuse(*_a, **_k):
        raise AssertionError("the image was decoded although its header is out of bounds")

    monkeypatch.setattr(cv2, "imdecode", refuse)
    assert_one_line_error(tb("characters", "extract", str(path), "--char", "木", "--frame",
                             frame), "bomb.png", "30000 × 30000", "megapixels")
