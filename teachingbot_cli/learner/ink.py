"""A pen path on paper, photographed: the S×S image of the character box.

The pen's centre line (workspace metres → pixels by ``characters.page``) is rasterised on a
canvas ``supersample`` times finer; every canvas pixel within half the pen width of it is ink,
with a one-canvas-pixel linear edge (coverage = clip(w/2 − d + ½, 0, 1), d the distance to the
line by OpenCV's exact distance transform), and the canvas is area-averaged down to S×S. So the
ink has the pen's width to a fraction of a pixel, round ends, and anti-aliased edges whose grey
is the covered fraction of the pixel. Ink is dark on white (uint8, 255 = paper), as a camera
image of the sheet would be; ``paper_noise_sd`` adds grey-level noise.
"""

from __future__ import annotations

import cv2
import numpy as np

from teachingbot_cli.characters.page import Page
from teachingbot_cli.characters.types import PenPath
from teachingbot_cli.learner.config import RenderParams

_SHIFT = 4  # OpenCV fixed-point bits for sub-pixel vertices


def render(path: PenPath, page: Page, p: RenderParams,
           rng: np.random.Generator | None = None) -> np.ndarray:
    """The ``image_size²`` uint8 image of ``path`` (dark ink on white)."""
    size = page.image_size
    ss = p.supersample
    n_canvas = size * ss
    line = np.full((n_canvas, n_canvas), 255, dtype=np.uint8)
    scale = ss * (1 << _SHIFT)
    radius = float(0.5 * p.pen_width_m / page.metres_per_pixel * ss)
    # a canvas pixel farther than radius + ½ from every line pixel is not ink: each stroke's
    # distances are needed only in its lines' box grown by that much (and a pixel to spare)
    reach = int(np.ceil(radius + 0.5)) + 1
    windows = []
    for stroke in path.strokes:
        uv = page.to_pixels(stroke[:, 1:3])
        # canvas pixel C covers u ∈ [C/ss, (C+1)/ss); OpenCV puts it at X = C, so X = u·ss − ½
        pts = np.round(uv * scale - 0.5 * (1 << _SHIFT)).astype(np.int32)
        if len(pts) == 1:
            pts = np.repeat(pts, 2, axis=0)
        cv2.polylines(line, [pts.reshape(-1, 1, 2)], False, 0, 1, lineType=cv2.LINE_8,
                      shift=_SHIFT)
        lo = (pts.min(axis=0) >> _SHIFT) - reach
        hi = (pts.max(axis=0) >> _SHIFT) + 1 + reach
        windows.append((slice(max(int(lo[1]), 0), max(min(int(hi[1]) + 1, n_canvas), 0)),
                        slice(max(int(lo[0]), 0), max(min(int(hi[0]) + 1, n_canvas), 0))))
    # coverage clip(radius − d + ½, 0, 1) in float32, d by the exact distance transform of
    # each window (its own line pixels all lie in it, so within the reach d is the distance to
    # the nearest line pixel of the whole canvas; the coverage falls with d, so where windows
    # overlap the larger coverage is the one of the nearest line)
    cover = np.zeros((n_canvas, n_canvas), dtype=np.float32)
    for rows, cols in windows:
        if rows.start >= rows.stop or cols.start >= cols.stop:
            continue
        dist = cv2.distanceTransform(line[rows, cols], cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
        part = np.subtract(radius, dist, out=dist)
        part += 0.5
        np.clip(part, 0.0, 1.0, out=part)
        np.maximum(cover[rows, cols], part, out=cover[rows, cols])
    cover = cv2.resize(cover, (size, size), interpolation=cv2.INTER_AREA).astype(float)
    img = 255.0 - p.ink_darkness * cover
    if rng is not None and p.paper_noise_sd > 0:
        img = img + rng.normal(0.0, p.paper_noise_sd, img.shape)
    return np.clip(np.round(img), 0, 255).astype(np.uint8)
