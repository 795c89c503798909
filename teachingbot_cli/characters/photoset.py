"""A generated test set: scans and phone photos of written practice sheets, with their truth.

Every case is made from first principles, with nothing of the detector in it: a learner's
writing (the data's medians, distorted as a learner would — :class:`~.distort.Distortion`)
is written by a simulated pen onto a printed sheet, the sheet lies on a desk, and a camera or a
scanner takes its picture:

- **pen** (:class:`Pen`): felt-tip, ballpoint, brush pen or pencil; width 0.6–5 mm, varying with
  pressure along the stroke, a heavier blot where it lands; ink colour (black, blue, dark blue,
  graphite) and darkness; ink texture (grain, streaks); a *dry* pen drops out over stretches of
  1–6 mm; strokes that cross absorb twice.
- **paper**: this project's sheet (markers, QR label, box border, optional 田/米 grid) or, without
  markers, a plain printed box, red, green or (photocopied) grey 田字格/米字格 practice paper,
  lined or squared paper in light blue or grey, or blank paper; off-white tints, fibre
  texture, dust specks.
- **scene**: the page on a desk (wood grain, cloth, laminate, dark or light surfaces, clutter),
  seen by a pinhole camera with tilt, roll and distance drawn per case, a slightly bent page
  and lens distortion (so no homography is exact); light falling off across the picture,
  vignetting, colour casts, soft shadows of a hand or phone, glare; focus and motion blur,
  sensor noise, JPEG at quality 50–90, and photos turned by 90° or 180° (no EXIF).
- **scanner**: the page on the glass, a few degrees askew, under an even light; 100–200 dpi,
  colour or grey, the lid around it.

Families (each with and without markers): ``scan``; ``photo`` (a careful phone photo);
``hard`` (steep angles, strong shadows, blur, noise, JPEG 50–65, grid paper, dry and faint pens,
small writing in a large photo, turned photos). Kinds: ``normal``, ``blank``, ``missing`` (one
stroke left out), ``extra`` (a stroke that is not in the character).

The truth of each case is the pen's centre line of every stroke it drew, in the box's S×S
pixel frame, and the same points carried through the whole forward map into image pixels.
:func:`score` compares an extraction with it by DTW per step after resampling both in arc
length to the reference's per-stroke counts.

The generator's ranges were set from what phones and scanners produce, before the detector was
tuned; the benchmark and the slow test report a development seed set and a held-out one.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from teachingbot_cli.characters import render, sheet, skeleton
from teachingbot_cli.characters.distort import Distortion
from teachingbot_cli.characters.source import CharacterData

Family = Literal["scan", "photo", "hard"]
Kind = Literal["normal", "blank", "missing", "extra"]
FAMILIES: tuple[Family, ...] = ("scan", "photo", "hard")
KINDS: tuple[Kind, ...] = ("normal", "blank", "missing", "extra")
DEV_SEEDS = range(0, 1000)
HELD_OUT_SEEDS = range(100_000, 101_000)


@dataclass(frozen=True)
class CaseSpec:
    family: Family
    markers: bool
    char: str
    kind: Kind
    seed: int

    @property
    def name(self) -> str:
        m = "markers" if self.markers else "plain"
        return f"{self.family}-{m}-U{ord(self.char):04X}-{self.kind}-{self.seed}"


@dataclass(frozen=True)
class Pen:
    kind: str
    width_mm: float
    colour_bgr: tuple[float, float, float]  # of the ink at full darkness, 0–255
    darkness: float  # 0..1: how much light full ink absorbs
    dry: float  # share of the stroke length the pen skips
    texture: float  # 0..1 strength of ink grain / streaks


@dataclass
class Synthetic:
    """One generated picture and its truth."""

    spec: CaseSpec
    image: np.ndarray  # BGR or grey uint8, as decoded from the JPEG/PNG file
    encoded: bytes  # the file as written (JPEG or PNG)
    suffix: str  # ".jpg" or ".png"
    truth_box: list[np.ndarray | None]  # per reference stroke, pen centre line in box px (S)
    truth_image: list[np.ndarray | None]  # the same in image pixels
    extra_box: np.ndarray | None  # the extra stroke's centre line (box px), if any
    params: dict = field(default_factory=dict)
    box_corners_image: np.ndarray | None = None  # the box's corners in the image (truth)
    page_corners_image: np.ndarray | None = None  # the page's corners in the image (truth)


# --------------------------------------------------------------------------- choices

def _pick(rng: np.random.Generator, options, p=None):
    return options[int(rng.choice(len(options), p=p))]


def choose_pen(rng: np.random.Generator, family: Family, box_mm: float, small: bool) -> Pen:
    kinds = ("felt", "ball", "brush", "pencil")
    p = {"scan": (0.5, 0.25, 0.15, 0.1), "photo": (0.5, 0.25, 0.15, 0.1),
         "hard": (0.35, 0.3, 0.1, 0.25)}[family]
    kind = _pick(rng, kinds, p)
    scale = box_mm / 200.0
    width = {"felt": rng.uniform(1.6, 4.5), "ball": rng.uniform(0.6, 1.0),
             "brush": rng.uniform(2.5, 5.0), "pencil": rng.uniform(0.7, 1.3)}[kind]
    width *= max(scale, 0.25) if kind in ("felt", "brush") else 1.0
    if small and kind in ("felt", "brush"):
        width *= 0.6
    colours = {"black": (35, 30, 30), "blue": (150, 70, 25), "darkblue": (95, 40, 20),
               "graphite": (80, 78, 76)}
    colour = "graphite" if kind == "pencil" else _pick(rng, ("black", "blue", "darkblue"))
    darkness = {"felt": rng.uniform(0.8, 0.95), "ball": rng.uniform(0.6, 0.9),
                "brush": rng.uniform(0.85, 0.97), "pencil": rng.uniform(0.35, 0.6)}[kind]
    dry_p = {"scan": 0.15, "photo": 0.2, "hard": 0.45}[family]
    dry = float(rng.uniform(0.05, 0.2)) if rng.random() < dry_p and kind != "pencil" else 0.0
    texture = float(rng.uniform(0.1, 0.35) if kind != "pencil" else rng.uniform(0.3, 0.6))
    if family == "hard" and rng.random() < 0.2:  # faint
        darkness *= 0.6
    return Pen(kind, float(width), tuple(float(c) for c in colours[colour]), float(darkness),
               dry, texture)


# --------------------------------------------------------------------------- writing

def writing_strokes(data: CharacterData, size: int, rng: np.random.Generator,
                    small: bool) -> list[np.ndarray]:
    """The learner's centre lines in box px (S): medians, distorted as a learner writes, and
    shrunk to 35–60 % about a point of the box for a small writing."""
    d = Distortion.random(rng, size, thickness=False)
    strokes = [d(render.data_to_pixels(m, size)) for m in data.medians]
    if small:
        k = float(rng.uniform(0.35, 0.6))
        pts = np.concatenate(strokes)
        c = (pts.min(axis=0) + pts.max(axis=0)) / 2
        half = (pts.max(axis=0) - pts.min(axis=0)) / 2 * k
        lo, hi = half + 4, size - half - 4
        target = np.array([rng.uniform(lo[0], max(lo[0], hi[0])),
                           rng.uniform(lo[1], max(lo[1], hi[1]))])
        strokes = [(s - c) * k + target for s in strokes]
    return [skeleton.resample(s, max(int(skeleton.polyline_length(s) * 4), 8)) for s in strokes]


def extra_stroke(strokes: list[np.ndarray], size: int, rng: np.random.Generator) -> np.ndarray:
    """A stroke that is not in the character, in the emptiest part of the box: a bar or a
    gentle curve 25–40 % of the box long, as far as possible from the drawn strokes."""
    pts = np.concatenate(strokes)
    best, best_d = None, -1.0
    for _ in range(60):
        length = rng.uniform(0.25, 0.4) * size
        ang = rng.uniform(0, np.pi)
        c = rng.uniform(0.15 * size, 0.85 * size, 2)
        d = np.array([np.cos(ang), np.sin(ang)]) * length / 2
        bend = rng.uniform(-0.1, 0.1) * length
        t = np.linspace(-1, 1, 40)[:, None]
        normal = np.array([-d[1], d[0]]) / (np.linalg.norm(d) + 1e-9)
        line = c + t * d + (1 - t ** 2) * bend * normal
        if line.min() < 0.06 * size or line.max() > 0.94 * size:
            continue
        dist = float(skeleton.nearest_distances(line, pts).min())
        if dist > best_d:
            best, best_d = line, dist
    assert best is not None
    return best


def _stroke_profile(n: int, rng: np.random.Generator, pen: Pen, length_mm: float
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Width factor and ink factor along a stroke of ``n`` samples."""
    s = np.linspace(0, 1, n)
    waves = sum(rng.uniform(-1, 1) * np.sin(2 * np.pi * (rng.uniform(0.5, 3) * s + rng.uniform(0, 1)))
                for _ in range(3)) / 3
    width = 1.0 + 0.12 * waves
    width *= 1.0 + 0.25 * np.exp(-s * length_mm / max(1.5 * pen.width_mm, 1e-3))  # landing blot
    if pen.kind == "brush":
        width *= 0.55 + 0.45 * np.clip((1 - s) * 4, 0, 1) ** 0.5 + 0.2 * np.sin(np.pi * s)
    ink = np.ones(n)
    if pen.dry > 0:
        pos = 0.0
        while pos < length_mm:
            pos += 3.0 + rng.exponential(max(length_mm / 3, 4.0))  # ≥ 3 mm inked between
            gap = rng.uniform(1.0, 6.0)
            a, b = pos / length_mm, (pos + gap) / length_mm
            if b < 1 and rng.random() < pen.dry * 4:
                ink[(s >= a) & (s < b)] *= rng.uniform(0.0, 0.25)
            pos += gap
    return width, ink


