"""One writing: the image (anti-aliased ink in the character box), the pen path and its timing."""

from __future__ import annotations

import numpy as np
import pytest

from teachingbot_cli.characters.page import Page
from teachingbot_cli.characters.types import PenPath
from teachingbot_cli.learner.ink import render
from teachingbot_cli.learner.motor import minimum_jerk
from tests.learner.conftest import request


def test_a_writing_is_an_image_of_the_box_and_a_pen_path(make_learner, paper_protocol):
    lr = make_learner("P1-1")
    w = lr.write(request("P1-1", "木"))
    s = paper_protocol.characters.image_size
    assert w.image.dtype == np.uint8 and w.image.shape == (s, s)
    assert np.median(w.image) >= 240                     # white paper
    assert w.image.min() < 60                              # dark ink
    grey = (w.image > 80) & (w.image < 200)
    assert grey.sum() > 0.2 * (w.image < 80).sum()         # anti-aliased edges
    assert len(w.pen_path) == 4
    for st in w.pen_path.strokes:
        assert st.shape[1] == 3 and np.all(np.diff(st[:, 0]) > 0)
    starts = [st[0, 0] for st in w.pen_path.strokes]
    ends = [st[-1, 0] for st in w.pen_path.strokes]
    assert all(e < s2 for e, s2 in zip(ends[:-1], starts[1:], strict=True))   # pen-up gaps
    assert w.duration_s == pytest.approx(ends[-1] - starts[0])


def test_ink_lies_on_the_pen_path(make_learner):
    lr = make_learner("P2-1")
    w = lr.write(request("P2-1", "口"))
    uv = np.concatenate([lr.page.to_pixels(st[:, 1:3]) for st in w.pen_path.strokes])
    rows, cols = np.nonzero(w.image < 100)
    centres = np.column_stack([cols + 0.5, rows + 0.5])
    d = np.min(np.linalg.norm(centres[:, None, :] - uv[None, ::5, :], axis=2), axis=1)
    half_width_px = lr.params.render.pen_width_m / lr.page.metres_per_pixel / 2
    assert np.percentile(d, 99) <= half_width_px + 1.0


def test_rendered_ink_mass_is_length_times_width_and_centred():
    """A straight 60 px line 3 px wide: darkness integrates to 60 × 3 + the round caps π·1.5²,
    its cross-section to 3 px, and its centroid is the line's centre."""
    from teachingbot_cli.learner.config import RenderParams

    page = Page(128, 0.2, (0.0, 0.0), (0.35, 0.35))
    mpp = page.metres_per_pixel
    p = RenderParams(pen_width_m=3 * mpp, ink_darkness=255, paper_noise_sd=0.0, supersample=8)
    uv = np.column_stack([np.linspace(30.3, 90.3, 50), np.full(50, 64.2)])
    xy = page.to_metres(uv)
    img = render(PenPath((np.column_stack([np.linspace(0, 1, 50), xy]),)), page, p)
    ink = (255.0 - img) / 255.0
    caps = np.pi * 1.5**2
    assert ink.sum() == pytest.approx(60 * 3 + caps, rel=0.01)
    assert ink[:, 60].sum() == pytest.approx(3.0, abs=0.02)
    rows, cols = np.indices(img.shape)
    assert (ink * (cols + 0.5)).sum() / ink.sum() == pytest.approx(60.3, abs=0.1)
    assert (ink * (rows + 0.5)).sum() / ink.sum() == pytest.approx(64.2, abs=0.1)


def test_speed_profile_is_bell_shaped(make_learner):
    lr = make_learner("P2-1", overrides={"motor": {"curvature_slowdown": 0.0}})
    w = lr.write(request("P2-1", "一"))
    st = w.pen_path.strokes[0]
    speed = np.linalg.norm(np.gradient(st[:, 1:3], st[:, 0], axis=0), axis=1)
    tau = (st[:, 0] - st[0, 0]) / (st[-1, 0] - st[0, 0])
    peak = speed.max()
    assert 0.35 < tau[np.argmax(speed)] < 0.65
    assert speed[0] < 0.05 * peak and speed[-1] < 0.05 * peak
    # minimum jerk: the arc length covered follows 10τ³ − 15τ⁴ + 6τ⁵
    s = np.concatenate([[0], np.cumsum(np.linalg.norm(np.diff(st[:, 1:3], axis=0), axis=1))])
    assert np.max(np.abs(s / s[-1] - minimum_jerk(tau))) < 0.02


