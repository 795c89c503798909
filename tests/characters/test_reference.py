"""Reference waypoints from the images, checked against the data's medians (independent truth)."""

from __future__ import annotations

import os

import numpy as np
import pytest

from teachingbot_cli.characters.page import Page
from teachingbot_cli.characters.reference import load_reference, share_waypoints, stroke_counts
from teachingbot_cli.characters.validate import check_reference
from teachingbot_cli.errors import ConfigError, DataError

# The data's median of 目's 横折 (stroke 2) runs into the small foot at the bottom of the
# stroke; 日 and 田 have the same foot and their medians go straight down, as the extraction
# does for all three (docs/characters.md, "the foot of 横折"). No image-only rule can follow
# both, so this one stroke is beyond the deviation threshold; the test pins that it is the only
# one, and would notice if it stopped being so.
KNOWN_DATA_QUIRKS = {("目", 1)}


def test_study_set_stroke_counts_come_from_the_data(paper_protocol, char_source):
    counts = stroke_counts(paper_protocol.characters.set, char_source)
    assert counts == {c: load_reference(c, char_source).n_strokes for c in counts}
    assert counts == {"一": 1, "乙": 1, "丨": 1, "二": 2, "十": 2, "人": 2, "大": 3, "口": 3,
                      "山": 3, "王": 4, "木": 4, "日": 4, "田": 5, "白": 5, "目": 5}
    by_count = sorted(counts.values())
    assert by_count == [1, 1, 1, 2, 2, 2, 3, 3, 3, 4, 4, 4, 5, 5, 5]
    with pytest.raises(DataError, match="'龘' is not in"):
        stroke_counts("口龘", char_source)


@pytest.mark.parametrize("lengths, n, minimum, expected", [
    ([1.0], 200, 5, (200,)),
    ([1.0, 1.0, 1.0], 10, 2, (4, 3, 3)),  # ties: the earlier stroke gets the extra one
    ([10.0, 30.0], 200, 5, (50, 150)),
    ([1.0, 100.0, 100.0], 100, 10, (10, 45, 45)),  # the short stroke is raised to the minimum
    ([0.0, 5.0], 20, 3, (3, 17)),
])
def test_share_waypoints_known_answers(lengths, n, minimum, expected):
    assert share_waypoints(lengths, n, minimum) == expected


def test_share_waypoints_sums_exactly_and_respects_the_minimum():
    rng = np.random.default_rng(7)
    for _ in range(200):
        k = int(rng.integers(1, 25))
        lengths = rng.exponential(30, k)
        n = int(rng.integers(5 * k, 400))
        counts = share_waypoints(lengths, n, 5)
        assert sum(counts) == n and min(counts) >= 5
        free = [i for i, c in enumerate(counts) if c > 5]
        if len(free) >= 2:  # the rest stay within one waypoint of proportional
            share = np.array(lengths)[free] / np.sum(np.array(lengths)[free])
            quota = share * sum(counts[i] for i in free)
            assert np.abs(np.array([counts[i] for i in free]) - quota).max() < 1.0


def test_share_waypoints_refuses_too_few():
    with pytest.raises(ConfigError, match="n_waypoints = 8"):
        share_waypoints([1, 1, 1], 8, 5)


def test_reference_has_n_waypoints_uniform_in_arc_length_on_the_ink(refs):
    for c, ref in refs.items():
        assert ref.waypoints.n_points == 200 and ref.waypoints.unit == "px"
        assert ref.counts == ref.medians_px.counts
        assert len(ref.waypoints) == ref.n_strokes == ref.data.n_strokes
        for k, (w, img) in enumerate(zip(ref.waypoints, ref.stroke_images, strict=True)):
            steps = np.linalg.norm(np.diff(w, axis=0), axis=1)
            assert steps.std() < 0.02 * steps.mean() + 1e-9, (c, k)
            rows, cols = np.floor(w[:, 1]).astype(int), np.floor(w[:, 0]).astype(int)
            assert (img[rows, cols] < 128).mean() >= 0.98, (c, k)


def test_reference_is_cached_and_read_only(char_source):
    a = load_reference("木", char_source)
    assert load_reference("木", char_source) is a
    assert not a.image.flags.writeable
    assert load_reference("木", char_source, n_waypoints=120).waypoints.n_points == 120