def draw_writing(canvas_shape: tuple[int, int], strokes_px: list[np.ndarray], pen: Pen,
                 px_per_mm: float, rng: np.random.Generator) -> np.ndarray:
    """Ink coverage in [0, 1] (float32) of the strokes (canvas px, continuous frame)."""
    import cv2

    h, w = canvas_shape
    keep = np.ones((h, w), np.float32)  # light transmitted by all strokes
    for pts in strokes_px:
        length_mm = skeleton.polyline_length(pts) / px_per_mm
        dense = skeleton.resample(pts, max(int(skeleton.polyline_length(pts) * 3), 4))
        wf, inkf = _stroke_profile(len(dense), rng, pen, length_mm)
        radius = 0.5 * pen.width_mm * px_per_mm * wf
        pad = int(np.ceil(radius.max() + 3))
        x0 = max(int(np.floor(dense[:, 0].min())) - pad, 0)
        y0 = max(int(np.floor(dense[:, 1].min())) - pad, 0)
        x1 = min(int(np.ceil(dense[:, 0].max())) + pad, w)
        y1 = min(int(np.ceil(dense[:, 1].max())) + pad, h)
        if x1 <= x0 or y1 <= y0:
            continue
        local = np.full((y1 - y0, x1 - x0), 255, np.uint8)
        ij = np.floor(dense - [x0, y0]).astype(int)
        ok = (ij[:, 0] >= 0) & (ij[:, 1] >= 0) & (ij[:, 0] < x1 - x0) & (ij[:, 1] < y1 - y0)
        ij, rad, ink = ij[ok], radius[ok], inkf[ok]
        if len(ij) == 0:
            continue
        local[ij[:, 1], ij[:, 0]] = 0
        # 8-connect the centre line between samples
        cv2.polylines(local, [ij.reshape(-1, 1, 2).astype(np.int32)], False, 0, 1, cv2.LINE_8)
        dist, labels = cv2.distanceTransformWithLabels(local, cv2.DIST_L2, 5,
                                                       labelType=cv2.DIST_LABEL_PIXEL)
        zeros = np.argwhere(local == 0)  # label k ↔ zeros[k − 1] (raster order)
        from scipy.spatial import cKDTree

        _, idx = cKDTree(ij[:, ::-1] + 0.0).query(zeros + 0.0)
        r_px = np.r_[0.0, rad[idx]][labels]
        a_px = np.r_[0.0, ink[idx]][labels]
        cover = np.clip(r_px - dist + 0.5, 0.0, 1.0) * a_px
        if pen.texture > 0:
            grain = rng.normal(0, 1, cover.shape).astype(np.float32)
            grain = cv2.GaussianBlur(grain, (0, 0), max(0.6, 0.08 * pen.width_mm * px_per_mm))
            grain /= grain.std() + 1e-6
            cover = cover * np.clip(1 - pen.texture * 0.5 * (1 + grain), 0.15, 1.0)
        keep[y0:y1, x0:x1] *= (1.0 - pen.darkness * cover).astype(np.float32)
    return 1.0 - keep