def test_the_pen_slows_in_a_corner():
    """An L (5 cm, rounded 90° corner, 5 cm): with the curvature term the pen crosses the
    corner more slowly than without it, and the straight legs faster."""
    from teachingbot_cli.learner.geometry import resample, smooth
    from teachingbot_cli.learner.motor import at_phase, phase_of_time

    corner = smooth(np.array([[0.0, 0.0], [0.05, 0.0], [0.05, 0.05]]), 0.003, 400)
    tau = np.linspace(0, 1, 2001)

    def speed_at_corner(c):
        xy = at_phase(resample(corner, 400), phase_of_time(corner, tau, c))
        v = np.linalg.norm(np.gradient(xy, tau, axis=0), axis=1)
        i = np.argmin(np.linalg.norm(xy - [0.05, 0.0], axis=1))
        return v[i], v[np.argmin(np.abs(tau - 0.25))]

    plain_corner, plain_leg = speed_at_corner(0.0)
    slow_corner, slow_leg = speed_at_corner(2.0)
    assert slow_corner < 0.7 * plain_corner
    assert slow_leg > plain_leg


def test_durations_are_a_few_seconds_longer_for_novices_and_longer_characters(make_learner):
    def pen_down(pid, char):
        lr = make_learner(pid)
        ws = [lr.write(request(pid, char, trial=k)) for k in range(3)]
        return np.mean([sum(st[-1, 0] - st[0, 0] for st in w.pen_path.strokes) for w in ws])

    t0_mu, t2_mu = pen_down("P0-1", "木"), pen_down("P2-1", "木")
    assert 1.0 < t2_mu < t0_mu < 15.0
    assert pen_down("P1-1", "一") < pen_down("P1-1", "木")


def test_looking_at_the_model_moves_the_layout_toward_it(make_learner):
    """FC practice: the writing made while seeing the model is closer to it in layout."""
    from tests.learner.scripted import m1

    lr_a, lr_b = make_learner("P0-2"), make_learner("P0-2")
    model = lr_a.character("田").model
    blind = [m1([s[:, 1:] for s in lr_a.produce("田", f"k{k}").pen_path.strokes], model)
             for k in range(4)]
    seeing = [m1([s[:, 1:] for s in lr_b.produce("田", f"k{k}", True).pen_path.strokes], model)
              for k in range(4)]
    assert np.mean(seeing) < 0.95 * np.mean(blind)


def test_a_request_for_another_participant_is_refused(make_learner):
    from teachingbot_cli.errors import DataError

    with pytest.raises(DataError, match="for participant P0-2"):
        make_learner("P0-1").write(request("P0-2", "木"))


def _whole_canvas_render(path, page, p, ss, noise_seed):
    """The plain expression on the whole canvas: the oracle for ``render``."""
    import cv2

    size = page.image_size
    line = np.full((size * ss, size * ss), 255, dtype=np.uint8)
    for st in path.strokes:
        pts = np.round(page.to_pixels(st[:, 1:3]) * ss * 16 - 8).astype(np.int32)
        pts = np.repeat(pts, 2, axis=0) if len(pts) == 1 else pts
        cv2.polylines(line, [pts.reshape(-1, 1, 2)], False, 0, 1, lineType=cv2.LINE_8, shift=4)
    dist = cv2.distanceTransform(line, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    radius = 0.5 * p.pen_width_m / page.metres_per_pixel * ss
    cover = np.clip(radius - dist + 0.5, 0.0, 1.0)
    assert cover.dtype == np.float32
    cover = cv2.resize(cover, (size, size), interpolation=cv2.INTER_AREA).astype(float)
    img = 255.0 - p.ink_darkness * cover
    img = img + np.random.default_rng(noise_seed).normal(0.0, p.paper_noise_sd, (size, size))
    return np.clip(np.round(img), 0, 255).astype(np.uint8)


@pytest.mark.parametrize("seed, ss, width_m, spread", [
    (4, 3, 0.007, 0.02), (5, 4, 0.002, 0.05), (6, 1, 0.012, 0.03), (7, 2, 0.004, 0.2)])
def test_rendered_coverage_is_the_clipped_distance_in_float32(seed, ss, width_m, spread):
    """The image is clip(w/2 − d + ½, 0, 1) of OpenCV's exact distance to the centre line, in
    float32, area-averaged, darkened and noised: bit for bit the plain expression on the whole
    canvas, although ``render`` takes the distances only around each stroke — also with strokes
    that cross each other, dots, and strokes running off the box (the widest spread)."""
    from teachingbot_cli.learner.config import RenderParams

    page = Page(64, 0.2, (0.0, 0.0), (0.35, 0.35))
    p = RenderParams(pen_width_m=width_m, ink_darkness=200, paper_noise_sd=2.0, supersample=ss)
    rng = np.random.default_rng(seed)
    path = PenPath(tuple(np.column_stack([np.linspace(0, 1, m),
                                          rng.uniform(-0.05, 0.05, 2)
                                          + np.cumsum(rng.normal(0, spread, (m, 2)), axis=0)])
                         for m in (12, 1, 30, 7, 2)))
    want = _whole_canvas_render(path, page, p, ss, 9)
    assert (want < 255).any() and (want == 255).any()
    assert np.array_equal(render(path, page, p, np.random.default_rng(9)), want)
