"""Learner-image segmentation against the truth of known distortions of the data's outlines."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from teachingbot_cli import dtw
from teachingbot_cli.characters import register
from teachingbot_cli.characters.distort import Distortion, photograph
from teachingbot_cli.characters.segment import extract_writing, to_grey
from teachingbot_cli.errors import DataError

STUDY = "一乙丨二十人大口山王木日田白目"
STROKES = dict(zip(STUDY, (1, 1, 1, 2, 2, 2, 3, 3, 3, 4, 4, 4, 5, 5, 5), strict=True))


def _within(writing, truth_strokes, limit_px=4.0):
    """Per stroke: True if found/doubtful and within ``limit_px`` DTW per step of the truth."""
    out = []
    for w, t, s in zip(writing.waypoints, truth_strokes, writing.statuses, strict=True):
        out.append(s.status != "missing" and dtw.align(w, t).mean_step <= limit_px)
    return out


def test_distorted_renders_are_segmented_within_4px(refs):
    """Rotation ±8°, scale 0.85–1.05 (±5 % anisotropy), shear ±0.12, shift ±4 px, elastic
    ±3 px, thickness −1/0/+1 px: ≥ 97 % of strokes within 4 px DTW per step of the equally
    distorted medians, and nearly all of them reported found."""
    rng = np.random.default_rng(20240611)
    hits, found, total = 0, 0, 0
    for ref in refs.values():
        for _ in range(4):
            d = Distortion.random(rng, 128)
            writing = extract_writing(d.render(ref.data), ref)
            assert writing.waypoints.counts == ref.counts
            ok = _within(writing, [d(m) for m in ref.medians_px])
            hits += sum(ok)
            found += sum(s.status == "found" for s in writing.statuses)
            total += len(ok)
    assert total == 180
    assert hits / total >= 0.97
    assert found / total >= 0.95


@pytest.mark.parametrize("c", STUDY)
def test_an_undistorted_render_gives_back_the_reference(refs, c):
    ref = refs[c]
    writing = extract_writing(ref.image, ref)
    assert writing.ok, (c, writing.statuses)
    for w, r in zip(writing.waypoints, ref.waypoints, strict=True):
        assert dtw.align(w, r).mean_step < 1.0, c


ERASED = [(c, k) for c in STUDY for k in range(STROKES[c]) if STROKES[c] >= 2]


@pytest.mark.parametrize("c, erased", ERASED)
def test_an_erased_stroke_is_flagged(refs, c, erased):
    ref = refs[c]
    assert ref.n_strokes == STROKES[c]
    rng = np.random.default_rng((5, STUDY.index(c), erased))
    d = Distortion.random(rng, 128)
    keep = [k for k in range(ref.n_strokes) if k != erased]
    writing = extract_writing(d.render(ref.data, keep), ref)
    assert not writing.ok, (c, erased)
    assert writing.statuses[erased].status != "found", (c, erased)
    assert writing.statuses[erased].reason, (c, erased)
    if writing.statuses[erased].status == "missing":
        assert np.isnan(writing.waypoints[erased]).all()


@pytest.mark.parametrize("c", ["十", "口", "大", "木", "目"])
def test_an_extra_stroke_is_flagged(refs, c):
    """A stroke that is not in the character: a bar across an empty part of the box."""
    ref = refs[c]
    img = ref.image.copy()
    ink = img < 128
    # the emptiest 40×12 px strip of the box gets a bar
    best, where = None, None
    for v in range(8, 116, 4):
        for u in range(4, 84, 4):
            n = ink[v:v + 12, u:u + 44].sum()
            if best is None or n < best:
                best, where = n, (u, v)
    u, v = where
    cv2.line(img, (u + 2, v + 6), (u + 42, v + 4), 0, 6, cv2.LINE_AA)
    writing = extract_writing(img, ref)
    assert not writing.ok, c
    assert writing.issues, c
    assert any(s.status != "found" for s in writing.statuses), c


def test_a_photo_with_uneven_light_is_normalised_by_its_ink_box(refs):
    rng = np.random.default_rng(11)
    hits = total = 0
    for c in ("乙", "十", "口", "王", "木", "田", "目"):
        ref = refs[c]
        d = Distortion.random(rng, 128)
        img = d.render(ref.data)
        scale, offset = 2.5, (60, 40)
        photo = photograph(img, rng, scale=scale, offset=offset, gradient=0.5)
        writing = extract_writing(photo, ref, frame="ink")
        assert writing.binarisation == "adaptive"
        # independent expectation of the normalisation: the render's ink box, enlarged and
        # placed as the photo was made, scaled onto the reference's ink box
        rows, cols = np.nonzero(img < 128)
        u0, u1 = cols.min() * scale + offset[0], (cols.max() + 1) * scale + offset[0]
        v0, v1 = rows.min() * scale + offset[1], (rows.max() + 1) * scale + offset[1]
        r0, q0, r1, q1 = ref.ink_bbox()
        s = min((r1 - r0) / (u1 - u0), (q1 - q0) / (v1 - v0))
        assert writing.transform[0, 0] == pytest.approx(s, rel=0.03), c
        truth = [register.apply(writing.transform, d(m) * scale + np.array(offset))
                 for m in ref.medians_px]
        ok = _within(writing, truth)
        hits += sum(ok)
        total += len(ok)
    assert hits / total >= 0.97


def test_otsu_for_an_evenly_lit_scan_and_adaptive_needed_for_a_gradient(refs):
    ref = refs["田"]
    rng = np.random.default_rng(3)
    even = photograph(ref.image, rng, gradient=0.0, specks=0)
    assert extract_writing(even, ref, frame="ink").binarisation == "otsu"
    uneven = photograph(ref.image, rng, gradient=0.7, ink=0.45, specks=0)
    grey = to_grey(uneven)
    t, _ = cv2.threshold(uneven, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    otsu_ink = grey <= t / 255
    # a global threshold takes the dark side of the paper for ink …
    assert otsu_ink[:, -60:].mean() > 0.5
    # … the adaptive one does not, and the writing is still read
    writing = extract_writing(uneven, ref, frame="ink")
    assert writing.binarisation == "adaptive"
    assert writing.ok, writing.statuses


@pytest.fixture(scope="module")
def grey_writing(refs):
    """A distorted 木 as an 8-bit grey image and its writing."""
    ref = refs["木"]
    grey = Distortion.random(np.random.default_rng(8), 128).render(ref.data)
    return grey, extract_writing(grey, ref)


def _bgra_3x(grey):
    big = cv2.resize(grey, (384, 384), interpolation=cv2.INTER_CUBIC)
    bgra = np.dstack([big, big, big, np.full_like(big, 255)])
    bgra[..., 3] = 255 - big  # ink opaque, paper transparent
    bgra[..., :3] = 0  # colour under transparent pixels must not matter
    return bgra


VARIANTS = {
    "uint16": lambda g: g.astype(np.uint16) * 257,
    "bgr": lambda g: np.dstack([g, g, g]),
    "grey+1": lambda g: g[..., None],
    "float": lambda g: g / 255.0,
    "bgra 3x": _bgra_3x,
}


@pytest.mark.parametrize("name", VARIANTS)
def test_bit_depths_and_channels_give_the_same_writing(refs, grey_writing, name):
    grey, base = grey_writing
    w = extract_writing(VARIANTS[name](grey), refs["木"])
    assert w.ok, name
    for a, b in zip(w.waypoints, base.waypoints, strict=True):
        assert dtw.align(a, b).mean_step < 0.6, name


@pytest.mark.parametrize("c", ["乙", "口", "田"])
def test_thin_pen_lines_on_a_large_scan_are_found(refs, c):
    """A 2048 px scan of a ball-pen writing (4 px lines = 0.25 px at 128) is thickened before
    down-sampling, not lost."""
    ref = refs[c]
    img = np.full((2048, 2048), 255, np.uint8)
    for m in ref.medians_px:
        pts = np.round((m * 16 - 0.5) * 16).astype(np.int32)
        cv2.polylines(img, [pts.reshape(-1, 1, 2)], False, 0, 4, cv2.LINE_AA, shift=4)
    writing = extract_writing(img, ref)
    assert writing.ok, (c, writing.statuses)
    assert all(_within(writing, list(ref.medians_px), 1.5)), c


def _blank_pages():
    rng = np.random.default_rng(1)
    specks = np.full((400, 400), 245, np.uint8)
    for _ in range(12):  # dust: each blob is all there is, so no share-of-ink rule drops it
        cv2.circle(specks, (int(rng.uniform(0, 400)), int(rng.uniform(0, 400))), 1, 40, -1)
    return {
        "white": np.full((128, 128), 255, np.uint8),
        "grey noise": np.clip(rng.normal(200, 6, (300, 300)), 0, 255).astype(np.uint8),
        "gradient": np.tile(np.linspace(120, 250, 256), (256, 1)).astype(np.uint8),
        "specks": specks,
    }


@pytest.mark.parametrize("name", ["white", "grey noise", "gradient", "specks"])
@pytest.mark.parametrize("frame", ["box", "ink"])
def test_a_blank_page_is_no_ink_with_every_stroke_missing(refs, name, frame):
    image = _blank_pages()[name]
    if frame == "box" and image.shape[0] != image.shape[1]:
        pytest.skip("the box frame needs a square image")
    w = extract_writing(image, refs["口"], frame=frame)
    assert w.no_ink and w.status == "no_ink" and not w.ok
    assert [s.status for s in w.statuses] == ["missing"] * 3
    assert all("retake" in s.reason for s in w.statuses)
    assert all(np.isnan(s).all() for s in w.waypoints)


@pytest.mark.parametrize("name", ["black", "tiny"])
def test_images_that_cannot_hold_a_writing_are_one_line_errors(refs, name):
    images = {
        "black": np.zeros((128, 128), np.uint8),
        "tiny": np.zeros((4, 4), np.uint8),
    }
    with pytest.raises(DataError) as e:
        extract_writing(images[name], refs["木"])
    assert "\n" not in str(e.value)


def test_box_frame_refuses_a_non_square_image(refs):
    img = np.full((128, 200), 255, np.uint8)
    img[60:68, 20:180] = 0
    with pytest.raises(DataError, match="frame 'ink'"):
        extract_writing(img, refs["一"], frame="box")
    assert extract_writing(img, refs["一"], frame="ink").ok


def test_node_distances_from_the_first_half_and_the_rest_are_the_whole_strokes():
    """The path search's node-to-stroke distances, made from the entry costs' distances to
    the stroke's first half and those to the rest, are ``nearest_distances`` to the whole
    resampled stroke, bit for bit (short, degenerate and NaN strokes, no nodes)."""
    from teachingbot_cli.characters import segment, skeleton

    rng = np.random.default_rng(3)
    for k in range(60):
        uv = np.round(rng.uniform(0, 128, (int(rng.integers(0, 300)), 2))) + 0.5
        pts = np.cumsum(rng.normal(0, 3, (int(rng.integers(2, 30)), 2)), axis=0) + 64
        if k % 10 == 0:
            pts[:] = pts[0]
        dense = skeleton.resample(pts, max(int(skeleton.polyline_length(pts) * 2), 2))
        if k % 7 == 0:
            dense[-1] = np.nan
        got = segment._node_distances(uv, dense, segment._first_half(uv, dense))
        assert np.array_equal(got, skeleton.nearest_distances(uv, dense), equal_nan=True)


def test_the_compiled_stroke_distances_are_the_numpy_functions_bit_for_bit():
    """Where numba is loaded the path search takes its node distances and entry costs from
    one compiled pass (``stroke_kernel``); they must be those of ``_first_half``,
    ``_node_distances`` and ``_entry_costs``, bit for bit: nodes on pixel centres (many
    equal distances), strokes long, short and of one point repeated, no nodes, reaches that
    take in no node, every one, or one exactly at the reach."""
    import numba

    if numba.config.DISABLE_JIT:
        pytest.skip("numba's JIT is disabled (NUMBA_DISABLE_JIT): no compiled loops to compare")
    from teachingbot_cli.characters import segment, skeleton, stroke_kernel

    rng = np.random.default_rng(5)
    for k in range(80):
        uv = np.round(rng.uniform(0, 128, (int(rng.integers(0, 300)), 2))) + 0.5
        pts = np.cumsum(rng.normal(0, 3, (int(rng.integers(2, 30)), 2)), axis=0) + 64
        if k % 4 == 0:
            pts = np.round(pts * 2) / 2  # on the half-pixel lattice: ties
        if k % 10 == 0:
            pts[:] = pts[0]
        reach = [0.0, 0.7, 6.0, 500.0][k % 4]
        dense = segment._dense(pts)
        if k % 5 == 1 and len(uv):  # a node exactly at the reach of the stroke's start
            reach = float(skeleton.pairwise_distances(uv[:1], dense[:1])[0, 0])
        first = segment._first_half(uv, dense)
        want_node = segment._node_distances(uv, dense, first)
        want_near, want_cost = segment._entry_costs(uv, pts, reach, dense, first)
        node, near, cost = segment._compiled_distances(stroke_kernel, uv, dense, reach, True)
        assert np.array_equal(node, want_node), k
        assert np.array_equal(near, want_near) and near.dtype == want_near.dtype, k
        assert np.array_equal(cost, want_cost), k
        none, near_only, cost_only = segment._compiled_distances(stroke_kernel, uv, dense,
                                                                 reach, False)
        assert len(none) == 0
        assert np.array_equal(near_only, want_near) and np.array_equal(cost_only, want_cost)


def test_writings_are_the_same_with_the_compiled_stroke_search_or_without(refs, monkeypatch):
    """The whole segmentation of distorted renders is the same, bit for bit, with the path
    search's compiled distances (numba loaded) or numpy's."""
    import numba

    if numba.config.DISABLE_JIT:
        pytest.skip("numba's JIT is disabled (NUMBA_DISABLE_JIT): no compiled loops to compare")
    from teachingbot_cli.characters import segment

    assert segment._compiled() is not None
    rng = np.random.default_rng(17)
    images = [(Distortion.random(rng, 128).render(ref.data), ref)
              for ref in refs.values() for _ in range(2)]

    def run():
        return [extract_writing(img, ref) for img, ref in images]

    compiled = run()
    monkeypatch.setattr(segment, "_compiled", lambda: None)
    plain = run()
    for a, b in zip(compiled, plain, strict=True):
        assert a.statuses == b.statuses
        assert a.issues == b.issues and a.unexplained_px == b.unexplained_px
        for wa, wb in zip(a.waypoints, b.waypoints, strict=True):
            assert np.array_equal(wa, wb, equal_nan=True)