def _same(a, b) -> None:
    assert a.char == b.char and a.extraction == b.extraction
    assert a.data.strokes == b.data.strokes
    assert all(x.tobytes() == y.tobytes() for x, y in zip(a.data.medians, b.data.medians,
                                                          strict=True))
    assert a.image.tobytes() == b.image.tobytes() and a.image.dtype == b.image.dtype
    assert len(a.stroke_images) == len(b.stroke_images)
    for x, y in zip(a.stroke_images, b.stroke_images, strict=True):
        assert x.shape == y.shape and x.tobytes() == y.tobytes()
    for wa, wb in ((a.waypoints, b.waypoints), (a.medians_px, b.medians_px)):
        assert wa.unit == wb.unit and wa.counts == wb.counts
        for x, y in zip(wa, wb, strict=True):
            assert x.dtype == y.dtype and x.tobytes() == y.tobytes()


@pytest.mark.parametrize("char", ["乙", "木", "田", "目"])
def test_a_stored_reference_reads_back_bit_identical(char, char_source, tmp_path,
                                                     monkeypatch):
    from teachingbot_cli.characters import reference

    monkeypatch.setenv("TB_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(reference, "_cache", {})
    built = reference.build_reference(char_source.get(char), 160, 96)
    first = load_reference(char, char_source, 160, 96)
    _same(first, built)
    stored = reference.stored_path(char_source.get(char), 160, 96, first.extraction)
    assert os.path.isfile(stored)
    monkeypatch.setattr(reference, "_cache", {})
    monkeypatch.setattr(reference, "build_reference", None)  # must not be needed
    again = load_reference(char, char_source, 160, 96)
    _same(again, built)
    assert not again.image.flags.writeable
    assert not any(img.flags.writeable for img in again.stroke_images)


def test_the_stored_reference_is_named_by_everything_it_is_made_from(char_source,
                                                                     monkeypatch):
    from teachingbot_cli.characters import reference
    from teachingbot_cli.characters.config import ExtractionConfig
    from teachingbot_cli.characters.source import CharacterData

    data, cfg = char_source.get("木"), ExtractionConfig()
    base = reference.stored_path(data, 200, 128, cfg)
    assert reference.stored_path(data, 200, 128, ExtractionConfig()) == base
    others = {
        reference.stored_path(data, 199, 128, cfg),
        reference.stored_path(data, 200, 127, cfg),
        reference.stored_path(data, 200, 128, cfg.model_copy(
            update={"smoothing_px": cfg.smoothing_px + 0.25})),
        reference.stored_path(CharacterData("木", data.strokes[:-1] + ("M 1 2 Z",),
                                            data.medians), 200, 128, cfg),
        reference.stored_path(CharacterData("木", data.strokes, data.medians[:-1]
                                            + (data.medians[-1] + 1.0,)), 200, 128, cfg),
    }
    monkeypatch.setattr(reference, "_code_digest", lambda: "edited")
    others.add(reference.stored_path(data, 200, 128, cfg))
    assert base not in others and len(others) == 6


@pytest.mark.parametrize("damage", ["truncated", "garbage", "wrong shape"])
def test_a_damaged_stored_reference_is_built_again(damage, char_source, tmp_path,
                                                   monkeypatch):
    from teachingbot_cli.characters import reference

    monkeypatch.setenv("TB_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(reference, "_cache", {})
    good = load_reference("口", char_source)
    path = reference.stored_path(char_source.get("口"), 200, 128, good.extraction)
    blob = open(path, "rb").read()
    if damage == "truncated":
        open(path, "wb").write(blob[: len(blob) // 2])
    elif damage == "garbage":
        open(path, "wb").write(b"not a reference" * 10)
    else:
        np.savez(path, image=np.zeros((5, 5), np.uint8), stroke_images=np.zeros((3, 5, 5),
                 np.uint8), waypoints=np.zeros((200, 2)), medians_px=np.zeros((200, 2)),
                 counts=np.array([100, 50, 50]))
    monkeypatch.setattr(reference, "_cache", {})
    again = load_reference("口", char_source)
    _same(again, good)
    monkeypatch.setattr(reference, "_cache", {})
    monkeypatch.setattr(reference, "build_reference", None)  # rewritten whole
    _same(load_reference("口", char_source), good)


def test_an_unwritable_cache_only_costs_the_speed_up(char_source, tmp_path, monkeypatch):
    from teachingbot_cli.characters import reference

    blocked = tmp_path / "file"
    blocked.write_text("a file where the cache folder would be")
    monkeypatch.setenv("TB_CACHE_DIR", str(blocked))
    monkeypatch.setattr(reference, "_cache", {})
    ref = load_reference("十", char_source)
    _same(ref, reference.build_reference(char_source.get("十")))
    assert list(tmp_path.iterdir()) == [blocked]


def test_waypoints_in_metres_fit_the_character_box(refs, paper_protocol):
    from teachingbot_cli.characters.reference import page_for

    page = page_for(paper_protocol)
    wm = refs["田"].waypoints_m(page)
    assert wm.unit == "m"
    xy = wm.concatenated()
    half = page.char_box_m / 2
    assert np.abs(xy - np.array(page.centre_m)).max() <= half
    np.testing.assert_allclose(page.to_pixels(xy), refs["田"].waypoints.concatenated(),
                               atol=1e-9)
    with pytest.raises(ConfigError, match="image_size"):
        refs["田"].waypoints_m(Page(256, 0.2, (0.0, 0.0), (0.35, 0.35)))


def test_unknown_character_is_a_one_line_error_naming_it(char_source):
    with pytest.raises(DataError) as e:
        load_reference("犬", char_source)
    assert "犬" in str(e.value) and "\n" not in str(e.value)


def test_extracted_waypoints_match_the_medians(refs):
    checks = [c for ref in refs.values() for c in check_reference(ref, 1.0, 4.0)]
    assert len(checks) == 45
    assert all(c.direction_right for c in checks)
    failed = {(c.char, c.stroke) for c in checks if not c.passed}
    assert failed == KNOWN_DATA_QUIRKS
    others = [c for c in checks if (c.char, c.stroke) not in KNOWN_DATA_QUIRKS]
    assert np.mean([c.mean_step_px for c in checks]) < 0.7
    assert max(c.mean_step_px for c in others) <= 1.0
    assert max(c.max_deviation_px for c in others) <= 4.0


def test_guo_hall_is_at_least_as_accurate_as_zhang_suen_on_the_study_set(refs, char_source):
    from teachingbot_cli.characters.config import ExtractionConfig

    zs = ExtractionConfig(thinning="zhang_suen")
    gh_dev = [c.max_deviation_px for ref in refs.values() for c in check_reference(ref)]
    zs_dev = [c.max_deviation_px for ch in refs
              for c in check_reference(load_reference(ch, char_source, extraction=zs))]
    assert np.mean(gh_dev) <= np.mean(zs_dev)


def gb2312_level1() -> list[str]:
    """The 3,755 level-1 hanzi of GB2312: rows 0xB0–0xD7, cells 0xA1–0xFE (0xD7FA–FE empty)."""
    out = []
    for hi in range(0xB0, 0xD8):
        for lo in range(0xA1, 0xFF):
            if hi == 0xD7 and lo > 0xF9:
                continue
            out.append(bytes([hi, lo]).decode("gb2312"))
    return out


@pytest.mark.slow
def test_directions_right_on_random_gb2312_level1_characters():
    """Random level-1 characters from the full data; the direction rules were set on two other
    samples (seeds 11 and 12 in docs/characters.md), this one (seed 2024) only checks them."""
    import random

    from teachingbot_cli.characters.source import open_source

    chars = gb2312_level1()
    assert len(chars) == 3755
    sample = random.Random(2024).sample(chars, 300)
    src = open_source()
    checks = [c for ch in sample for c in check_reference(load_reference(ch, src))]
    right = np.mean([c.direction_right for c in checks])
    means = np.array([c.mean_step_px for c in checks if c.direction_right])
    print(f"{len(checks)} strokes of 300 characters: {right:.2%} directions right, "
          f"DTW per step mean {means.mean():.2f} px, median {np.median(means):.2f} px")
    assert right >= 0.98
    assert np.median(means) < 1.0