# ----------------------------------------------------------------------------- paper

def paper_page(spec: CaseSpec, rng: np.random.Generator, box_mm: float, px_per_mm: float,
               participant: str, key: str, force: dict | None = None
               ) -> tuple[np.ndarray, tuple[float, float], dict]:
    """The printed page (BGR float32 in [0, 1]) and the box's top-left corner on it (mm)."""
    import cv2

    paper = _pick(rng, ("a4", "letter"), (0.7, 0.3))
    layout = sheet.sheet_layout(paper, box_mm)
    origin = layout.origins[0]
    info: dict = {"paper": paper}
    if spec.markers:
        grid = _pick(rng, ("none", "tian", "mi"), (0.6, 0.3, 0.1))
        grid = (force or {}).get("grid", grid)
        label = sheet.SheetLabel(participant, key, box_mm, 0)
        page = sheet.SheetPage(layout, (label,), header="TeachingBot practice sheet",
                               captions=(f"{participant} · U+{ord(spec.char):04X}",), grid=grid)
        img = sheet.render_page(page, px_per_mm).astype(np.float32) / 255.0
        info["sheet"] = f"markers, grid {grid}"
    else:
        w, h = sheet.PAPERS_MM[paper]
        W, H = int(round(w * px_per_mm)), int(round(h * px_per_mm))
        img = np.ones((H, W, 3), np.float32)
        p_kind = {"scan": (0.3, 0.3, 0.15, 0.25), "photo": (0.3, 0.3, 0.15, 0.25),
                  "hard": (0.2, 0.45, 0.15, 0.2)}[spec.family]
        kind = _pick(rng, ("box", "grid", "lined", "plain"), p_kind)
        kind = (force or {}).get("sheet", kind)
        info["sheet"] = kind
        if kind in ("box", "grid"):
            origin = (float(rng.uniform(4, w - box_mm - 4)) if w - box_mm > 8 else origin[0],
                      float(rng.uniform(15, h - box_mm - 15)))
        ox, oy = origin
        k = px_per_mm

        def line(a, b, colour, width_mm, dashed=False):
            p, q = np.array(a) * k, np.array(b) * k
            t = max(1, int(round(width_mm * k)))
            if dashed:
                n = max(int(np.linalg.norm(q - p) / (2.5 * k)), 1)
                for i in range(0, n, 2):
                    cv2.line(img, tuple(int(v) for v in p + (q - p) * i / n),
                             tuple(int(v) for v in p + (q - p) * min(i + 1, n) / n), colour, t,
                             cv2.LINE_AA)
            else:
                cv2.line(img, tuple(int(v) for v in p), tuple(int(v) for v in q), colour, t,
                         cv2.LINE_AA)

        if kind == "box":
            g = float(rng.uniform(0.0, 0.5))
            for a, b in (((ox, oy), (ox + box_mm, oy)), ((ox + box_mm, oy), (ox + box_mm, oy + box_mm)),
                         ((ox + box_mm, oy + box_mm), (ox, oy + box_mm)), ((ox, oy + box_mm), (ox, oy))):
                line(a, b, (g, g, g), rng.uniform(0.25, 0.6))
        elif kind == "grid":
            colour = _pick(rng, ((0.45, 0.45, 0.95), (0.5, 0.8, 0.45), (0.55, 0.55, 0.9),
                                 (0.45, 0.45, 0.45)), (0.35, 0.3, 0.15, 0.2))  # grey: photocopied
            style = _pick(rng, ("tian", "mi"))
            for a, b in (((ox, oy), (ox + box_mm, oy)), ((ox + box_mm, oy), (ox + box_mm, oy + box_mm)),
                         ((ox + box_mm, oy + box_mm), (ox, oy + box_mm)), ((ox, oy + box_mm), (ox, oy))):
                line(a, b, colour, rng.uniform(0.4, 0.9))
            dashed = bool(rng.random() < 0.6)
            inner = rng.uniform(0.2, 0.45)
            line((ox + box_mm / 2, oy), (ox + box_mm / 2, oy + box_mm), colour, inner, dashed)
            line((ox, oy + box_mm / 2), (ox + box_mm, oy + box_mm / 2), colour, inner, dashed)
            if style == "mi":
                line((ox, oy), (ox + box_mm, oy + box_mm), colour, inner, dashed)
                line((ox + box_mm, oy), (ox, oy + box_mm), colour, inner, dashed)
            info["sheet"] = f"grid {style}"
        elif kind == "lined":
            colour = _pick(rng, ((0.85, 0.7, 0.55), (0.62, 0.62, 0.62)), (0.7, 0.3))
            step = float(rng.uniform(6, 10))
            squared = rng.random() < 0.5
            y = 20.0
            while y < h - 8:
                line((0, y), (w, y), colour, 0.2)
                y += step
            if squared:
                x = 5.0
                while x < w:
                    line((x, 0), (x, h), colour, 0.2)
                    x += step
            else:
                line((25, 0), (25, h), (0.5, 0.5, 0.9), 0.3)
            info["sheet"] = "squared" if squared else "lined"
    # paper tint and fibre texture
    tint = np.array([rng.uniform(0.93, 1.0), rng.uniform(0.95, 1.0), rng.uniform(0.95, 1.0)],
                    np.float32)
    fibre = cv2.GaussianBlur(rng.normal(0, 1, img.shape[:2]).astype(np.float32), (0, 0), 1.2)
    img = img * tint * (1 + 0.012 * fibre[..., None] / (fibre.std() + 1e-6))
    return np.clip(img, 0, 1).astype(np.float32), origin, info


def _specks(img: np.ndarray, rng: np.random.Generator, px_per_mm: float, n: int) -> None:
    import cv2

    h, w = img.shape[:2]
    for _ in range(n):
        r = max(1, int(round(rng.uniform(0.1, 0.35) * px_per_mm)))
        g = float(rng.uniform(0.2, 0.7))
        cv2.circle(img, (int(rng.uniform(0, w)), int(rng.uniform(0, h))), r, (g, g, g), -1,
                   cv2.LINE_AA)


# ----------------------------------------------------------------------------- desk

def desk(shape: tuple[int, int], rng: np.random.Generator, family: Family) -> np.ndarray:
    """A desk surface (BGR float32 [0, 1]): wood, cloth, laminate, dark or light, clutter."""
    import cv2

    h, w = shape
    sh, sw = max(h // 4, 8), max(w // 4, 8)
    kinds = ("wood", "cloth", "laminate", "dark", "light")
    p = (0.35, 0.2, 0.2, 0.15, 0.1) if family != "hard" else (0.3, 0.2, 0.15, 0.1, 0.25)
    kind = _pick(rng, kinds, p)
    yy, xx = np.mgrid[0:sh, 0:sw].astype(np.float32)
    if kind == "wood":
        ang = rng.uniform(0, np.pi)
        u = xx * np.cos(ang) + yy * np.sin(ang)
        v = -xx * np.sin(ang) + yy * np.cos(ang)
        warp = cv2.GaussianBlur(rng.normal(0, 1, (sh, sw)).astype(np.float32), (0, 0), 8) * 40
        rings = np.sin((v + warp) / rng.uniform(3, 9) + 0.02 * u)
        base = np.array(_pick(rng, ((0.22, 0.38, 0.55), (0.15, 0.26, 0.42), (0.35, 0.5, 0.65))),
                        np.float32)
        tex = base * (1 + 0.18 * rings[..., None])
    elif kind == "cloth":
        base = np.array(_pick(rng, ((0.45, 0.3, 0.2), (0.3, 0.3, 0.32), (0.25, 0.35, 0.3))),
                        np.float32)
        n = rng.normal(0, 1, (sh, sw)).astype(np.float32)
        tex = base * (1 + 0.15 * n[..., None])
    elif kind == "laminate":
        base = np.array([rng.uniform(0.45, 0.6)] * 3, np.float32)
        n = cv2.GaussianBlur(rng.normal(0, 1, (sh, sw)).astype(np.float32), (0, 0), 1.5)
        tex = base * (1 + 0.2 * n[..., None])
    elif kind == "dark":
        base = np.array([rng.uniform(0.08, 0.2)] * 3, np.float32)
        n = rng.normal(0, 1, (sh, sw)).astype(np.float32)
        tex = base * (1 + 0.1 * n[..., None])
    else:  # light: a pale table, hard to tell from the paper
        base = np.array([rng.uniform(0.62, 0.78), rng.uniform(0.68, 0.82), rng.uniform(0.7, 0.85)],
                        np.float32)
        n = cv2.GaussianBlur(rng.normal(0, 1, (sh, sw)).astype(np.float32), (0, 0), 2)
        tex = base * (1 + 0.06 * n[..., None])
    tex = cv2.resize(np.clip(tex, 0, 1).astype(np.float32), (w, h), interpolation=cv2.INTER_LINEAR)
    for _ in range(int(rng.integers(0, 4))):  # clutter: a pen, a phone, a mug's edge
        colour = tuple(float(c) for c in rng.uniform(0.05, 0.8, 3))
        c = (int(rng.uniform(0, w)), int(rng.uniform(0, h)))
        axes = (int(rng.uniform(0.02, 0.15) * w), int(rng.uniform(0.005, 0.05) * w))
        cv2.ellipse(tex, c, axes, float(rng.uniform(0, 180)), 0, 360, colour, -1, cv2.LINE_AA)
    return np.ascontiguousarray(tex, dtype=np.float32)


# --------------------------------------------------------------------------- camera

def _rodrigues(axis: np.ndarray, angle: float) -> np.ndarray:
    import cv2

    r, _ = cv2.Rodrigues((axis / np.linalg.norm(axis) * angle).reshape(3, 1))
    return r


@dataclass(frozen=True)
class Camera:
    """Pinhole camera over the page plane (mm, x right, y down the page, z into the table)."""

    K: np.ndarray
    R: np.ndarray  # world → camera
    C: np.ndarray  # camera centre, world mm
    size: tuple[int, int]  # (width, height) px
    k1: float  # radial distortion

    def homography(self) -> np.ndarray:
        """Page mm (z = 0) → undistorted image px (continuous frame)."""
        t = -self.R @ self.C
        return self.K @ np.column_stack([self.R[:, 0], self.R[:, 1], t])

    def project(self, xy_mm: np.ndarray) -> np.ndarray:
        p = np.c_[xy_mm, np.ones(len(xy_mm))] @ self.homography().T
        uv = p[:, :2] / p[:, 2:3]
        return self.distort(uv)

    def distort(self, uv: np.ndarray) -> np.ndarray:
        if self.k1 == 0:
            return uv
        c = np.array(self.size, float) / 2
        f = self.K[0, 0]
        d = (uv - c) / f
        r2 = (d ** 2).sum(axis=1, keepdims=True)
        return c + d * (1 + self.k1 * r2) * f


def camera_for(page_mm: tuple[float, float], rng: np.random.Generator, family: Family,
               size: tuple[int, int], fill: float) -> Camera:
    w, h = page_mm
    W, H = size
    f = max(W, H) * rng.uniform(0.75, 1.0)
    K = np.array([[f, 0, W / 2], [0, f, H / 2], [0, 0, 1.0]])
    tilt = np.radians({"scan": 0.0, "photo": rng.uniform(3, 28), "hard": rng.uniform(18, 42)}[family])
    phi = rng.uniform(0, 2 * np.pi)
    roll = np.radians(rng.uniform(-12, 12) if family != "scan" else 0.0)
    if W > H:  # landscape frame: the portrait page is seen turned (or the phone held so)
        roll += np.pi / 2 * _pick(rng, (1, -1))
    m = _rodrigues(np.array([np.cos(phi), np.sin(phi), 0.0]), tilt) if tilt > 0 else np.eye(3)
    m = m @ np.array([[np.cos(roll), -np.sin(roll), 0], [np.sin(roll), np.cos(roll), 0], [0, 0, 1]])
    target = np.array([w / 2 + rng.uniform(-0.08, 0.08) * w, h / 2 + rng.uniform(-0.08, 0.08) * h, 0])
    forward = m[:, 2]
    k1 = float(rng.uniform(-0.04, 0.04)) if family != "scan" else 0.0
    d = 1000.0
    corners = np.array([[0, 0], [w, 0], [w, h], [0, h]], float)
    for _ in range(6):
        cam = Camera(K, m.T, target - d * forward, size, k1)
        uv = cam.project(corners)
        span = max((uv[:, 0].max() - uv[:, 0].min()) / W, (uv[:, 1].max() - uv[:, 1].min()) / H)
        d *= span / fill
    cam = Camera(K, m.T, target - d * forward, size, k1)
    uv = cam.project(corners)  # recentre the page in the frame (a person aims at it)
    shift = np.array([W, H]) / 2 - (uv.min(axis=0) + uv.max(axis=0)) / 2
    shift += rng.uniform(-0.05, 0.05, 2) * [W, H]
    K2 = K.copy()
    K2[0, 2] += shift[0]
    K2[1, 2] += shift[1]
    return Camera(K2, m.T, target - d * forward, size, k1)


# ---------------------------------------------------------------------------- making

def make_case(spec: CaseSpec, data: CharacterData, box_mm: float = 200.0, size: int = 128,
              participant: str = "P9-9", force: dict | None = None) -> Synthetic:
    """Generate one case (deterministic in ``spec``).

    ``force`` pins what a test needs instead of what the seed drew (every random draw is still
    made, so the rest of the case stays as the seed has it): ``small`` (bool), ``pen``
    (felt/ball/brush/pencil), ``dry`` (share skipped), ``sheet`` (box/grid/lined/plain,
    without markers), ``grid`` (none/tian/mi, with markers), ``turn`` (clockwise quarter
    turns of the photo), ``portrait`` (the photo's frame; a landscape frame shows the page
    sideways).
    """
    force = force or {}
    import cv2

    from teachingbot_cli.seeding import stream

    rng = stream(spec.seed, "photoset", spec.family, int(spec.markers), spec.char, spec.kind)
    small = spec.kind == "normal" and rng.random() < {"scan": 0.1, "photo": 0.1, "hard": 0.3}[spec.family]
    small = bool(force.get("small", small))
    strokes_box = writing_strokes(data, size, rng, small)
    drawn = list(range(len(strokes_box)))
    if spec.kind == "blank":
        drawn = []
    elif spec.kind == "missing":
        drawn.remove(int(rng.integers(len(strokes_box))))
    extra = extra_stroke(strokes_box, size, rng) if spec.kind == "extra" else None
    pen = choose_pen(rng, spec.family, box_mm, small)
    if "pen" in force or "dry" in force:
        kind = force.get("pen", pen.kind)
        width = pen.width_mm if kind == pen.kind else \
            {"felt": 2.5, "ball": 0.8, "brush": 3.5, "pencil": 1.0}[kind]
        pen = Pen(kind, width, (80.0, 78.0, 76.0) if kind == "pencil" else pen.colour_bgr,
                  0.5 if kind == "pencil" else pen.darkness, float(force.get("dry", pen.dry)),
                  pen.texture)
    key = f"{spec.char}/pretest/{spec.seed % 3 + 1}"

    # the output picture's size and the page raster's resolution
    if spec.family == "scan":
        dpi = float(rng.uniform(100, 200))
        px_mm = dpi / 25.4
    else:
        long_side = int(rng.uniform(1400, 2600) if spec.family == "photo" else rng.uniform(1800, 3600))
        aspect = _pick(rng, (4 / 3, 16 / 9, 3 / 2))
        portrait = bool(force.get("portrait", rng.random() < 0.75))
        out_size = (int(long_side / aspect), long_side) if portrait else (long_side, int(long_side / aspect))
        fill = rng.uniform(0.55, 0.9) if spec.family == "photo" else rng.uniform(0.3, 0.75)
        px_mm = float(np.clip(max(out_size) * fill / 297 * 1.25, 3.0, 9.0))
    page, origin, info = paper_page(spec, rng, box_mm, px_mm, participant, key, force)
    # the writing, in page px
    to_page = box_mm / size * px_mm
    off = np.array(origin) * px_mm
    strokes_page = [strokes_box[i] * to_page + off for i in drawn]
    if extra is not None:
        strokes_page.append(extra * to_page + off)
    cover = draw_writing(page.shape[:2], strokes_page, pen, px_mm, rng)
    ink = np.array(pen.colour_bgr, np.float32) / 255.0
    page = page * (1 - cover[..., None] * (1 - ink))
    _specks(page, rng, px_mm, int(rng.integers(3, 25)))
    page_mm = (page.shape[1] / px_mm, page.shape[0] / px_mm)
    params = {"pen": pen.__dict__, "small": small, "drawn": drawn, "key": key, **info}

    if spec.family == "scan":
        image, fwd = _scan(page, px_mm, rng)
    else:
        image, fwd = _photograph(page, px_mm, page_mm, rng, spec.family, out_size, fill, params)
    # 90° / 180° turns (no EXIF): photos only
    turn = 0
    if spec.family != "scan":
        turn = int(_pick(rng, (0, 1, 2, 3), (0.8, 0.07, 0.06, 0.07) if spec.family == "photo"
                         else (0.65, 0.12, 0.11, 0.12)))
    turn = int(force.get("turn", turn))
    grey_out = spec.family == "scan" and rng.random() < 0.3
    ih, iw = image.shape[:2]
    image = np.rot90(image, -turn).copy() if turn else image  # clockwise turns

    def forward(pts_box: np.ndarray) -> np.ndarray:
        p = fwd(pts_box * to_page + off)
        for _ in range(turn):  # clockwise: (u, v) → (h − v, u) of the current frame
            p = np.c_[ih - p[:, 1], p[:, 0]] if _ % 2 == 0 else np.c_[iw - p[:, 1], p[:, 0]]
        return p

    params["turn_deg"] = 90 * turn
    out = np.clip(image * 255 + 0.5, 0, 255).astype(np.uint8)
    if grey_out:
        out = cv2.cvtColor(out, cv2.COLOR_BGR2GRAY)
    quality = int(rng.uniform(50, 66) if spec.family == "hard" else rng.uniform(60, 91)
                  if spec.family == "photo" else rng.uniform(70, 96))
    use_png = spec.family == "scan" and rng.random() < 0.2
    if use_png:
        ok, buf = cv2.imencode(".png", out)
        suffix = ".png"
    else:
        ok, buf = cv2.imencode(".jpg", out, [cv2.IMWRITE_JPEG_QUALITY, quality])
        suffix = ".jpg"
        params["jpeg_quality"] = quality
    assert ok
    decoded = cv2.imdecode(buf, cv2.IMREAD_UNCHANGED)
    truth_box: list[np.ndarray | None] = [None] * len(strokes_box)
    truth_image: list[np.ndarray | None] = [None] * len(strokes_box)
    for i in drawn:
        truth_box[i] = strokes_box[i]
        truth_image[i] = forward(strokes_box[i])
    corners = forward(np.array([[0, 0], [size, 0], [size, size], [0, size]], float))
    ph, pw = page.shape[:2]  # the page's corners, in the box frame the forward map takes
    page_box = (np.array([[0, 0], [pw, 0], [pw, ph], [0, ph]], float) - off) / to_page
    return Synthetic(spec, decoded, buf.tobytes(), suffix, truth_box, truth_image, extra, params,
                     corners, forward(page_box))


def _scan(page: np.ndarray, px_mm: float, rng: np.random.Generator):
    """A flatbed scan: the page a little askew on the glass, the lid around it, even light."""
    import cv2

    h, w = page.shape[:2]
    margin = int(rng.uniform(0, 0.04) * max(h, w)) if rng.random() < 0.6 else 0
    H, W = h + 2 * margin, w + 2 * margin
    ang = np.radians(rng.uniform(-2.5, 2.5))
    c = np.array([w / 2, h / 2])
    rot = np.array([[np.cos(ang), -np.sin(ang)], [np.sin(ang), np.cos(ang)]])
    t = np.array([W / 2, H / 2]) + rng.uniform(-0.01, 0.01, 2) * [W, H] - rot @ c
    m = np.hstack([rot, t[:, None]])
    lid = float(rng.uniform(0.82, 0.97))
    cv_m = m.copy()
    cv_m[:, 2] += m[:, :2] @ [0.5, 0.5] - 0.5
    img = cv2.warpAffine(page, cv_m, (W, H), flags=cv2.INTER_LINEAR,
                         borderMode=cv2.BORDER_CONSTANT, borderValue=(lid, lid, lid))
    light = 1 - rng.uniform(0, 0.06) * np.linspace(0, 1, W)[None, :]
    img = img * light[..., None].astype(np.float32)
    img = cv2.GaussianBlur(img, (0, 0), rng.uniform(0.3, 0.8))
    img = img + rng.normal(0, rng.uniform(0.004, 0.012), img.shape).astype(np.float32)

    def fwd(pts: np.ndarray) -> np.ndarray:
        return pts @ m[:, :2].T + m[:, 2]

    return np.clip(img, 0, 1), fwd


def _smooth_field(fn, shape: tuple[int, int], step: int = 8) -> np.ndarray:
    """A smooth field ``fn(xx, yy)`` (pixel centres) evaluated on a coarse grid and upsampled."""
    import cv2

    h, w = shape
    gh, gw = h // step + 2, w // step + 2
    yy, xx = np.mgrid[0:gh, 0:gw].astype(np.float32) * step + 0.5
    coarse = fn(xx, yy).astype(np.float32)
    # coarse sample (i, j) sits at pixel (j·step, i·step): map it with an affine resize
    m = np.array([[step, 0, 0], [0, step, 0]], np.float32)
    return cv2.warpAffine(coarse, m, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)


def _photograph(page: np.ndarray, px_mm: float, page_mm: tuple[float, float],
                rng: np.random.Generator, family: Family, out_size: tuple[int, int],
                fill: float, params: dict):
    """A phone photo of the page lying on a desk."""
    import cv2

    W, H = out_size
    cam = camera_for(page_mm, rng, family, out_size, fill)
    # a slightly bent page: a smooth in-plane displacement of up to 0.3 (photo) / 1.2 (hard) mm
    amp = (0.3 if family == "photo" else 1.2) * px_mm * rng.uniform(0.3, 1.0)
    ph, pw = page.shape[:2]
    kx, ky, p0 = rng.uniform(0.5, 1.5) * np.pi / pw, rng.uniform(0.5, 1.5) * np.pi / ph, rng.uniform(0, np.pi)

    def bend_xy(x, y):
        return (amp * np.sin(kx * x + p0) * np.sin(ky * y),
                amp * np.cos(kx * x) * np.sin(ky * y + p0))

    bx = _smooth_field(lambda x, y: bend_xy(x, y)[0], (ph, pw))
    by = _smooth_field(lambda x, y: bend_xy(x, y)[1], (ph, pw))
    gy, gx = np.indices((ph, pw), np.float32)
    bent = cv2.remap(page, gx + bx, gy + by, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
    del gx, gy, bx, by

    def bend(pts_px: np.ndarray) -> np.ndarray:
        # inverse of the remap (source = dest + bend(dest), pixel centres at +½): iteration
        q = pts_px.astype(float).copy()
        for _ in range(8):
            dx, dy = bend_xy(q[:, 0], q[:, 1])
            q = pts_px - np.c_[dx, dy]
        return q

    # page px → image px: mm scaling then the camera; lens distortion by a remap afterwards
    hmat = cam.homography() @ np.diag([1 / px_mm, 1 / px_mm, 1.0])
    cvh = sheet._continuous_to_opencv(hmat)
    background = desk((H, W), rng, family)
    scale = _min_scale(hmat, (pw, ph))
    src = bent
    if scale < 0.7:  # area-prefilter when the page is seen smaller than rastered
        f = max(scale / 0.9, 0.1)
        src = cv2.resize(bent, None, fx=f, fy=f, interpolation=cv2.INTER_AREA)
        cvh = sheet._continuous_to_opencv(hmat @ np.diag([1 / f, 1 / f, 1.0]))
    img = cv2.warpPerspective(src.astype(np.float32), cvh, (W, H), dst=background,
                              flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_TRANSPARENT)
    assert img is background or img.dtype == background.dtype
    # a soft shadow along the page's edge where it lifts off the desk
    mask = cv2.warpPerspective(np.ones(src.shape[:2], np.float32), cvh, (W, H),
                               flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
    edge = cv2.resize(cv2.GaussianBlur(cv2.resize(mask, (W // 4, H // 4), interpolation=cv2.INTER_AREA),
                                       (0, 0), max(0.5, 0.00075 * W)), (W, H))
    # lighting: a ramp, vignetting, soft shadows of a hand or phone, glare (all smooth)
    g_ang = rng.uniform(0, 2 * np.pi)
    strength = rng.uniform(0.1, 0.4) if family == "photo" else rng.uniform(0.3, 0.6)
    vignette = rng.uniform(0.05, 0.3)
    shadows = []
    n_shadows = int(rng.random() < (0.35 if family == "photo" else 0.8)) + \
        int(family == "hard" and rng.random() < 0.3)
    for _ in range(n_shadows):
        c = (rng.uniform(0, W), rng.uniform(0, H))
        axes = (rng.uniform(0.15, 0.4) * W, rng.uniform(0.08, 0.25) * H)
        soft = rng.uniform(0.02, 0.08) * W if family == "photo" else rng.uniform(0.005, 0.06) * W
        dark = rng.uniform(0.15, 0.3) if family == "photo" else rng.uniform(0.3, 0.55)
        shadows.append((c, axes, float(rng.uniform(0, 180)), max(soft, 4.0), dark))
    glare = None
    if family == "hard" and rng.random() < 0.25:
        glare = (rng.uniform(0.2, 0.8) * W, rng.uniform(0.2, 0.8) * H,
                 rng.uniform(0.05, 0.15) * max(W, H), rng.uniform(0.15, 0.35))

    def lighting(x, y):
        ramp = ((x - W / 2) * np.cos(g_ang) + (y - H / 2) * np.sin(g_ang)) / max(W, H)
        li = 1 - strength * (ramp + 0.5)
        r2 = ((x - W / 2) ** 2 + (y - H / 2) ** 2) / ((W / 2) ** 2 + (H / 2) ** 2)
        return li * (1 - vignette * r2)

    light = _smooth_field(lighting, (H, W), 16)
    q = 8
    for c, axes, ang, soft, dark in shadows:
        sm = np.zeros((H // q + 1, W // q + 1), np.float32)
        cv2.ellipse(sm, (int(c[0] / q), int(c[1] / q)), (int(axes[0] / q), int(axes[1] / q)), ang,
                    0, 360, 1.0, -1)
        sm = cv2.GaussianBlur(sm, (0, 0), max(soft / q, 0.7))
        light *= 1 - dark * cv2.resize(sm, (W, H), interpolation=cv2.INTER_LINEAR)
    if glare is not None:
        gx_, gy_, rad, amp_g = glare
        light += _smooth_field(lambda x, y: amp_g * np.exp(-((x - gx_) ** 2 + (y - gy_) ** 2)
                                                           / (2 * rad ** 2)), (H, W), 16)
    light *= 0.75 + 0.25 * np.maximum(mask, edge)
    cast = np.array([rng.uniform(0.85, 1.0), rng.uniform(0.9, 1.0), rng.uniform(0.85, 1.0)],
                    np.float32) * rng.uniform(0.85, 1.1)
    img *= light[..., None]
    img *= cast
    # lens distortion: each output pixel samples the undistorted picture
    if cam.k1:
        cx, cy, f = W / 2, H / 2, cam.K[0, 0]

        def undistorted(x, y, axis):
            du, dv = (x - cx) / f, (y - cy) / f
            r2 = du * du + dv * dv
            ru = r2
            for _ in range(4):
                ru = r2 / (1 + cam.k1 * ru) ** 2
            fac = 1 / (1 + cam.k1 * ru)
            return (cx + du * fac * f - 0.5) if axis == 0 else (cy + dv * fac * f - 0.5)

        mapx = _smooth_field(lambda x, y: undistorted(x, y, 0), (H, W), 8)
        mapy = _smooth_field(lambda x, y: undistorted(x, y, 1), (H, W), 8)
        img = cv2.remap(img, mapx, mapy, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
    # optics and sensor
    blur = rng.uniform(0.4, 1.2) if family == "photo" else rng.uniform(0.8, 2.4)
    img = cv2.GaussianBlur(img, (0, 0), blur * max(W, H) / 2000)
    if family == "hard" and rng.random() < 0.3:
        length = int(rng.uniform(3, 9) * max(W, H) / 2000) | 1
        kernel = np.zeros((length, length), np.float32)
        kernel[length // 2, :] = 1.0 / length
        rot = cv2.getRotationMatrix2D((length / 2 - 0.5, length / 2 - 0.5),
                                      float(rng.uniform(0, 180)), 1.0)
        kernel = cv2.warpAffine(kernel, rot, (length, length))
        kernel /= kernel.sum()
        img = cv2.filter2D(img, -1, kernel)
        params["motion_blur_px"] = length
    sigma = rng.uniform(0.008, 0.02) if family == "photo" else rng.uniform(0.015, 0.035)
    noise = np.empty(img.shape, np.float32)
    cv2.setRNGSeed(int(rng.integers(2 ** 31)))  # OpenCV's own generator, seeded from the case
    cv2.randn(noise, 0.0, 1.0)
    noise *= np.sqrt(np.clip(img, 0.02, 1))
    img += sigma * noise
    if rng.random() < 0.4:  # phone sharpening
        soft_img = cv2.GaussianBlur(img, (0, 0), 1.5)
        img = cv2.addWeighted(img, 1 + (a := float(rng.uniform(0.2, 0.6))), soft_img, -a, 0)
    params.update({"blur_px": round(float(blur), 2), "noise": round(float(sigma), 4),
                   "light_strength": round(float(strength), 2), "shadows": n_shadows,
                   "k1": round(cam.k1, 3), "fill": round(float(fill), 2)})

    def fwd(pts_px: np.ndarray) -> np.ndarray:
        src_pts = bend(pts_px)
        p = np.c_[src_pts, np.ones(len(src_pts))] @ hmat.T
        return cam.distort(p[:, :2] / p[:, 2:3])

    return np.clip(img, 0, 1), fwd


def _min_scale(h: np.ndarray, size: tuple[int, int]) -> float:
    """Smallest linear scale of the homography over the source rectangle (px per source px)."""
    w, hh = size
    best = np.inf
    for x, y in ((0, 0), (w, 0), (w, hh), (0, hh), (w / 2, hh / 2)):
        p = h @ [x, y, 1.0]
        e = h @ [x + 1, y, 1.0]
        f = h @ [x, y + 1, 1.0]
        dx = np.linalg.norm(e[:2] / e[2] - p[:2] / p[2])
        dy = np.linalg.norm(f[:2] / f[2] - p[:2] / p[2])
        best = min(best, dx, dy)
    return float(best)


# ---------------------------------------------------------------------------- scoring

def _homography_apply(h: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """(n, 2) points mapped by a 3×3 homography (OpenCV's, not the pipeline's own)."""
    import cv2

    p = np.asarray(pts, np.float64).reshape(-1, 1, 2)
    return cv2.perspectiveTransform(p, np.asarray(h, np.float64)).reshape(-1, 2)


def score(case: Synthetic, writing, size: int = 128, tolerance: float = 0.03) -> dict:
    """How an extraction (an ``ExtractedWriting``, or the exception it raised) did on a case.

    Per drawn stroke: *passed* when it is ``found``, runs the right way and lies within
    ``tolerance`` × the box side (DTW per step, both resampled in arc length to the
    extraction's count). In the ink frame (no box found, position and size normalised away)
    the truth is carried into the extraction's frame by its reported ``pixel_to_box``; in
    every other frame it is the truth in the box itself, so a wrong box fails.
    """
    from teachingbot_cli import dtw

    spec = case.spec
    out: dict = {"case": spec.name, "family": spec.family, "markers": spec.markers,
                 "kind": spec.kind, "char": spec.char, "seed": spec.seed}
    drawn = [k for k, t in enumerate(case.truth_box) if t is not None]
    if isinstance(writing, Exception):
        out.update({"refused": str(writing), "status": "refused", "frame": None,
                    "strokes": [{"k": k, "passed": False, "status": "refused"} for k in drawn]})
        return out
    out.update({"refused": None, "status": writing.status, "frame": writing.frame,
                "extra_reported": bool(writing.issues) and not writing.no_ink
                and any("belong to no stroke" in i for i in writing.issues),
                "turned_deg": writing.detection.get("turned_deg"), "issues": list(writing.issues),
                "label_read": bool(writing.detection.get("label"))})
    strokes = []
    for k in drawn:
        st = writing.statuses[k]
        wp = writing.waypoints[k]
        truth = case.truth_box[k] if writing.frame != "ink" else \
            _homography_apply(writing.pixel_to_box, case.truth_image[k])
        rec = {"k": k, "status": st.status, "passed": False, "reason": st.reason}
        if st.status != "missing" and np.isfinite(wp).all():
            t = skeleton.resample(truth, len(wp))
            d, dr = dtw.align(wp, t).mean_step, dtw.align(wp, t[::-1]).mean_step
            rec.update({"dtw_px": round(float(d), 3), "direction_right": bool(d <= dr)})
            rec["passed"] = st.status == "found" and d <= dr and d <= tolerance * size
        strokes.append(rec)
    out["strokes"] = strokes
    if spec.kind == "missing":
        gone = [k for k, t in enumerate(case.truth_box) if t is None]
        out["missing_reported"] = all(writing.statuses[k].status == "missing" for k in gone)
    return out


def case_specs(seeds, families=FAMILIES, chars: str = "一乙丨二十人大口山王木日田白目",
               kinds: tuple[Kind, ...] = KINDS, markers=(False, True)) -> list[CaseSpec]:
    """Every (family, markers, character, kind) for each seed; judgement kinds (blank, missing,
    extra) take one character in five per seed, in turn, so that normal writings dominate."""
    out = []
    for seed in seeds:
        for fam in families:
            for mk in markers:
                for i, c in enumerate(chars):
                    for kind in kinds:
                        if kind != "normal" and (i + seed) % 5:
                            continue
                        if kind == "missing" and len(c) and c in "一乙丨":
                            continue  # one stroke: missing is blank
                        out.append(CaseSpec(fam, mk, c, kind, int(seed)))
    return out


def summarise(scores: list[dict]) -> dict:
    """Per family × markers: the share of strokes passed (normal writings), and the judgement
    cases (blank → no_ink, missing reported, extra reported, false extra on normal ones)."""
    table: dict = {}
    for fam in FAMILIES:
        for mk in (False, True):
            rows = [s for s in scores if s["family"] == fam and s["markers"] == mk]
            if not rows:
                continue
            normal = [s for s in rows if s["kind"] == "normal"]
            strokes = [st for s in normal for st in s["strokes"]]
            passed = sum(st["passed"] for st in strokes)
            blank = [s for s in rows if s["kind"] == "blank"]
            missing = [s for s in rows if s["kind"] == "missing"]
            extra = [s for s in rows if s["kind"] == "extra"]
            others = [st for s in missing for st in s["strokes"]]
            table[f"{fam}/{'markers' if mk else 'plain'}"] = {
                "writings": len(normal), "strokes": len(strokes),
                "strokes_passed": round(passed / len(strokes), 4) if strokes else None,
                "refused": sum(s["status"] == "refused" for s in normal),
                "blank_no_ink": f"{sum(s['status'] == 'no_ink' for s in blank)}/{len(blank)}",
                "missing_reported": f"{sum(bool(s.get('missing_reported')) for s in missing)}"
                                    f"/{len(missing)}",
                "missing_others_passed": round(sum(st['passed'] for st in others)
                                               / len(others), 4) if others else None,
                "extra_reported": f"{sum(bool(s.get('extra_reported')) for s in extra)}/{len(extra)}",
                "false_extra": f"{sum(bool(s.get('extra_reported')) for s in normal)}/{len(normal)}",
            }
            if mk:  # the sheet's QR label read (every kind of writing)
                table[f"{fam}/markers"]["labels_read"] = \
                    f"{sum(bool(s.get('label_read')) for s in rows)}/{len(rows)}"
    return table
