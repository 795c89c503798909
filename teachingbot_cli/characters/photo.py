"""Learner writings from photos and scans: find the box, rectify it, clean it, then segment.

``frame="auto"`` tries, in order:

1. **markers** (:mod:`~teachingbot_cli.characters.sheet`): the ArUco markers of a printed
   practice sheet give the box's homography — position, size, perspective and which way is up
   — and its QR label names the writing;
2. **sheet**: without markers, the paper is found against the desk (a large, bright region with
   four sides, each an edge of the sheet; when a shadow cuts it, the four straight edges around
   its lit part), its perspective is undone and it is turned upright (portrait);
3. **box**: inside the sheet (or the whole picture when the paper fills it) the printed writing
   box — the largest square outline, e.g. the outer square of 田字格/米字格 practice paper —
   gives the homography; without one, the frame is the writing's own extent (**ink**), where
   position and size are normalised away (as ``characters.segment``'s ``frame="ink"``).

The box is then warped to ``WORK_PX``² pixels and cleaned:

- **light**: each colour channel is divided by the paper's brightness (a grey closing wider than
  any stroke, blurred), which flattens uneven light and soft shadows;
- **printed grids**: the ink map is the *brightest* of the three flattened channels. Pens
  (black, blue, graphite) absorb across the spectrum; practice grids are printed in one
  saturated colour (red, green, light blue) that stays bright in its own channel. Grey or
  black thin straight lines across the box (squared paper) are found as long straight segments
  (Hough) and removed where the ink is no wider than the line; the box's own border is masked;
- **ink**: a hysteresis threshold — a strong threshold from Otsu's method on the darkness and
  the paper noise, kept ink grows into weaker pixels next to it — so faint pens and dry-pen
  streaks stay whole without the paper's texture coming in; blobs smaller than
  ``SPECK_MM`` are dust. Nothing but dust: **no_ink**.

A writing much smaller than the reference is segmented in a zoomed frame and mapped back into
the box, so that the tolerances of the segmentation keep their meaning. Facing stroke ends
across a dry-pen gap are joined (:func:`~teachingbot_cli.characters.segment.bridge_gaps`).
Without markers a photo's orientation is judged from the sheet's shape and, for what the shape
cannot tell (0° or 180°, or any turn of a square crop), from how well the reference fits the
writing turned each way; a turn is applied only when it fits clearly better, and a sheet lying
sideways whose writing cannot tell up from down is refused.

Every decision is recorded in ``ExtractedWriting.detection``; ``pixel_to_box`` maps the
photo's pixels to the S×S box frame the waypoints are in.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from teachingbot_cli.characters import register, segment, sheet, skeleton
from teachingbot_cli.characters.config import SegmentationConfig
from teachingbot_cli.characters.reference import ReferenceCharacter, ink_bbox
from teachingbot_cli.errors import DataError

FRAMES = ("auto", "markers", "box", "ink")
WORK_PX = 512  # the box is cleaned at 512² px (2.6 px/mm for a 200 mm box)
SHEET_PX = 1100  # long side of the rectified sheet searched for a box (3 px/mm on A4)
FIND_PX = 720  # long side of the copy the sheet is looked for in
SPECK_MM = 2.0  # ink blobs spanning less than this are dust
DOT_WIDTHS = 3.0  # ... and so are blobs shorter than 3 pen widths (a pen's dot is longer)
MIN_INK_CONTRAST = 0.04  # ink is at least 4 % darker than the (flattened) paper …
STRONG_INK = 0.08  # … and some of it at least 8 % (a blank page's print and noise is not)
STRONG_NOISE = 6.0  # … and 6 noise deviations above the paper
FAINT_STRONG_INK = 0.05  # a box with no writing at 8 % is read again at 5 % …
FAINT_NOISE = 12.0  # … and 12 noise deviations above the paper, and taken only if
FAINT_WIDTH_MM = 4.0  # … its lines are no wider than this (a shadow's edge left is wider)
GAP_MM = 8.0  # that lie farther than this from the writing (dry-pen pieces lie closer)
NO_INK_MM = 5.0  # a writing has at least one blob spanning this
BORDER_MASK = 0.012  # share of the box side masked along its printed border
PRINT_COLOUR_TOL = 0.12  # ink on a printed line differs from the print by this in a channel,
PRINT_DARKER_TOL = 0.15  # … or is this much darker
PRINTED_LINE_MM = 1.5  # printed lines look thinner than this, blur included (pens are wider)
LINE_WIDTH_PCT = 25  # a printed line's width: this percentile of its widths along it
EDGE_BAND = 0.04  # blobs lying mostly this close to the box's edge are not writing
ZOOM_BELOW = 0.6  # a writing whose ink box is below 0.6 of the reference's is zoomed
GAP_PX = 8.0  # dry-pen gaps up to 8 px (S = 128: 12 mm of a 200 mm box) are bridged between
# facing stroke ends
DUST_PX = 3.0  # blobs under 3 px of the S frame (5 mm of a 200 mm box) left by cleaning
AGREE_PX = 2.5  # readings whose strokes lie this close (px of S, 2 % of the box) agree
TURN_GAIN = 0.8  # a turn is taken when it fits with ≤ 0.8 of the residual as photographed
PAPER_RATIOS = {p: h / w for p, (w, h) in sheet.PAPERS_MM.items()}  # long side over short


class Refused(DataError):
    """The photo cannot be read honestly (wrong writing, sideways, several boxes, …)."""


@dataclass
class Located:
    """Where the writing is: ``to_work`` maps image pixels to the work image's pixels."""

    frame: str
    work: np.ndarray  # BGR float32 [0, 1]
    to_work: np.ndarray  # 3×3
    work_to_box: np.ndarray | None  # 3×3 work px → S px (None in the ink frame)
    detection: dict = field(default_factory=dict)
    rotation_known: bool = False
    border_mask: bool = False
    own_sheet: bool = False  # this project's printed sheet (a marker was seen): nothing
    # printed inside its box shows in the ink map


# --------------------------------------------------------------------------- helpers

def prepare(image: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Any supported image → (BGR uint8, grey uint8), alpha composited over white paper.

    uint8 pictures (what cameras and scanners give) are only converted by OpenCV; other types
    and layouts go through :func:`~teachingbot_cli.characters.segment.to_grey`'s checks.
    """
    import cv2

    a = np.asarray(image)
    if a.dtype == np.uint8 and a.ndim == 3 and a.shape[2] == 3 and min(a.shape[:2]) >= segment.MIN_SIDE:
        return a, cv2.cvtColor(a, cv2.COLOR_BGR2GRAY)
    if a.dtype == np.uint8 and a.ndim == 2 and min(a.shape) >= segment.MIN_SIDE:
        return cv2.cvtColor(a, cv2.COLOR_GRAY2BGR), a
    grey = segment.to_grey(a)  # validates type, range, channels and size
    if a.ndim == 2 or a.shape[2] in (1, 2):
        g8 = np.clip(grey * 255 + 0.5, 0, 255).astype(np.uint8)
        return cv2.cvtColor(g8, cv2.COLOR_GRAY2BGR), g8
    scale = 255.0 if a.dtype == np.uint8 else 65535.0 if a.dtype == np.uint16 else 1.0
    f = a[..., :3].astype(np.float32) / scale
    if a.shape[2] == 4:
        alpha = a[..., 3:4].astype(np.float32) / scale
        f = alpha * f + (1.0 - alpha)
    bgr = np.clip(f * 255 + 0.5, 0, 255).astype(np.uint8)
    return bgr, cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY)


def _apply(h: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Map (n, 2) points by a 3×3 homography."""
    p = np.asarray(pts, float).reshape(-1, 2)
    h = np.asarray(h, float)
    q = p @ h[:2, :2].T + h[:2, 2]
    z = p @ h[2, :2] + h[2, 2]
    return q / z[:, None]


def _warp(bgr: np.ndarray, to_work: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """Warp the image by ``to_work`` (continuous frames) into ``size`` (w, h) as float32 [0, 1].

    Only the source region is used; when it is much larger than the target it is halved first
    (Gaussian pyramid) until the warp shrinks it by no more than 0.6, so that thin pen lines are
    averaged, not skipped.
    """
    import cv2

    w, h = size
    ih, iw = bgr.shape[:2]
    inv = np.linalg.inv(to_work)
    corners = _apply(inv, np.array([[0, 0], [w, 0], [w, h], [0, h]], float))
    x0 = int(np.clip(np.floor(corners[:, 0].min()) - 4, 0, iw - 1))
    y0 = int(np.clip(np.floor(corners[:, 1].min()) - 4, 0, ih - 1))
    x1 = int(np.clip(np.ceil(corners[:, 0].max()) + 4, x0 + 1, iw))
    y1 = int(np.clip(np.ceil(corners[:, 1].max()) + 4, y0 + 1, ih))
    src = bgr[y0:y1, x0:x1]
    m = to_work @ np.array([[1.0, 0, x0], [0, 1.0, y0], [0, 0, 1.0]])
    span = max(np.linalg.norm(corners[1] - corners[0]), np.linalg.norm(corners[2] - corners[1]),
               np.linalg.norm(corners[3] - corners[2]), np.linalg.norm(corners[0] - corners[3]))
    factor = max(w, h) / max(span, 1.0)
    if factor < 0.6:
        # halved (Gaussian pyramid) until the warp shrinks by no more than 0.6 (no final
        # area resize: on a photo it took longer than the warp itself)
        small = src
        while factor * src.shape[1] / small.shape[1] < 0.6 and min(small.shape[:2]) >= 16:
            small = cv2.pyrDown(small)
        sx, sy = small.shape[1] / src.shape[1], small.shape[0] / src.shape[0]
        m = m @ np.diag([1 / sx, 1 / sy, 1.0])
        src = small
    out = cv2.warpPerspective(src, sheet._continuous_to_opencv(m), (w, h),
                              flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    if out.dtype != np.uint8:
        return out
    # uint8 → float32 and ÷ 255 in one pass (each value converted, then divided in float32,
    # as astype and an in-place division do)
    return np.divide(out, np.float32(255.0), dtype=np.float32)


def _scale(factor_x: float, factor_y: float | None = None) -> np.ndarray:
    return np.diag([factor_x, factor_x if factor_y is None else factor_y, 1.0])


def _turn(k: int, w: float, h: float) -> np.ndarray:
    """3×3 map of a picture ``w``×``h`` turned clockwise by k·90° (continuous frame)."""
    k %= 4
    if k == 0:
        return np.eye(3)
    if k == 1:
        return np.array([[0, -1, h], [1, 0, 0], [0, 0, 1.0]])
    if k == 2:
        return np.array([[-1, 0, w], [0, -1, h], [0, 0, 1.0]])
    return np.array([[0, 1, 0], [-1, 0, w], [0, 0, 1.0]])


# --------------------------------------------------------------------------- locating

def locate(image: np.ndarray, box_mm: float, size: int, frame: str = "auto",
           key: str | None = None) -> Located:
    """Find the writing box (or the writing) in a photo; see the module docstring."""
    if frame not in FRAMES:
        raise DataError(f"unknown frame {frame!r}: use {', '.join(FRAMES)}")
    bgr, grey8 = prepare(image)
    h, w = grey8.shape
    detection: dict = {"image_px": [w, h]}
    if frame == "box":  # the picture is the box
        if abs(w / h - 1.0) > segment.BOX_ASPECT_TOLERANCE:
            raise DataError(f"the image is {w}×{h}: frame 'box' expects the square character "
                            "box (crop it to the box, or use frame 'auto' for a photo)")
        to_work = _scale(WORK_PX / w, WORK_PX / h)
        work = _warp(bgr, to_work, (WORK_PX, WORK_PX))
        detection["method"] = "image is the box"
        return Located("box", work, to_work, _scale(size / WORK_PX), detection)
    pyramid = sheet.Pyramid(grey8)  # the marker and the sheet search shrink the same picture
    if frame in ("auto", "markers"):
        markers = sheet.detect_markers(grey8, box_mm, pyramid)
        detection["markers"] = [m.as_dict() for m in markers]
        if markers:
            return _from_markers(bgr, grey8, markers, box_mm, size, key, detection, pyramid)
        if frame == "markers":
            raise Refused("no sheet markers found in the photo: photograph the whole printed "
                          "sheet (all four corner markers in view), or use --frame auto")
    return _without_markers(bgr, grey8, box_mm, size, frame, key, detection, pyramid)


def _from_markers(bgr, grey8, markers, box_mm, size, key, detection, pyramid=None) -> Located:
    slots = sorted({m.slot for m in markers})
    labels = {}
    fixes = {}
    for s in slots:
        fix = sheet.locate_box(markers, s, box_mm, size)
        if fix is None:
            continue
        fixes[s] = fix
        labels[s] = sheet.read_label(grey8, fix.homography, box_mm, size)
    if not fixes:
        raise Refused("the sheet markers do not give a box: retake the photo with the sheet "
                      "flat and its markers sharp")
    slot = None
    if key is not None:
        wanted = sheet.base_key(key)
        hits = [s for s, lab in labels.items() if lab is not None and lab.base_key == wanted]
        if hits:
            slot = hits[0]
        elif len(fixes) == 1 and labels[next(iter(fixes))] is None:
            slot = next(iter(fixes))
        else:
            shown = ", ".join(lab.key for lab in labels.values() if lab is not None) or "no label"
            raise Refused(f"the photo shows writing {shown}, not {key}: photograph the sheet of "
                          f"{key}")
    elif len(fixes) == 1:
        slot = next(iter(fixes))
    else:
        keys = ", ".join(labels[s].key if labels.get(s) else f"box {s + 1}" for s in fixes)
        raise Refused(f"the photo shows {len(fixes)} writing boxes ({keys}): name the writing "
                      "with --key, or photograph one box")
    fix = fixes[slot]
    label = labels.get(slot)
    if label is not None and abs(label.box_mm - box_mm) > 0.5:
        raise Refused(f"the sheet was printed for a {label.box_mm:g} mm box, the protocol's box "
                      f"is {box_mm:g} mm: print the sheet with this protocol")
    if len(fix.markers) < 2:
        # one marker's corners extrapolated over the box are not exact: the box comes from
        # the sheet's outline and the page layout (the marker says which corner is which),
        # else from the sheet and its printed border, the marker saying which way is up
        detection.update({"slot": slot, "label": label.encode() if label else None})
        quad = find_sheet(grey8, pyramid)
        placed = _box_from_layout(quad, fix.markers[0], box_mm, size) if quad is not None \
            else None
        if placed is None:
            detection["method"] = "one marker: orientation only"
            loc = _without_markers(bgr, grey8, box_mm, size, "auto", key, detection, pyramid)
            if loc.frame == "box":
                loc.frame = "markers"
            loc.own_sheet = True
            _turn_by_marker(loc, fix.markers[0])
            return loc
        paper, h_box = placed
        detection.update({"method": "one marker + sheet layout", "paper": paper,
                          "sheet_corners_px": np.round(quad, 2).tolist()})
        fix = sheet.BoxFix(slot, h_box, fix.markers, float("nan"))
    refined = None  # the border's homography, when the border was looked for and found
    border_looked = False
    if len(fix.markers) == 2 and (fix.markers[0].role - fix.markers[1].role) % 2:
        # two markers along one side of the box (the others in shadow or blur): their corners
        # span a tenth of the box across it, so the perspective they give is a guess. The
        # sheet's outline spans it (when the layout puts both markers where they are seen),
        # but may be cut by a shadow or the picture's edge: of the two, the one whose box
        # the printed border follows along more of each side is taken
        quad = find_sheet(grey8, pyramid)
        placed = _box_from_layout(quad, fix.markers, box_mm, size) if quad is not None \
            else None
        if placed is not None:
            paper, h_box = placed
            own, own_support = border_fit(bgr, fix.homography, box_mm, size)
            laid, laid_support = border_fit(bgr, h_box, box_mm, size)
            detection["border_support"] = {"markers": round(own_support, 3),
                                           "sheet layout": round(laid_support, 3)}
            border_looked = True
            refined = own
            if laid_support >= own_support:
                detection.update({"method": "two markers + sheet layout", "paper": paper,
                                  "sheet_corners_px": np.round(quad, 2).tolist()})
                fix = sheet.BoxFix(slot, h_box, fix.markers, float("nan"))
                refined = laid
    detection.setdefault("method", "markers")
    detection.update({"slot": slot, "markers_used": len(fix.markers),
                      "marker_rms_px": round(fix.rms_px, 3) if np.isfinite(fix.rms_px) else None,
                      "label": label.encode() if label else None})
    # the homography from the markers, refined by the box's printed border → the work image
    image_to_box = fix.homography
    if not border_looked and (len(fix.markers) < MARKERS_FOR_EXACT or not fix.rms_px < 1.0):
        refined = refine_by_border(bgr, fix.homography, box_mm, size)
    if refined is not None:
        shift = np.abs(_apply(np.linalg.inv(refined), _BOX_CORNERS * size)
                       - _apply(np.linalg.inv(fix.homography), _BOX_CORNERS * size)).max()
        detection["border_refined_px"] = round(float(shift), 2)
        image_to_box = refined
    to_work = _scale(WORK_PX / size) @ image_to_box
    work = _warp(bgr, to_work, (WORK_PX, WORK_PX))
    box_img = _apply(np.linalg.inv(image_to_box), _BOX_CORNERS * size)
    detection["box_corners_px"] = np.round(box_img, 2).tolist()
    detection["turned_deg"] = _turn_of(image_to_box)
    return Located("markers", work, to_work, _scale(size / WORK_PX), detection, True, True,
                   True)


_BOX_CORNERS = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
MARKERS_FOR_EXACT = 4  # with fewer markers seen the box's printed border refines the map
LAYOUT_MM = 8.0  # the outline and layout must put the seen markers within 8 mm of where seen
REFINE_MARGIN = 0.06  # the border is looked for in the box ± 6 %
REFINE_BAND = 0.02  # … within 2 % of where the markers put each side
REFINE_MAX_SHIFT = 0.04  # a refinement moving a corner more than 4 % of the box is not taken


def refine_by_border(bgr: np.ndarray, image_to_box: np.ndarray, box_mm: float, size: int
                     ) -> np.ndarray | None:
    """The box's homography from its printed border, near where the markers put it (see
    :func:`border_fit`)."""
    return border_fit(bgr, image_to_box, box_mm, size)[0]


def border_fit(bgr: np.ndarray, image_to_box: np.ndarray, box_mm: float, size: int
               ) -> tuple[np.ndarray | None, float]:
    """The box's homography from its printed border, near where the markers put it, and the
    border's support: the least share, over the four sides, of the places along a side where
    a border pixel lies within the band.

    The markers sit outside the box, so lens distortion, a bent page or a marker seen alone
    (one marker's four corners extrapolated over the box) leave the box a few pixels off. The
    border is a thin grey line: each side is fitted (robust line fit) to the line pixels in a
    band around its expected place, away from the markers and the QR code, and the four
    intersections give the homography. None when a side is not found or the refinement
    would move a corner too far (then the markers' own homography is used).
    """
    import cv2

    r = 600
    m = REFINE_MARGIN
    k = r / (1 + 2 * m)  # work px per box side
    to_work = np.array([[k / size, 0, m * k], [0, k / size, m * k], [0, 0, 1.0]]) @ image_to_box
    work = _warp(bgr, to_work, (r, r))
    lines = line_map(flatten(work, stroke_px=0.02 * k))
    geo = sheet.box_geometry(box_mm)
    mk = sheet.marker_mm(box_mm) / box_mm
    qx, _, qs = geo.qr
    q0, q1 = qx / box_mm, (qx + qs) / box_mm
    band = REFINE_BAND
    fits = []
    support = 1.0
    for side in range(4):
        # sample the side across its length; at each place take the line pixel nearest to
        # where the markers put the border (the desk or the page's edge may lie behind it)
        horizontal = side in (0, 2)
        expect = (0.0 if side in (0, 3) else 1.0 + 0.0)
        if horizontal:
            ts = np.linspace(mk + 0.02, 1 - mk - 0.02, 120)
            if side == 0:
                ts = ts[(ts < q0 - 0.02) | (ts > q1 + 0.02)]
        else:
            ts = np.linspace(0.05, 0.95, 120)
        offs = np.arange(-band, band + 1e-9, 1.0 / k)
        found = []
        for t in ts:
            if horizontal:
                xs = np.full(len(offs), t)
                ys = expect + offs
            else:
                xs = expect + offs
                ys = np.full(len(offs), t)
            cols = np.clip(((xs + m) * k).astype(int), 0, r - 1)
            rows = np.clip(((ys + m) * k).astype(int), 0, r - 1)
            hit = lines[rows, cols]
            if not hit.any():
                continue
            j = np.flatnonzero(hit)
            nearest = j[np.argmin(np.abs(offs[j]))]
            # the centre of the run of line pixels through the nearest one
            lo = hi = nearest
            while lo > 0 and hit[lo - 1]:
                lo -= 1
            while hi < len(hit) - 1 and hit[hi + 1]:
                hi += 1
            o = 0.5 * (offs[lo] + offs[hi])
            found.append((t, expect + o) if horizontal else (expect + o, t))
        support = min(support, len(found) / len(ts))
        if len(found) < 0.4 * len(ts):
            return None, support
        sel = (np.array(found) + m) * k
        vx, vy, px, py = cv2.fitLine(sel.astype(np.float32), cv2.DIST_HUBER, 0, 0.01, 0.01).ravel()
        fits.append((np.array([px, py], float), np.array([vx, vy], float)))
    corners = _corners(fits)  # top, right, bottom, left: TL, TR, BR, BL
    if corners is None:
        return None, support
    expected = (_BOX_CORNERS + m) * k
    if np.abs(corners - expected).max() > REFINE_MAX_SHIFT * k:
        return None, support
    work_to_box = cv2.getPerspectiveTransform(corners.astype(np.float32),
                                              (_BOX_CORNERS * size).astype(np.float32))
    return work_to_box.astype(np.float64) @ to_work, support


def _turn_of(image_to_box: np.ndarray) -> int:
    """How far (0, 90, 180, 270°, clockwise) the photo is turned from upright."""
    c = _apply(np.linalg.inv(image_to_box), np.array([[64.0, 64.0], [64.0, 0.0]]))
    up = c[1] - c[0]  # the box's "up" in the image
    ang = np.degrees(np.arctan2(up[0], -up[1]))  # 0 when up is up, 90 when up points right
    return int(round(ang / 90.0)) % 4 * 90


# ---------------------------------------------------------------------- no markers

SHEET_CONTRAST = 35  # Otsu's two classes (paper, desk) differ by this many grey levels
SHEET_EDGE_SEEN = 0.8  # the outline's sides are edges of the sheet along 80 % of each …
SHEET_LINE_SEEN = 0.6  # … else four straight edges seen along 60 % of each side make it
SHEET_EDGE_STEP = 0.1  # across a side, log brightness steps up by this inwards (paper > desk)
SHEET_LIT_SHARE = 0.2  # the lit part of the paper (Otsu's blob) covers this much of it
SHEET_PAD = 0.02  # a rectified sheet is searched for its box with 2 % of blank paper around
SHEET_SPLITS = 1  # no sheet seen: the brighter class is split again (Otsu's) this often
SHEET_ACROSS_PX = 5.0  # the brightness step: inside this far, outside this far and twice as far
SHEET_BLOB_REACH = 4  # Otsu's outline lies within this many px more of the sheet's edge
SHEET_LINES = 12  # the strongest straight edges of each of the sheet's two directions …
SHEET_LINE_TURN = 30.0  # … within 30° of the blob's axes
SHEET_HULL_SLACK = 0.015  # Otsu's blob lies inside the sheet, to within 1.5 % of the picture
SHEET_INSET_PX = 3.0  # the sheet is taken this far inside its edges, as Otsu's outline lies
# (so that the rectified sheet shows no strip of desk, whose edge would outline a box)


def find_sheet(grey8: np.ndarray, pyramid: sheet.Pyramid | None = None) -> np.ndarray | None:
    """The paper's four corners (image px, continuous; TL, TR, BR, BL of the picture's view),
    or None when no sheet stands out from a darker background (a scan, a close-up).
    ``pyramid``: ``grey8``'s, if the marker search has shrunk it already.

    Otsu's threshold separates the lit paper from the desk. A shadow across the sheet puts
    its shadowed part with the desk, so the blob's outline is taken only when each of its
    sides is an edge of the sheet (:func:`_sheet_edges`: brighter inside than outside, in
    log brightness, which a shadow does not change, along ``SHEET_EDGE_SEEN`` of it); if not,
    the sheet is the quadrilateral of straight edges (:func:`_sheet_of_lines`) around the
    blob."""
    import cv2

    h, w = grey8.shape
    small = sheet.shrink(grey8, FIND_PX / max(h, w), pyramid)
    f = small.shape[1] / w
    sh, sw = small.shape
    blur = cv2.GaussianBlur(small, (0, 0), 2.0)
    t, mask = cv2.threshold(blur, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    # the two classes must differ clearly: paper vs desk
    lo, hi = blur[mask == 0], blur[mask > 0]
    if lo.size == 0 or hi.size == 0 or float(hi.mean()) - float(lo.mean()) < SHEET_CONTRAST:
        return None
    edges = None
    first = None
    for level in range(1 + SHEET_SPLITS):
        if level:  # the lit paper alone: Otsu's threshold within the brighter class
            if hi.size < 2:
                break
            t, _ = cv2.threshold(hi.reshape(1, -1), 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
            hi = hi[hi > t]
            _, mask = cv2.threshold(blur, t, 255, cv2.THRESH_BINARY)
        found = _blob(mask)
        if found is None:
            if level == 0:
                return None
            continue
        comp, hull, area = found
        if _fills(comp, area):
            continue  # the paper fills the picture (or the desk is as bright): no outline
        quad = _blob_quad(hull, area)
        if edges is None:
            edges = _sheet_edges(blur)
        if quad is not None and _sides_seen(edges, quad).min() >= SHEET_EDGE_SEEN:
            return (quad + 0.5) / f
        lines = _sheet_of_lines(edges, hull, area)
        if lines is not None:
            return (lines + 0.5) / f
        if level == 0:
            first = quad
    return None if first is None else (first + 0.5) / f


def _blob(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray, float] | None:
    """The largest bright blob of a threshold's ``mask`` (cleaned by a closing and an
    opening): its mask, convex outline (px indices) and area; None below 2 % of the
    picture."""
    import cv2

    sh, sw = mask.shape
    mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, np.ones((9, 9), np.uint8))
    mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, np.ones((5, 5), np.uint8))
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=4)
    if n <= 1:
        return None
    k = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    area = float(stats[k, cv2.CC_STAT_AREA])
    if area < 0.02 * sh * sw:
        return None
    comp = (labels == k).astype(np.uint8)
    contours, _ = cv2.findContours(comp, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    hull = cv2.convexHull(max(contours, key=cv2.contourArea)).reshape(-1, 2).astype(np.float64)
    return comp, hull, area


def _fills(comp: np.ndarray, area: float) -> bool:
    """Whether a blob fills the picture: 97 % of it, or touching three of its sides."""
    sh, sw = comp.shape
    touches = int(comp[0].any()) + int(comp[-1].any()) + int(comp[:, 0].any()) + int(comp[:, -1].any())
    return area > 0.97 * sh * sw or touches >= 3


def _blob_quad(hull: np.ndarray, area: float) -> np.ndarray | None:
    """The four corners of a paper blob's convex outline (integer px), or None when it has
    not four sides covering 85 % of the blob (a partly hidden or folded sheet)."""
    import cv2

    quad = _quad_of(hull)
    if quad is None or cv2.contourArea(quad.astype(np.float32)) < 0.85 * area:
        return None
    return quad


_LOG = np.log1p(np.arange(256, dtype=np.float32))  # log brightness of each grey level


@dataclass
class _SheetEdges:
    """What the sheet's outline is judged by, on the copy it is looked for in."""

    canny: np.ndarray  # Canny's edges of the log brightness (uint8)
    edges: np.ndarray  # … grown by 2 px
    wide: np.ndarray  # … by 2 + SHEET_BLOB_REACH px
    grey: np.ndarray  # the blurred grey copy (uint8); its log brightness is ``_LOG[grey]``
    shape: tuple[int, int]


def _sheet_edges(blur: np.ndarray) -> _SheetEdges:
    import cv2

    table = np.clip(_LOG * (255.0 / _LOG[-1]), 0, 255).astype(np.uint8)
    canny = cv2.Canny(cv2.LUT(blur, table), 12, 30)
    edges = cv2.dilate(canny, np.ones((5, 5), np.uint8))
    wide = cv2.dilate(edges, np.ones((2 * SHEET_BLOB_REACH + 1,) * 2, np.uint8))
    return _SheetEdges(canny, edges, wide, blur, blur.shape)


def _seen_along(e: _SheetEdges, p: np.ndarray, normal: np.ndarray, wide: bool = False
                ) -> np.ndarray:
    """Per point ``p`` (n × 2, px indices) of a side whose inward normal is ``normal``:
    whether the sheet's edge is there (an edge within 2 px, or ``SHEET_BLOB_REACH`` more if
    ``wide``, brighter inside than outside by ``SHEET_EDGE_STEP``, ``SHEET_ACROSS_PX`` and
    twice as far out: a printed line is dark on its own width only). Points at the picture's
    border count as seen (the sheet runs on beyond it); points off the picture do not."""
    h, w = e.shape
    top = np.array([w - 1, h - 1])
    ij = np.rint(p).astype(np.intp)
    inside = (ij >= 0).all(axis=1) & (ij <= top).all(axis=1)
    border = inside & ((ij <= 1).any(axis=1) | (ij >= top - 1).any(axis=1))
    a = np.clip(np.rint(p + SHEET_ACROSS_PX * normal).astype(np.intp), 0, top)
    np.clip(ij, 0, top, out=ij)
    step = np.full(len(p), np.inf, np.float32)
    for d in (SHEET_ACROSS_PX, 2 * SHEET_ACROSS_PX):  # the desk goes on; a printed line does not
        b = np.clip(np.rint(p - d * normal).astype(np.intp), 0, top)
        np.minimum(step, _LOG[e.grey[a[:, 1], a[:, 0]]] - _LOG[e.grey[b[:, 1], b[:, 0]]], out=step)
    edge = (e.wide if wide else e.edges)[ij[:, 1], ij[:, 0]] > 0
    return inside & ((edge & (step > SHEET_EDGE_STEP)) | border)


def _sides_seen(e: _SheetEdges, quad: np.ndarray) -> np.ndarray:
    """The share of each side of ``quad`` (integer px corners of Otsu's outline) along
    which the sheet's edge is seen (:func:`_seen_along`, ``wide``: Otsu's outline lies a few
    px inside the edge, its corners rounded)."""
    centre = quad.mean(axis=0)
    out = np.zeros(4)
    for i in range(4):
        a, b = quad[i], quad[(i + 1) % 4]
        length = float(np.linalg.norm(b - a))
        if length < 2:
            return out
        t = np.linspace(0.05, 0.95, max(int(length * 0.9), 2))
        p = a + np.outer(t, b - a)
        nrm = np.array([-(b - a)[1], (b - a)[0]]) / length
        if nrm @ (centre - a) < 0:
            nrm = -nrm
        out[i] = _seen_along(e, p, nrm, wide=True).mean()
    return out


def _sheet_of_lines(e: _SheetEdges, hull: np.ndarray, lit_area: float) -> np.ndarray | None:
    """The sheet as four straight edges (px indices, TL, TR, BR, BL), or None: of the
    quadrilaterals made by two lines of each of the two directions of the lit blob's outline
    (``hull``, px indices) — OpenCV's Hough transform of the edges, the ``SHEET_LINES``
    strongest distinct lines within ``SHEET_LINE_TURN`` of each — that hold the whole blob, are covered by
    it for at least ``SHEET_LIT_SHARE`` and are seen as the sheet's edge along
    ``SHEET_LINE_SEEN`` of each side, the one seen along the most of its outline; its sides
    refitted to their edge pixels and moved ``SHEET_INSET_PX`` inwards. Each line's edge is judged once along its whole length
    (both ways round) and every candidate's sides read off its running sums."""
    import cv2

    h, w = e.shape
    votes = max(int(0.12 * min(h, w)), 20)
    got = cv2.HoughLines(e.canny, 1, np.pi / 180, votes)
    if got is None:
        return None
    hull = cv2.approxPolyDP(hull.astype(np.float32).reshape(-1, 1, 2), 1.0, True)
    hull = hull.reshape(-1, 2).astype(np.float64)
    rect = cv2.minAreaRect(hull.astype(np.float32))
    axis = np.radians(rect[2])  # one direction of the blob; the other is 90° from it
    fams: list[list[tuple[float, float]]] = [[], []]
    for rho, theta in got.reshape(-1, 2):
        # the line's direction is theta + 90°; its angle to the blob's axes, modulo 180°
        d = (theta + np.pi / 2 - axis) % np.pi
        near = np.radians(SHEET_LINE_TURN)
        fam = 0 if min(d, np.pi - d) <= near else 1 if abs(d - np.pi / 2) <= near else None
        if fam is None or len(fams[fam]) >= SHEET_LINES:
            continue
        if any(abs(rho - r) < 6 and abs(theta - t) < np.radians(3)
               or abs(rho + r) < 6 and abs(theta - t) > np.pi - np.radians(3)
               for r, t in fams[fam]):
            continue  # a near-duplicate of a stronger line
        fams[fam].append((float(rho), float(theta)))
    if len(fams[0]) < 2 or len(fams[1]) < 2:
        return None
    lines = np.array(fams[0] + fams[1])
    na = len(fams[0])
    rho, theta = lines[:, 0], lines[:, 1]
    nrm = np.stack([np.cos(theta), np.sin(theta)], axis=1)  # x cos + y sin = rho
    base = nrm * rho[:, None]
    u = np.stack([-np.sin(theta), np.cos(theta)], axis=1)
    # each line's edge seen, both ways round, by unit steps of its parameter t across the picture
    span = float(np.hypot(h, w))
    t_all = np.arange(-span, span + 1.0)
    seen = np.zeros((2, len(lines), len(t_all) + 1), np.int32)  # inside along +normal, −normal
    for i in range(len(lines)):
        p = base[i] + np.outer(t_all, u[i])
        keep = np.flatnonzero((p[:, 0] >= -1) & (p[:, 0] <= w + 1) & (p[:, 1] >= -1)
                              & (p[:, 1] <= h + 1))
        seen[0, i, keep + 1] = _seen_along(e, p[keep], nrm[i])
        seen[1, i, keep + 1] = _seen_along(e, p[keep], -nrm[i])
    np.cumsum(seen, axis=2, out=seen)
    # corners: every line of one direction with every line of the other
    ia, ib = np.triu_indices(na, 1)
    jc, jd = np.triu_indices(len(lines) - na, 1)
    jc, jd = jc + na, jd + na
    a1, a2 = np.repeat(ia, len(jc)), np.repeat(ib, len(jc))
    b1, b2 = np.tile(jc, len(ia)), np.tile(jd, len(ia))

    def cross(i, j):
        det = nrm[i, 0] * nrm[j, 1] - nrm[i, 1] * nrm[j, 0]
        with np.errstate(divide="ignore", invalid="ignore"):
            x = (rho[i] * nrm[j, 1] - rho[j] * nrm[i, 1]) / det
            y = (rho[j] * nrm[i, 0] - rho[i] * nrm[j, 0]) / det
        return np.stack([x, y], axis=-1)

    quads = np.stack([cross(a1, b1), cross(b1, a2), cross(a2, b2), cross(b2, a1)], axis=1)
    ok = np.isfinite(quads).all(axis=(1, 2))
    quads = np.where(ok[:, None, None], quads, 0.0)
    margin = 0.05 * max(h, w)
    ok &= ((quads[..., 0] > -margin) & (quads[..., 0] < w + margin)
           & (quads[..., 1] > -margin) & (quads[..., 1] < h + margin)).all(axis=1)
    edge = np.roll(quads, -1, axis=1) - quads
    nxt = np.roll(edge, -1, axis=1)
    turn = edge[..., 0] * nxt[..., 1] - edge[..., 1] * nxt[..., 0]
    ok &= (turn > 0).all(axis=1) | (turn < 0).all(axis=1)  # convex
    area = 0.5 * np.abs((quads[..., 0] * np.roll(quads[..., 1], -1, axis=1)
                         - quads[..., 1] * np.roll(quads[..., 0], -1, axis=1)).sum(axis=1))
    ok &= (area * SHEET_LIT_SHARE <= lit_area) & (area <= 0.97 * h * w)
    # the blob inside: every point of its outline on the inner side of each line
    centre = quads.mean(axis=1)
    sides = np.stack([b1, a2, b2, a1], axis=1)  # the line of each side, from corner k to k + 1
    sign = np.sign(np.einsum("nkd,nkd->nk", nrm[sides], centre[:, None, :]) - rho[sides])
    off = hull @ nrm.T - rho  # (points, lines)
    inside = (off[:, sides] * sign[None] >= -SHEET_HULL_SLACK * max(h, w)).all(axis=(0, 2))
    ok &= inside
    if not ok.any():
        return None
    # seen along each side: between the parameters of its two corners on its line
    seen_len = np.zeros(len(quads))
    worst = np.ones(len(quads))
    for k in range(4):
        line = sides[:, k]
        c0, c1 = quads[:, k], quads[:, (k + 1) % 4]
        t0 = np.einsum("nd,nd->n", c0 - base[line], u[line])
        t1 = np.einsum("nd,nd->n", c1 - base[line], u[line])
        lo_t, hi_t = np.minimum(t0, t1), np.maximum(t0, t1)
        i0 = np.clip(np.round(lo_t + span).astype(np.intp), 0, len(t_all))
        i1 = np.clip(np.round(hi_t + span).astype(np.intp), 0, len(t_all))
        way = (sign[:, k] < 0).astype(np.intp)
        got_k = seen[way, line, i1] - seen[way, line, i0]
        length = np.maximum(hi_t - lo_t, 1.0)
        seen_len += got_k
        worst = np.minimum(worst, got_k / length)
    ok &= worst >= SHEET_LINE_SEEN
    if not ok.any():
        return None
    best = quads[np.flatnonzero(ok)[np.argmax(seen_len[ok])]]
    pts = _nonzero_xy(e.edges).astype(np.float64)
    quad = _order_quad(best)
    if quad is None:
        return None
    refined = _lines_of_sides(pts, quad, band=3.0)
    return _inset(quad if refined is None else refined, SHEET_INSET_PX)


def _inset(quad: np.ndarray, d: float) -> np.ndarray:
    """A convex quadrilateral with each side moved inwards by ``d`` px."""
    centre = quad.mean(axis=0)
    lines = []
    for i in range(4):
        p, q = quad[i], quad[(i + 1) % 4]
        u = (q - p) / max(float(np.linalg.norm(q - p)), 1e-9)
        n = np.array([-u[1], u[0]])
        if n @ (centre - p) < 0:
            n = -n
        lines.append((p + d * n, u))
    out = _corners(lines)
    return quad if out is None else out


def _quad_of(hull: np.ndarray) -> np.ndarray | None:
    """Four corners of a convex outline: approxPolyDP with a growing tolerance, refined by
    fitting a line to each side's points."""
    import cv2

    peri = cv2.arcLength(hull.astype(np.float32).reshape(-1, 1, 2), True)
    quad = None
    for eps in (0.01, 0.02, 0.03, 0.05, 0.08):
        approx = cv2.approxPolyDP(hull.astype(np.float32).reshape(-1, 1, 2), eps * peri, True)
        if len(approx) == 4:
            quad = approx.reshape(4, 2).astype(np.float64)
            break
    if quad is None:
        return None
    # order: TL, TR, BR, BL by the picture's axes
    s, d = quad.sum(axis=1), quad[:, 0] - quad[:, 1]
    quad = np.array([quad[np.argmin(s)], quad[np.argmax(d)], quad[np.argmax(s)], quad[np.argmin(d)]])
    if len({tuple(q) for q in quad}) < 4:
        return None
    return quad


def _lines_of_sides(points: np.ndarray, quad: np.ndarray, band: float) -> np.ndarray | None:
    """Refine a quadrilateral by fitting a line to the ``points`` near each side."""
    import cv2

    lines = []
    for i in range(4):
        a, b = quad[i], quad[(i + 1) % 4]
        ab = b - a
        length = float(np.linalg.norm(ab))
        if length == 0:
            return None
        rel = points - a
        t = (rel @ ab) / length ** 2
        dist = np.abs(rel @ np.array([-ab[1], ab[0]]) / length)
        sel = points[(dist < band) & (t > 0.08) & (t < 0.92)]
        if len(sel) < 10:
            return None
        if len(sel) > 1500:
            sel = sel[:: len(sel) // 1500 + 1]
        vx, vy, x0, y0 = cv2.fitLine(sel.astype(np.float32), cv2.DIST_HUBER, 0, 0.01, 0.01).ravel()
        lines.append((np.array([x0, y0], float), np.array([vx, vy], float)))
    return _corners(lines)


def _corners(lines: list[tuple[np.ndarray, np.ndarray]]) -> np.ndarray | None:
    """Where each of four fitted lines (point, direction) meets the one before it (the last
    for the first), or None when two of them are parallel."""
    out = []
    for i in range(4):
        (p, u), (q, v) = lines[i - 1], lines[i]
        m = np.array([u, -v]).T
        if abs(np.linalg.det(m)) < 1e-9:
            return None
        s, _ = np.linalg.solve(m, q - p)
        out.append(p + s * u)
    return np.array(out)


def find_box(darkness: np.ndarray, margin: float = 0.0) -> np.ndarray | None:
    """The printed writing box in an (upright, roughly rectified) picture given as its
    darkness, 0–255 (for lines of any colour, the darkest channel's: ``print_darkness``):
    the largest roughly square four-sided outline of thin lines, its corners refined by
    line fits (TL, TR, BR, BL; continuous px), or None. ``margin``: a share of the long side
    of blank paper put around the picture first, so that a box whose side runs along its
    edge (a rectified sheet's, the box filling the paper's width) is looked for whole.

    When no outline closes (a faint or blurred print broken into dashes by the threshold, a
    side in a shadow), the box is looked for among the map's straight lines
    (:func:`_square_of_lines`)."""
    import cv2

    if margin > 0:
        pad = int(round(margin * max(darkness.shape)))
        box = find_box(cv2.copyMakeBorder(darkness, pad, pad, pad, pad, cv2.BORDER_CONSTANT,
                                          value=0.0))
        return None if box is None else box - pad
    h, w = darkness.shape
    # the darkness locally thresholded
    dark8 = np.clip(darkness, 0, 255).astype(np.uint8)
    bw = cv2.adaptiveThreshold(dark8, 255, cv2.ADAPTIVE_THRESH_MEAN_C, cv2.THRESH_BINARY,
                               31, -12)
    bw = cv2.morphologyEx(bw, cv2.MORPH_CLOSE, np.ones((3, 3), np.uint8))
    best = _largest_square(bw)
    if best is None:
        best = _square_of_lines(bw)
    if best is None:
        return None
    pts = _nonzero_xy(bw).astype(np.float64) + 0.5  # (x, y), row by row
    refined = _lines_of_sides(pts, best + 0.5, band=max(4.0, 0.012 * max(h, w)))
    return refined if refined is not None else best + 0.5


BOX_LINE_TURN = 12.0  # a side of the box runs within 12° of the rectified picture's axes
BOX_SIDE_SUPPORT = 0.85  # … is printed along 85 % of its length at least
BOX_SIDE_BEYOND = 0.3  # … and along less than 30 % of the way beyond its corners


def _square_of_lines(bw: np.ndarray) -> np.ndarray | None:
    """The largest roughly square box whose four sides are straight lines of the line map,
    each printed along ``BOX_SIDE_SUPPORT`` of its length between the corners and not going
    on beyond them (ruled or squared paper's lines do, and so does the sheet's edge): for a
    box whose outline does not close (a faint print broken by the threshold, a side in a
    shadow or half hidden). Lines from OpenCV's Hough transform on a half-size copy, in the
    angles of each axis only; the candidates' corners and areas are computed at once and
    their support checked from the largest down."""
    import cv2

    h, w = bw.shape
    small = cv2.resize(bw, (w // 2, h // 2), interpolation=cv2.INTER_AREA)
    small = (small >= 64).astype(np.uint8)
    votes = int(0.25 * min(h, w) / 2)
    turn = np.radians(BOX_LINE_TURN)
    step = np.pi / 360

    def lines_in(*ranges: tuple[float, float]) -> list[tuple[float, float]]:
        found = []
        for lo, hi in ranges:
            got = cv2.HoughLinesWithAccumulator(small, 1, step, votes, min_theta=lo,
                                                max_theta=hi)
            if got is not None:
                found.extend((float(v), 2.0 * float(r), float(t)) for r, t, v in got.reshape(-1, 3))
        found.sort(key=lambda x: -x[0])  # strongest first
        out: list[tuple[float, float]] = []
        for _, rho, theta in found:
            if any(abs(abs(rho) - abs(r)) < 0.015 * max(h, w) and abs(np.sin(theta - t)) < 0.05
                   for r, t in out):
                continue  # a near-duplicate of a stronger line
            out.append((rho, theta))
            if len(out) == 8:
                break
        return out

    along = lines_in((np.pi / 2 - turn, np.pi / 2 + turn))  # the horizontal sides
    across = lines_in((0.0, turn), (np.pi - turn, np.pi))  # the vertical ones
    if len(along) < 2 or len(across) < 2:
        return None
    # every crossing of a horizontal with a vertical line: x cos t + y sin t = rho for both
    ra, ta = np.array(along).T
    rc, tc = np.array(across).T
    det = np.cos(ta)[:, None] * np.sin(tc)[None] - np.sin(ta)[:, None] * np.cos(tc)[None]
    with np.errstate(divide="ignore", invalid="ignore"):
        x = (ra[:, None] * np.sin(tc)[None] - rc[None] * np.sin(ta)[:, None]) / det
        y = (rc[None] * np.cos(ta)[:, None] - ra[:, None] * np.cos(tc)[None]) / det
    cross = np.stack([x, y], axis=-1)  # (along, across, 2)
    ia, ib = np.triu_indices(len(along), 1)
    jc, jd = np.triu_indices(len(across), 1)
    a_, b_ = np.repeat(ia, len(jc)), np.repeat(ib, len(jc))
    c_, d_ = np.tile(jc, len(ia)), np.tile(jd, len(ia))
    quads = np.stack([cross[a_, c_], cross[a_, d_], cross[b_, d_], cross[b_, c_]], axis=1)
    ok = np.isfinite(quads).all(axis=(1, 2))
    sides = np.linalg.norm(np.roll(quads, -1, axis=1) - quads, axis=2)
    area = 0.5 * np.abs(np.einsum("ni,ni->n", quads[..., 0], np.roll(quads[..., 1], -1, axis=1))
                        - np.einsum("ni,ni->n", quads[..., 1], np.roll(quads[..., 0], -1, axis=1)))
    with np.errstate(invalid="ignore"):
        ok &= (area >= 0.06 * h * w) & (sides.min(axis=1) >= 0.8 * sides.max(axis=1))
    if not ok.any():
        return None
    near = cv2.dilate(bw, np.ones((5, 5), np.uint8)) > 0
    for n in np.flatnonzero(ok)[np.argsort(-area[ok], kind="stable")]:
        quad = _order_quad(quads[n])
        if quad is not None and all(_side_support(near, quad[q], quad[(q + 1) % 4])
                                    for q in range(4)):
            return quad - 0.5
    return None


def _order_quad(quad: np.ndarray) -> np.ndarray | None:
    """Four corners ordered TL, TR, BR, BL by the picture's axes, or None if not distinct."""
    s, d = quad.sum(axis=1), quad[:, 0] - quad[:, 1]
    out = np.array([quad[np.argmin(s)], quad[np.argmax(d)], quad[np.argmax(s)], quad[np.argmin(d)]])
    return out if len({tuple(np.round(q, 3)) for q in out}) == 4 else None


def _side_support(near: np.ndarray, a: np.ndarray, b: np.ndarray) -> bool:
    """Whether the line map shows a side from ``a`` to ``b`` along ``BOX_SIDE_SUPPORT`` of
    its length, and along less than ``BOX_SIDE_BEYOND`` of a tenth of it beyond each end."""
    h, w = near.shape
    length = float(np.linalg.norm(b - a))
    n = max(int(length / 2), 8)

    def share(t0: float, t1: float) -> float | None:
        t = np.linspace(t0, t1, n)
        p = a + np.outer(t, b - a)
        inside = (p[:, 0] >= 0) & (p[:, 0] < w) & (p[:, 1] >= 0) & (p[:, 1] < h)
        if inside.sum() < 0.5 * n:
            return None  # off the picture: nothing to see
        p = p[inside].astype(int)
        return float(near[p[:, 1], p[:, 0]].mean())

    on = share(0.05, 0.95)
    if on is None or on < BOX_SIDE_SUPPORT:
        return False
    return all((x is None or x < BOX_SIDE_BEYOND) for x in (share(-0.12, -0.03),
                                                              share(1.03, 1.12)))


def _largest_square(bw: np.ndarray) -> np.ndarray | None:
    """The largest roughly square four-sided outline among a line map's contours (integer
    px corners, TL, TR, BR, BL), or None."""
    import cv2

    h, w = bw.shape
    contours, _ = cv2.findContours(bw, cv2.RETR_LIST, cv2.CHAIN_APPROX_SIMPLE)
    best, best_area = None, 0.0
    for c in contours:
        area = cv2.contourArea(c)
        if area < 0.06 * h * w or area <= best_area:
            continue
        hull = cv2.convexHull(c)
        if cv2.contourArea(hull) > 1.15 * area:
            continue
        quad = _quad_of(hull.reshape(-1, 2).astype(np.float64))
        if quad is None:
            continue
        sides = [np.linalg.norm(quad[(i + 1) % 4] - quad[i]) for i in range(4)]
        if min(sides) / max(sides) < 0.8:
            continue
        if cv2.contourArea(quad.astype(np.float32)) < 0.9 * area:
            continue
        best, best_area = quad, area
    return best


def _without_markers(bgr, grey8, box_mm, size, frame, key, detection, pyramid=None) -> Located:
    h, w = grey8.shape
    quad = find_sheet(grey8, pyramid) if frame in ("auto", "box") else None
    detection["method"] = "sheet" if quad is not None else "whole image"
    if quad is not None:
        detection["sheet_corners_px"] = np.round(quad, 2).tolist()
        side = [np.linalg.norm(quad[(i + 1) % 4] - quad[i]) for i in range(4)]
        width, height = (side[0] + side[2]) / 2, (side[1] + side[3]) / 2
        ratio = max(width, height) / min(width, height)
        paper = min(PAPER_RATIOS, key=lambda p: abs(PAPER_RATIOS[p] - ratio))
        if abs(PAPER_RATIOS[paper] - ratio) < 0.12:
            ratio = PAPER_RATIOS[paper]
            detection["paper"] = paper
        long_px = SHEET_PX
        wp, hp = long_px / ratio, long_px
        if width >= height:  # lying sideways in the picture: turned clockwise to portrait
            dst = np.array([[wp, 0], [wp, hp], [0, hp], [0, 0]])
            sideways = True
        else:
            dst = np.array([[0, 0], [wp, 0], [wp, hp], [0, hp]])
            sideways = False
        import cv2

        to_sheet = cv2.getPerspectiveTransform(quad.astype(np.float32), dst.astype(np.float32))
        size_sheet = (int(round(long_px / ratio)), int(long_px))
        # dst for the sideways case is a clockwise-turned portrait: the map ends in portrait
        to_sheet = to_sheet.astype(np.float64)
    else:
        sideways = False
        f = SHEET_PX / max(h, w)
        to_sheet = _scale(f)
        size_sheet = (int(round(w * f)), int(round(h * f)))
    detection["sideways"] = sideways
    sheet_img = _warp(bgr, to_sheet, size_sheet)
    flat = flatten(sheet_img)
    box = None
    if frame in ("auto", "box"):
        dark = print_darkness(flat)
        dark *= 255.0
        # in a rectified sheet, the box may lie at its edge
        box = find_box(dark, margin=SHEET_PAD if quad is not None else 0.0)
    if box is not None:
        import cv2

        detection["box_found"] = True
        target = np.array([[0, 0], [WORK_PX, 0], [WORK_PX, WORK_PX], [0, WORK_PX]], float)
        sheet_to_work = cv2.getPerspectiveTransform(box.astype(np.float32), target.astype(np.float32))
        to_work = sheet_to_work @ to_sheet
        work = _warp(bgr, to_work, (WORK_PX, WORK_PX))
        loc = Located("box", work, to_work, _scale(size / WORK_PX), detection, False, True)
        box_img = _apply(np.linalg.inv(to_work), target)
        detection["box_corners_px"] = np.round(box_img, 2).tolist()
    else:
        detection["box_found"] = False
        loc = Located("ink", sheet_img, to_sheet, None, detection, False)
    return loc


def _box_from_layout(quad: np.ndarray, markers: sheet.Marker | tuple[sheet.Marker, ...],
                     box_mm: float, size: int) -> tuple[str, np.ndarray] | None:
    """(paper, image → box homography) from the sheet's outline and the page layout: the
    assignment of the outline's corners to the page's whose layout puts the seen markers (of
    one box) where they are (within ``LAYOUT_MM``) wins. None when no paper size and
    assignment fits."""
    import cv2

    markers = (markers,) if isinstance(markers, sheet.Marker) else tuple(markers)
    slot = markers[0].slot
    corners = np.concatenate([m.corners for m in markers])
    best = None
    for paper, (w, h) in sheet.PAPERS_MM.items():
        layout = sheet.sheet_layout(paper, box_mm)
        if slot >= len(layout.origins):
            continue
        ox, oy = layout.origins[slot]
        expected = np.concatenate([layout.geometry.markers[m.role] for m in markers]) + (ox, oy)
        page = np.array([[0, 0], [w, 0], [w, h], [0, h]], np.float32)
        for shift in range(4):
            src = np.roll(quad, -shift, axis=0).astype(np.float32)
            to_page = cv2.getPerspectiveTransform(src, page).astype(np.float64)
            err = float(np.abs(_apply(to_page, corners) - expected).max())
            if err < LAYOUT_MM and (best is None or err < best[0]):
                to_box = np.array([[size / box_mm, 0, -ox * size / box_mm],
                                   [0, size / box_mm, -oy * size / box_mm], [0, 0, 1.0]])
                best = (err, paper, to_box @ to_page)
    return None if best is None else (best[1], best[2])


def _turn_by_marker(loc: Located, marker: sheet.Marker) -> None:
    """Turn the work image so that the marker's up (its left side, bottom to top) is up."""
    c = _apply(loc.to_work, marker.corners)
    up = c[0] - c[3]
    ang = np.degrees(np.arctan2(up[0], -up[1]))  # 0: up; 90: up points right
    k = (-int(round(ang / 90.0))) % 4
    _turn_located(loc, k)
    loc.rotation_known = True
    loc.detection["turned_deg"] = (loc.detection.get("turned_deg", 0) + 90 * k) % 360


def _turn_located(loc: Located, k: int) -> None:
    """Turn the work image clockwise by k·90° (and its map with it)."""
    k %= 4
    if k == 0:
        return
    hh, ww = loc.work.shape[:2]
    loc.work = _rotated(loc.work, k)
    loc.to_work = _turn(k, ww, hh) @ loc.to_work


def _rotated(a: np.ndarray, k: int) -> np.ndarray:
    """``a`` turned clockwise by k·90°, in memory order: ``np.rot90(a, -k)`` copied, by
    OpenCV's rotation (the same values; a boolean mask is turned as its bytes)."""
    import cv2

    k %= 4
    if k == 0:
        return a
    code = (cv2.ROTATE_90_CLOCKWISE, cv2.ROTATE_180, cv2.ROTATE_90_COUNTERCLOCKWISE)[k - 1]
    if a.dtype == bool:
        return cv2.rotate(_as_u8(a), code).view(bool)
    return cv2.rotate(a, code)


# ---------------------------------------------------------------------------- cleaning

def flatten(bgr: np.ndarray, stroke_px: float | None = None) -> np.ndarray:
    """Each channel divided by the paper's brightness (a closing wider than the strokes, on a
    quarter-size copy, blurred): uneven light and soft shadows flattened to ~1."""
    import cv2

    h, w = bgr.shape[:2]
    f = 0.25
    small = cv2.resize(bgr, (max(int(w * f), 1), max(int(h * f), 1)), interpolation=cv2.INTER_AREA)
    k = int(max(5, (stroke_px or 0.03 * max(h, w)) * f * 2.5)) | 1
    kernel = np.ones((k, k), np.uint8)  # a square: separable, fast
    paper = cv2.morphologyEx(small, cv2.MORPH_CLOSE, kernel, borderType=cv2.BORDER_REPLICATE)
    paper = cv2.GaussianBlur(paper, (0, 0), 1.5)  # smooth the plateaus, keep shadow edges
    paper = cv2.resize(paper, (w, h), interpolation=cv2.INTER_LINEAR)
    # ≥ 0: an image over a positive brightness. (OpenCV's bounds, each channel's against the
    # same value, give numpy's maximum and minimum of these finite pictures in half the time.)
    den = cv2.max(paper, (0.03,) * 4, dst=paper)
    out = np.divide(bgr, den, out=den) if den.dtype == np.result_type(bgr, den) else bgr / den
    return cv2.min(out, (1.0,) * 4, dst=out)


def print_darkness(flat: np.ndarray) -> np.ndarray:
    """Darkness of the darkest channel, 0–1: printed lines of any colour show."""
    out = np.minimum(flat[..., 0], flat[..., 1])
    np.minimum(out, flat[..., 2], out=out)
    return np.subtract(1.0, out, out=out)


def ink_darkness(flat: np.ndarray) -> np.ndarray:
    """Darkness of the *brightest* channel: pens absorb all colours, printed grids one."""
    out = np.maximum(flat[..., 0], flat[..., 1])
    np.maximum(out, flat[..., 2], out=out)
    return np.subtract(1.0, out, out=out)


@dataclass(frozen=True)
class InkMask:
    ink: np.ndarray
    threshold: float
    noise: float
    contrast: float


def ink_mask(dark: np.ndarray, px_per_mm: float, min_contrast: float,
             follow_weak: bool = False, strong_ink: float = STRONG_INK,
             noise_devs: float = STRONG_NOISE) -> InkMask | None:
    """Hysteresis threshold of a darkness map; None when nothing stands ``min_contrast`` and
    ``noise_devs`` noise deviations out of the paper. Strong ink lies ``strong_ink`` and
    ``noise_devs`` deviations above the paper at least (``STRONG_INK``, ``STRONG_NOISE``; a faint writing's
    second reading: ``FAINT_STRONG_INK``, ``FAINT_NOISE``). (The legacy ``min_contrast`` of
    ``characters.segmentation`` is an Otsu class difference of a whole image and does not
    apply to a flattened darkness map, where faint pencil under a shadow is ~0.1.)

    Weak ink is kept within a pen's width of strong ink; with ``follow_weak`` every weak
    blob that touches strong ink is kept whole (hysteresis by connectivity), so that a faint
    pencil stroke that reaches the strong threshold only here and there is kept all along.
    That is for paper with nothing printed in the ink map (this project's sheet, whose grid is
    light red): on ruled or squared paper the weak ink would follow the printed lines across
    the page."""
    import cv2

    d = cv2.GaussianBlur(dark.astype(np.float32, copy=False), (0, 0), 0.8)
    sample, med, noise = _paper_level(d)
    top = float(np.percentile(sample, 99.7, overwrite_input=True))
    if top - med < max(min_contrast, noise_devs * noise):
        return None
    cand = d[d > med + 3 * noise]
    if cand.size < 20:
        return None
    v8 = np.clip(cand * 255, 0, 255).astype(np.uint8).reshape(-1, 1)
    t_otsu, _ = cv2.threshold(v8, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    strong_t = max(float(t_otsu) / 255, med + noise_devs * noise, med + strong_ink)
    weak_t = max(med + 4 * noise, med + 0.45 * (strong_t - med), med + MIN_INK_CONTRAST)
    strong = d >= strong_t
    weak = d >= weak_t
    if follow_weak:  # every weak blob that holds strong ink
        n, labels = cv2.connectedComponents(weak.astype(np.uint8), connectivity=8)
        keep = np.zeros(n, bool)
        keep[labels[strong]] = True
        keep[0] = False
        ink = strong | np.take(keep, labels)
    else:  # weak ink only next to strong ink (at most a pen's width away)
        grow = max(1, int(round(0.8 * px_per_mm)))
        near = cv2.dilate(strong.astype(np.uint8), cv2.getStructuringElement(
            cv2.MORPH_ELLIPSE, (2 * grow + 1, 2 * grow + 1))) > 0
        ink = strong | (weak & near)
    contrast = float(np.percentile(d[ink], 90, overwrite_input=True)) - med if ink.any() else 0.0
    if contrast < min_contrast:
        return None
    return InkMask(ink, strong_t, noise, contrast)


def _blobs(ink: np.ndarray) -> tuple[int, np.ndarray, np.ndarray]:
    """The ink's 8-connected blobs: (count with the background, labels, stats) as OpenCV's
    ``connectedComponentsWithStats`` gives them."""
    import cv2

    n, labels, stats, _ = cv2.connectedComponentsWithStats(ink.astype(np.uint8), connectivity=8)
    return n, labels, stats


def pen_width(ink: np.ndarray, blobs: tuple[int, np.ndarray, np.ndarray] | None = None
              ) -> float:
    """The writing's line width (px): mean width of the largest blobs (4 × the mean distance
    to the edge, as for a band), so that dust does not count. ``blobs``: :func:`_blobs` of
    ``ink``, if made already."""
    import cv2

    n, labels, stats = blobs if blobs is not None else _blobs(ink)
    if n <= 1:
        return 0.0
    areas = stats[1:, cv2.CC_STAT_AREA]
    big = np.r_[False, areas >= 0.5 * areas.max()]
    mask = labels > 0 if big[1:].all() else np.take(big, labels)
    return segment._line_width(mask)


def remove_specks(ink: np.ndarray, min_extent_px: float, dot_px: float = 0.0,
                  near_px: float = 0.0) -> tuple[np.ndarray, int]:
    """Drop dust: blobs spanning less than ``min_extent_px``, and blobs shorter than ``dot_px``
    (a pen's dot is longer) that lie farther than ``near_px`` from every longer blob — the
    pieces of a dry-pen stroke lie close to each other and stay (checked twice, so that a
    chain of pieces is kept)."""
    kept, removed, _ = _drop_specks(ink, min_extent_px, dot_px, near_px)
    return kept, removed


def _drop_specks(ink: np.ndarray, min_extent_px: float, dot_px: float = 0.0,
                 near_px: float = 0.0, blobs: tuple[int, np.ndarray, np.ndarray] | None = None
                 ) -> tuple[np.ndarray, int, int]:
    """:func:`remove_specks`, and the largest extent (px) of a blob kept (0 if none): the
    kept blobs are whole blobs of ``ink``, so this is what ``segment.specks_only`` would
    measure on the result. ``blobs``: :func:`_blobs` of ``ink``, if made already."""
    import cv2

    n, labels, stats = blobs if blobs is not None else _blobs(ink)
    if n <= 1:
        return ink, 0, 0
    extent = np.r_[0, np.maximum(stats[1:, cv2.CC_STAT_WIDTH], stats[1:, cv2.CC_STAT_HEIGHT])]
    keep = extent >= max(min_extent_px, 1.0)
    keep[0] = False
    if dot_px > min_extent_px:
        small = keep & (extent < dot_px)
        kept = keep & ~small
        for _ in range(2):
            if not small.any() or not kept.any():
                break
            dist = cv2.distanceTransform((~np.take(kept, labels)).astype(np.uint8), cv2.DIST_L2, 3)
            # each small blob's distance to the nearest kept one: the least over its pixels
            on = np.take(small, labels)
            nearest = np.full(n, np.inf)
            np.minimum.at(nearest, labels[on], dist[on])
            close = small & (nearest <= near_px)
            kept |= close
            small &= ~close
        keep = kept
    out = labels > 0 if keep[1:].all() else np.take(keep, labels)
    return out, int(n - 1 - keep.sum()), int(extent[keep].max()) if keep.any() else 0


def line_map(flat: np.ndarray) -> np.ndarray:
    """Where anything printed or written is, in any colour: the darkest channel's darkness
    above the paper's noise (for finding printed lines, which the ink map may keep only in
    pieces)."""
    import cv2

    d = cv2.GaussianBlur(print_darkness(flat), (0, 0), 0.8)
    _, med, noise = _paper_level(d)
    return d > med + max(5 * noise, 0.03)


def _paper_level(d: np.ndarray) -> tuple[np.ndarray, float, float]:
    """The paper's level in a darkness map and its noise: the median of every third pixel
    each way, and 1.4826 × their median absolute deviation (a robust σ); with the sample, a
    copy the medians reorder in place (order statistics do not depend on the order)."""
    sample = d[::3, ::3].flatten()
    med = float(np.median(sample, overwrite_input=True))
    dev = sample - med
    noise = float(np.median(np.abs(dev, out=dev), overwrite_input=True)) * 1.4826 + 1e-4
    return sample, med, noise


def remove_straight_lines(ink: np.ndarray, lines_bw: np.ndarray, min_len_px: float,
                          max_width_px: float = np.inf, flat: np.ndarray | None = None
                          ) -> tuple[np.ndarray, int]:
    """Thin printed straight lines across the picture (ruled or squared paper, a grey or
    photocopied grid) — not handwriting.

    A line is a Hough line of ``lines_bw`` (anything printed or written, :func:`line_map`)
    that runs, solid or dashed, from one edge of the picture to the other (within 3 %): it
    covers at least 40 % of that span, and at least 30 % of each sixth of it (a stroke with
    other lines crossing its prolongation does not); and the ink map shows it in at least
    four of the sixths (a coloured grid line, absent from the ink map, is left alone even
    where a stroke runs along it). It is refitted to its printed pixels, its width is
    measured across it (:func:`line_widths`: at half height, and its ink's), and it is cut
    out of the ink only if it is clearly thinner than the writing (at most 0.7 of its mean
    width) or lighter. Ink that runs across the line farther than the
    line's own ink is wide stays — a stroke crossing it at any angle, or running along it
    wider than it — and with ``flat`` (the flattened colour picture) ink of another colour
    than the print (the direction of its channels' darkness), or clearly darker, stays even
    where it is as thin as the line. Lines wider than ``max_width_px`` are never print.
    """
    import cv2

    if not ink.any() or not lines_bw.any():
        return ink, 0
    h, w = ink.shape
    u8 = lines_bw.astype(np.uint8)
    half = cv2.resize(u8, (w // 2, h // 2), interpolation=cv2.INTER_AREA) > 0
    lines = cv2.HoughLines(half.astype(np.uint8), 1, np.pi / 360,
                           threshold=int(0.2 * min_len_px))
    if lines is None:
        return ink, 0
    lines = lines.reshape(-1, 2) * [2.0, 1.0]  # ρ back to full-size pixels
    grown = cv2.dilate(u8, np.ones((3, 3), np.uint8)) > 0
    ink_grown = shade = None  # made when a line passes the first checks (most do not)
    reach = max(6.0, 1.5 * max_width_px) if np.isfinite(max_width_px) else 8.0
    out = ink.copy()
    bands = np.zeros((h, w), bool)
    taken = np.zeros((h, w), bool)  # the lines found so far (strongest first)
    removed = 0
    candidates: list[tuple[tuple[slice, slice], np.ndarray, float, float, np.ndarray]] = []
    done: list[tuple[float, float]] = []
    lines = lines[:400]  # strongest first; a Hough line a little tilted off a print is a
    cos = [float(np.cos(theta)) for theta in lines[:, 1]]  # rival of its own
    sin = [float(np.sin(theta)) for theta in lines[:, 1]]
    # most lines do not reach both edges in the printed map (the first checks below): those
    # are known beforehand, all lines at once, and passed over
    maybe = _may_reach_edges(lines[:, 0], np.array(cos), np.array(sin), grown, min_len_px)
    for i, (rho, theta) in enumerate(lines):
        if not maybe[i] and len(candidates) < 60:
            continue  # (it would be passed over below, or come after the last candidate)
        c, sn = cos[i], sin[i]
        mid = float(rho) - (c * w + sn * h) / 2  # the line's signed offset from the centre
        # a line near one already looked at (its ρ moves with θ) is the same print
        if any(_same_line((mid, float(theta)), seen) for seen in done):
            continue
        if len(candidates) >= 60:
            break
        t = np.arange(-(h + w), h + w, 1.0)  # the line x·cos θ + y·sin θ = ρ at 1 px steps
        xs, ys = c * rho - t * sn, sn * rho + t * c
        inside = (xs >= 0) & (xs < w) & (ys >= 0) & (ys < h)
        xs, ys = xs[inside].astype(int), ys[inside].astype(int)
        if len(xs) < min_len_px:
            continue
        near = grown[ys, xs]
        idx = np.flatnonzero(near)
        # printed lines run edge to edge (of the box, or of the page)
        if len(idx) == 0 or idx[0] > 0.03 * len(xs) or idx[-1] < 0.97 * len(xs) - 1:
            continue
        run = near[idx[0]:idx[-1] + 1]
        parts = np.array_split(run, 6)  # solid or dashed all along, not a stroke + crossings
        if run.mean() < 0.4 or min(float(p.mean()) for p in parts) < 0.3:
            continue
        # the Hough line is a few px and ±½° off (a wide print has many): refit it to the
        # printed pixels within 4 px of it, twice, the second time robustly (a crossing
        # stroke is a few among many; 300 of them are enough for a straight line)
        p0, p1 = np.array([xs[0], ys[0]], float), np.array([xs[-1], ys[-1]], float)
        for robust in (False, True):
            x0, y0 = np.clip(np.floor(np.minimum(p0, p1)).astype(int) - 5, 0, None)
            x1, y1 = np.ceil(np.maximum(p0, p1)).astype(int) + 6
            near_line = np.zeros((min(y1, h) - y0, min(x1, w) - x0), np.uint8)
            cv2.line(near_line, (int(round(p0[0])) - x0, int(round(p0[1])) - y0),
                     (int(round(p1[0])) - x0, int(round(p1[1])) - y0), 1, 9)
            own = _nonzero_xy((near_line > 0) & lines_bw[y0:y1, x0:x1])
            if len(own) <= 20:
                break
            own = (own[::max(1, len(own) // 300)] + [x0, y0]).astype(np.float32)
            vx, vy, cx, cy = cv2.fitLine(own, cv2.DIST_HUBER if robust else cv2.DIST_L2,
                                         0, 0.01, 0.01).ravel()
            d = np.array([vx, vy], float)
            c0 = np.array([cx, cy], float)
            p0 = c0 + d * float(np.dot(p0 - c0, d))
            p1 = c0 + d * float(np.dot(p1 - c0, d))
        fit = _line_params(p0, p1, w, h)  # where the print is: its (offset, θ) is taken
        if any(_same_line(fit, seen) for seen in done):
            continue
        done.append(fit)
        # and in the ink along most of its length: a line the ink map does not show (a
        # coloured grid) is no business of the ink, even where a stroke runs along it
        if ink_grown is None:
            ink_grown = cv2.dilate(ink.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
        steps = np.linspace(0.0, 1.0, max(int(np.linalg.norm(p1 - p0)), 2))[:, None]
        on = np.clip(np.rint(p0 + steps * (p1 - p0)).astype(int), 0, [w - 1, h - 1])
        # the lines already taken are no evidence for this one (a stroke prolonged across
        # ruled lines is not a line): it is judged where it crosses none of them
        free = ~taken[on[:, 1], on[:, 0]]
        if free.mean() < 0.5:
            continue
        lit = np.array_split(grown[on[:, 1], on[:, 0]][free], 6)
        if np.mean(np.concatenate(lit)) < 0.4 or min(float(p.mean()) for p in lit) < 0.3:
            continue
        in_ink = np.array_split(ink_grown[on[:, 1], on[:, 0]][free], 6)
        if sum(float(p.mean()) >= 0.05 for p in in_ink) < 4:
            continue
        if shade is None:
            shade = line_shade(flat, lines_bw)
        lw, ink_w = line_widths(shade, ink, p0, p1, reach, exclude=taken)
        if not np.isfinite(lw) or lw > max_width_px:
            continue  # wider than print (a stroke with its prolongation, say): not a line
        # the ink of a thin line is no wider than the line and its blur (where the ink map
        # shows the line only under a stroke lying on it, it would measure the stroke)
        ink_w = min(ink_w, lw + 1.5)
        k = int(np.ceil(ink_w)) + 4  # the line's ink, and the refit's error either side
        band = np.zeros((h, w), np.uint8)
        cv2.line(band, (int(round(p0[0])), int(round(p0[1]))),
                 (int(round(p1[0])), int(round(p1[1]))), 1, k)
        # the band is kept as its bounding box (where all of it lies) and what it covers there
        bx, by, bw_, bh_ = cv2.boundingRect(band)
        box = np.s_[by:by + bh_, bx:bx + bw_]
        normal = np.array([-(p1 - p0)[1], (p1 - p0)[0]]) / max(float(np.linalg.norm(p1 - p0)), 1e-9)
        candidates.append((box, band[box] > 0, lw, ink_w, normal))
        taken[box] |= band[box] > 0
    if not candidates:
        return ink, 0
    on_lines = np.zeros((h, w), bool)
    for box, band, *_ in candidates:
        on_lines[box] |= band
    rest = ink & ~on_lines
    writing_width = segment._line_width(ink, rest) if rest.sum() >= 20 else np.inf
    darkness = ink_darkness(flat) if flat is not None else None
    writing_dark = float(np.median(darkness[rest])) if darkness is not None and \
        rest.sum() >= 20 else np.inf
    # each band is looked at in its box: every pixel of it is there, in the same order
    for box, band, lw, ink_w, normal in candidates:
        lighter = darkness is not None and \
            float(np.median(darkness[box][band & lines_bw[box]])) <= 0.6 * writing_dark
        if lw > max_width_px or (lw > 0.7 * writing_width and not lighter):
            continue  # as wide and dark as the writing, or wider than print: not print
        bands[box] |= band
        # ink that runs across the line farther than the line's own ink is wide is a stroke
        # crossing it or lying along it wider than the line: an opening by a segment across
        # the line keeps exactly that
        runs = _runs_across(out, normal, ink_w + 2.0, box)
        out_here = out[box]  # (a view: cutting there cuts the ink)
        cut = band & out_here & ~runs
        if flat is not None and cut.any():
            # ink of another colour or clearly darker than the print along the line stays;
            # a colour is the direction of the darkness of its channels (the same for a
            # blurred line's pale edge as for its core), the print's is the line's pixels'
            flat_here = flat[box]
            line_px = band & lines_bw[box] & ~runs
            dk = 1.0 - flat_here[line_px if line_px.sum() >= 20 else cut]
            print_tone = np.median(_tone(dk), axis=0)
            print_dark = float(np.percentile(dk.min(axis=1), 90))
            here = 1.0 - flat_here[cut]
            other = (np.abs(_tone(here) - print_tone).max(axis=1) > PRINT_COLOUR_TOL) | \
                (here.min(axis=1) > print_dark + PRINT_DARKER_TOL)
            keep = np.zeros_like(cut)
            keep[cut] = other
            cut &= ~keep
        if cut.any():
            out_here &= ~cut
            removed += 1
    if removed:  # what is left wholly on the lines (where two printed lines cross) is print too
        n, labels, stats, _ = cv2.connectedComponentsWithStats(out.astype(np.uint8),
                                                               connectivity=8)
        inside = np.bincount(labels[bands & out], minlength=n)
        total = np.maximum(stats[:, cv2.CC_STAT_AREA], 1)
        printed = inside >= 0.9 * total
        printed[0] = False
        out &= ~np.take(printed, labels)
    return out, removed


def _as_u8(mask: np.ndarray) -> np.ndarray:
    """A mask as uint8 for OpenCV (set pixels nonzero): a uint8 mask as it is, a boolean
    one's own bytes (no copy) when it is contiguous, else converted."""
    if mask.dtype == np.uint8:
        return mask
    if mask.dtype == bool and mask.flags.c_contiguous:
        return mask.view(np.uint8)
    return mask.astype(np.uint8)


def _nonzero_xy(mask: np.ndarray) -> np.ndarray:
    """(x, y) of a mask's set pixels, row by row: ``np.argwhere(mask)[:, ::-1]`` by OpenCV's
    ``findNonZero`` (int32, the same order)."""
    import cv2

    nz = cv2.findNonZero(_as_u8(mask))
    return nz.reshape(-1, 2) if nz is not None else np.zeros((0, 2), np.int32)


def _may_reach_edges(rho: np.ndarray, cos: np.ndarray, sin: np.ndarray, grown: np.ndarray,
                     min_len_px: float) -> np.ndarray:
    """Per line ``x·cos θ + y·sin θ = ρ``, False when it certainly fails the first checks of
    :func:`remove_straight_lines` — at least ``min_len_px`` of it inside the picture, sampled
    at the same 1 px steps, with a pixel of ``grown`` within the first and the last 3 % of
    it — else True (it may pass, or this could not tell: that function checks it as before).

    The samples are the same numbers: the span inside the picture (an interval of steps, each
    coordinate being monotonic in the step) is found from its closed form and then checked
    step by step at both of its ends, and only the first and last 3 % of it are read.
    """
    h, w = grown.shape
    n_lines = len(rho)
    if n_lines == 0:
        return np.zeros(0, bool)
    t_min, t_max = -(h + w), h + w - 1  # the steps np.arange(-(h + w), h + w, 1.0) takes
    a, b = cos * rho, sin * rho  # x = a − t·sin θ, y = b + t·cos θ (as there)

    def inside(t: np.ndarray) -> np.ndarray:
        xs, ys = a[:, None] - t * sin[:, None], b[:, None] + t * cos[:, None]
        return (xs >= 0) & (xs < w) & (ys >= 0) & (ys < h)

    # the span in closed form: t·sin θ ∈ (a − w, a] and t·cos θ ∈ [−b, h − b)
    lo = np.full(n_lines, float(t_min))
    hi = np.full(n_lines, float(t_max))
    with np.errstate(divide="ignore", invalid="ignore"):
        for k, lo_k, hi_k in ((sin, a - w, a), (cos, -b, h - b)):
            pos, neg = k > 0, k < 0
            lo = np.where(pos, np.maximum(lo, lo_k / k), np.where(neg, np.maximum(lo, hi_k / k), lo))
            hi = np.where(pos, np.minimum(hi, hi_k / k), np.where(neg, np.minimum(hi, lo_k / k), hi))
    off = np.arange(-2, 3, dtype=float)
    start = np.clip(np.ceil(lo), t_min, t_max)
    end = np.clip(np.floor(hi), t_min, t_max)
    ts0, ts1 = start[:, None] + off, end[:, None] + off
    in0, in1 = inside(ts0), inside(ts1)
    in0[ts0 < t_min] = False  # steps before the first and after the last are not taken
    in0[ts0 > t_max] = False
    in1[ts1 < t_min] = False
    in1[ts1 > t_max] = False
    # exact when each window steps from outside to inside (or inside to outside) once
    clear = ~in0[:, 0] & in0[:, -1] & in1[:, 0] & ~in1[:, -1] & \
        (np.diff(in0.astype(np.int8), axis=1) >= 0).all(axis=1) & \
        (np.diff(in1.astype(np.int8), axis=1) <= 0).all(axis=1)
    first = start + off[np.argmax(in0, axis=1)]
    last = end + off[in1.shape[1] - 1 - np.argmax(in1[:, ::-1], axis=1)]
    n = (last - first + 1).astype(np.int64)
    # short ones fail; the closed form is off by far less than a step (rounding), so a span
    # it makes four steps shorter than the least length is short, exact or not
    out = (~clear | (n >= min_len_px)) & (end - start + 5 >= min_len_px)
    check = np.flatnonzero(out & clear)
    if len(check) == 0:
        return out
    n_c, f_c = n[check], first[check]
    ac, bc = a[check][:, None], b[check][:, None]
    sc, cc = sin[check][:, None], cos[check][:, None]
    # a grown pixel at some step j ≤ 0.03·n, and at some step j ≥ 0.97·n − 1 (and < n)
    head_0 = np.zeros_like(n_c)
    head_n = np.floor(0.03 * n_c).astype(np.int64) + 1
    tail_0 = np.maximum(np.ceil(0.97 * n_c - 1).astype(np.int64), 0)
    for j0, count in ((head_0, head_n), (tail_0, n_c - tail_0)):
        j = j0[:, None] + np.arange(max(int(count.max()), 1))[None, :]
        valid = j < (j0 + count)[:, None]
        t = f_c[:, None] + np.where(valid, j, 0)
        xs, ys = (ac - t * sc).astype(int), (bc + t * cc).astype(int)
        hit = grown[np.clip(ys, 0, h - 1), np.clip(xs, 0, w - 1)] & valid
        out[check[~hit.any(axis=1)]] = False
    return out


def _tone(dark: np.ndarray) -> np.ndarray:
    """Per row of channel darknesses (n, 3), its direction: the colour, whatever its depth."""
    return dark / np.maximum(np.linalg.norm(dark, axis=1, keepdims=True), 1e-6)


def _line_params(p0, p1, w: int, h: int) -> tuple[float, float]:
    """The line through ``p0`` and ``p1`` as Hough's θ ∈ [0, π) and its signed offset from
    the centre of a w × h picture (ρ less the centre's projection on the normal)."""
    d = np.asarray(p1, float) - np.asarray(p0, float)
    theta = float(np.arctan2(d[0], -d[1])) % np.pi  # the normal (cos θ, sin θ) ⊥ d
    c, sn = np.cos(theta), np.sin(theta)
    rho = float(p0[0] * c + p0[1] * sn)
    return rho - (c * w + sn * h) / 2, theta


def _same_line(a: tuple[float, float], b: tuple[float, float]) -> bool:
    """Two lines as (offset from the centre, θ) within 4 px and 0.03 rad of each other (θ
    near 0 and near π with opposite offsets are the same direction)."""
    (ma, ta), (mb, tb) = a, b
    if abs(ta - tb) > np.pi / 2:
        tb, mb = tb + (np.pi if tb < ta else -np.pi), -mb
    return abs(ma - mb) < 4 and abs(ta - tb) < 0.03


def line_shade(flat: np.ndarray | None, lines_bw: np.ndarray) -> np.ndarray:
    """What a printed line's width is measured on: the darkest channel's darkness of the
    flattened picture (a line of any colour shows), or the line map itself without it."""
    if flat is None:
        return lines_bw.astype(np.float32)
    return print_darkness(flat).astype(np.float32, copy=False)


def line_widths(shade: np.ndarray, ink: np.ndarray, p0, p1, reach: float,
                step: float = 0.5, exclude: np.ndarray | None = None) -> tuple[float, float]:
    """A straight line's width measured *across* it, from ``p0`` to ``p1`` (x, y px): at
    samples 2 px apart along it, the profile of ``shade`` on the line's normal within
    ``reach`` px either side is read, and the line's width there is the run, around the
    darkest point near the centre (±3 px: a detected line may be off its middle), of the
    profile above half its height over the paper (full width at half maximum, blur
    included); its ink width is the run of ``ink`` there. Returns a low percentile of each
    over the samples where the line shows (``LINE_WIDTH_PCT``: a stroke crossing the line,
    or running along it for most of its length, only widens it), or NaN when fewer than ten
    do. Samples on ``exclude`` (other lines) are left out."""
    import cv2

    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    length = float(np.linalg.norm(p1 - p0))
    if length < 20:
        return np.nan, np.nan
    d = (p1 - p0) / length
    n = np.array([-d[1], d[0]])
    s = np.arange(0.03 * length, 0.97 * length, 3.0)
    o = np.arange(-reach, reach + step / 2, step)
    pts = p0 + s[:, None, None] * d + o[None, :, None] * n  # samples × offsets × (x, y)
    mx, my = pts[..., 0].astype(np.float32), pts[..., 1].astype(np.float32)
    prof = cv2.remap(np.asarray(shade, np.float32), mx, my, cv2.INTER_LINEAR,
                     borderMode=cv2.BORDER_CONSTANT, borderValue=np.nan)
    inked = cv2.remap(_as_u8(ink), mx, my, cv2.INTER_NEAREST,
                      borderMode=cv2.BORDER_CONSTANT, borderValue=0) > 0
    inside = ~np.isnan(prof).any(axis=1)
    if exclude is not None:
        mid = p0 + s[:, None] * d
        cx = np.clip(np.rint(mid[:, 0]).astype(int), 0, exclude.shape[1] - 1)
        cy = np.clip(np.rint(mid[:, 1]).astype(int), 0, exclude.shape[0] - 1)
        inside &= ~exclude[cy, cx]
    prof, inked = prof[inside], inked[inside]
    if len(prof) < 10:
        return np.nan, np.nan
    centre = np.abs(o) <= 3.0
    m = np.flatnonzero(centre)[0] + np.argmax(prof[:, centre], axis=1)
    rows = np.arange(len(prof))
    base = prof.min(axis=1)
    peak = prof[rows, m]
    above = prof >= (base + 0.5 * (peak - base))[:, None]
    width = _run_through(above, m) * step
    ink_width = np.where(inked[rows, m], _run_through(inked, m), 0) * step
    shows = peak - base > 0.03
    if shows.sum() < 10:
        return np.nan, np.nan
    inks = inked[rows, m] & shows
    lw = float(np.percentile(width[shows], LINE_WIDTH_PCT))
    return lw, float(np.percentile(ink_width[inks], LINE_WIDTH_PCT)) if inks.sum() >= 10 else lw


def _run_through(on: np.ndarray, m: np.ndarray) -> np.ndarray:
    """Per row of ``on``, the length of the run of True through column ``m`` (0 if off)."""
    idx = np.arange(on.shape[1])[None, :]
    left = np.where(~on & (idx < m[:, None]), idx, -1).max(axis=1)
    right = np.where(~on & (idx > m[:, None]), idx, on.shape[1]).min(axis=1)
    return np.where(on[np.arange(len(m)), m], right - left - 1, 0)


def _runs_across(mask: np.ndarray, normal: np.ndarray, length: float,
                 box: tuple[slice, slice] | None = None) -> np.ndarray:
    """The pixels of ``mask`` on a run longer than ``length`` px along ``normal``: an opening
    by a segment of that length in that direction. With ``box`` (row and column slices)
    only there: the opening is made on the box and a margin twice the segment's reach (an
    opening sees no farther; at the picture's edges the margin is the edge, as it is for
    the whole picture)."""
    import cv2

    L = int(np.ceil(length)) | 1
    kernel = np.zeros((L + 2, L + 2), np.uint8)
    c = (L + 1) / 2
    a = np.asarray(normal, float) * (L - 1) / 2
    cv2.line(kernel, (int(round(c - a[0])), int(round(c - a[1]))),
             (int(round(c + a[0])), int(round(c + a[1]))), 1, 1)
    if box is None:
        return cv2.morphologyEx(mask.astype(np.uint8), cv2.MORPH_OPEN, kernel) > 0
    rows, cols = box
    margin = 2 * (L + 2) + 2
    y0, x0 = max(rows.start - margin, 0), max(cols.start - margin, 0)
    y1, x1 = min(rows.stop + margin, mask.shape[0]), min(cols.stop + margin, mask.shape[1])
    opened = cv2.morphologyEx(mask[y0:y1, x0:x1].astype(np.uint8), cv2.MORPH_OPEN, kernel)
    return opened[rows.start - y0:rows.stop - y0, cols.start - x0:cols.stop - x0] > 0


# -------------------------------------------------------------------------- extracting

def extract_photo(image: np.ndarray, reference: ReferenceCharacter, box_mm: float,
                  frame: str = "auto", key: str | None = None,
                  config: SegmentationConfig | None = None) -> segment.ExtractedWriting:
    """A photo or scan of a writing → per-stroke waypoints in the box frame (S×S px) and
    statuses; see the module docstring. ``key`` (a writing key) makes a labelled sheet of
    another writing a refusal. Raises :class:`Refused` (a one-line DataError) when the photo
    cannot be read honestly."""
    cfg = config or SegmentationConfig()
    size = reference.image_size
    loc = locate(image, box_mm, size, frame, key)
    det = loc.detection
    det["frame"] = loc.frame
    work = loc.work
    hh, ww = work.shape[:2]
    if loc.frame in ("markers", "box"):
        px_mm = WORK_PX / box_mm
    elif "paper" in det:
        px_mm = max(hh, ww) / max(sheet.PAPERS_MM[det["paper"]])
    else:
        px_mm = max(hh, ww) / 300.0  # unknown scale: as if the picture spanned a page
    flat = flatten(work, stroke_px=8.0 * px_mm)
    dark = ink_darkness(flat)
    band = int(round((BORDER_MASK if loc.border_mask else 0.02) * max(hh, ww)))
    if band > 0:
        dark[:band], dark[-band:], dark[:, :band], dark[:, -band:] = 0, 0, 0, 0
    lines_bw = None
    # a faint writing (pencil in dim light, blurred) may nowhere reach the strong threshold:
    # on the printed sheet, whose box holds nothing the ink map shows, a box left with no
    # writing is read once more with a lower one, still FAINT_NOISE noise deviations above
    # the paper, and only if its lines are pencil-thin (what the flattening leaves of a hard
    # shadow's edge is a faint band 5–10 mm wide). (Not on other paper: there a faint grey or
    # coloured ruling on a blank page is read as faint writing.)
    readings = [(False, STRONG_INK, STRONG_NOISE)]
    if loc.own_sheet:
        readings.append((True, FAINT_STRONG_INK, FAINT_NOISE))
    for faint, strong_ink, noise_devs in readings:
        m = ink_mask(dark, px_mm, MIN_INK_CONTRAST, follow_weak=loc.own_sheet,
                     strong_ink=strong_ink, noise_devs=noise_devs)
        if m is None:
            why = "nothing darker than the paper in the box"
            continue
        ink = _drop_edge_blobs(m.ink, band + int(round(EDGE_BAND * max(hh, ww))))
        if lines_bw is None:
            lines_bw = line_map(flat)
            if band > 0:  # the box's own border is no line across the box
                lines_bw[:band], lines_bw[-band:], lines_bw[:, :band], lines_bw[:, -band:] = (
                    0, 0, 0, 0)
        ink, n_lines = remove_straight_lines(ink, lines_bw, 0.45 * min(hh, ww),
                                             PRINTED_LINE_MM * px_mm, flat)
        blobs = _blobs(ink)
        pw = pen_width(ink, blobs)
        if faint and pw > FAINT_WIDTH_MM * px_mm:
            why = "only a faint band wider than a pencil line (a shadow's edge), no writing"
            continue
        ink, n_specks, widest = _drop_specks(ink, SPECK_MM * px_mm, DOT_WIDTHS * pw,
                                             max(GAP_MM * px_mm, 2.5 * pw), blobs)
        det.update({"ink_threshold": round(m.threshold, 4), "paper_noise": round(m.noise, 4),
                    "printed_lines_removed": n_lines, "specks_removed": n_specks})
        if ink.any() and widest >= NO_INK_MM * px_mm:  # (segment.specks_only)
            if faint:
                det["faint_ink"] = True
            break
        why = "only specks in the box, no writing"
    else:
        return _no_ink(reference, loc, why)
    if loc.rotation_known:
        return _segment_turned(loc, ink, 0, reference, cfg)
    ink_frames: dict[int, tuple[np.ndarray, np.ndarray]] = {}  # each turn in the ink frame
    choice, rival = _orientation(ink, reference, loc, ink_frames)
    if rival is None:
        return _segment_turned(loc, ink, choice, reference, cfg, ink_frames.get(choice))
    # the writing fits about as well turned: read it both ways; if the readings agree the
    # choice does not matter, else it is refused (sideways sheet) or doubtful (upright)
    first = _segment_turned(_copy(loc), ink, choice, reference, cfg, ink_frames.get(choice))
    second = _segment_turned(_copy(loc), ink, rival, reference, cfg, ink_frames.get(rival))
    differ = _waypoints_differ(first, second)
    det = first.detection
    det["orientation_readings_differ_px"] = round(differ, 2)
    if differ <= AGREE_PX:
        det["orientation"] = (f"ambiguous, but both readings agree within {differ:.1f} px: "
                              "either way gives the same waypoints")
        return first
    if det.get("method") == "sheet" and det.get("sideways"):
        raise Refused("the sheet lies sideways in the photo and the writing does not show "
                      "which way is up: turn the photo upright, or use the printed sheet "
                      "(its markers fix the orientation)")
    if choice % 2 == 0 and rival % 2 == 1 and det.get("method") == "whole image" \
            and loc.work.shape[1] > 1.15 * loc.work.shape[0]:
        raise Refused("the picture is landscape, shows no sheet edge or markers, and the "
                      "writing does not show which way is up: turn the photo upright, or "
                      "use the printed sheet (its markers fix the orientation)")
    det["orientation"] = ("read as photographed: the writing fits about as well turned by "
                          f"{90 * ((rival - choice) % 4)}° (the readings differ by "
                          f"{differ:.1f} px); the sheet's markers would make it certain")
    return first


def _copy(loc: Located) -> Located:
    from dataclasses import replace

    return replace(loc, detection=dict(loc.detection))


def _waypoints_differ(a: segment.ExtractedWriting, b: segment.ExtractedWriting) -> float:
    """Largest per-stroke mean distance (box px) between two readings of the same writing."""
    worst = 0.0
    for p, q in zip(a.waypoints, b.waypoints, strict=True):
        if not (np.isfinite(p).all() and np.isfinite(q).all()):
            if np.isfinite(p).all() != np.isfinite(q).all():
                return float("inf")
            continue
        worst = max(worst, float(np.linalg.norm(p - q, axis=1).mean()))
    return worst


def _segment_turned(loc: Located, ink: np.ndarray, k: int, reference: ReferenceCharacter,
                    cfg: SegmentationConfig,
                    in_ink_frame: tuple[np.ndarray, np.ndarray] | None = None
                    ) -> segment.ExtractedWriting:
    """Segment the cleaned ink of ``loc`` turned by ``k`` quarter turns; waypoints in the box
    (or, in the ink frame, the ink-normalised) S×S frame. ``in_ink_frame``: what
    ``segment.normalise`` gives for the turned ink in the ink frame, if made already."""
    size = reference.image_size
    det = loc.detection
    to_work = loc.to_work
    if k:
        # the map of the work image turned (the image itself is not needed from here on)
        hh, ww = loc.work.shape[:2]
        to_work = _turn(k, ww, hh) @ to_work
        ink = _rotated(ink, k)
        det["turned_deg"] = (det.get("turned_deg", 0) + 90 * k) % 360
    ref_box = reference.ink_bbox()
    if loc.frame == "ink":
        coverage, tr = in_ink_frame or segment.normalise(ink, size, "ink", ref_box)
        coverage = _drop_dust(coverage, DUST_PX)
        h3 = np.vstack([tr, [0, 0, 1.0]]) @ to_work
        w = segment.segment_coverage(coverage, reference, cfg, "ink", "hysteresis", tr, GAP_PX)
        return _finish(w, h3, det)
    to_box = loc.work_to_box @ to_work  # image → box S px
    u0, v0, u1, v1 = ink_bbox(ink)
    r0, q0, r1, q1 = (np.array(ref_box) * WORK_PX / size)
    scale = min((r1 - r0) / max(u1 - u0, 1.0), (q1 - q0) / max(v1 - v0, 1.0))
    if scale <= 1 / ZOOM_BELOW:
        coverage, tr = segment.normalise(ink, size, "box")
        coverage = _drop_dust(coverage, DUST_PX)
        w = segment.segment_coverage(coverage, reference, cfg, loc.frame, "hysteresis", tr, GAP_PX)
        return _finish(w, to_box, det)
    # a small writing: segment it zoomed to the reference's size, then map back into the box
    coverage, tr = in_ink_frame or segment.normalise(ink, size, "ink", ref_box)
    coverage = _drop_dust(coverage, DUST_PX)
    det["zoomed"] = round(float(tr[0, 0] * WORK_PX / size), 3)
    zw = segment.segment_coverage(coverage, reference, cfg, loc.frame, "hysteresis", tr, GAP_PX)
    zoom_to_box = loc.work_to_box @ np.linalg.inv(np.vstack([tr, [0, 0, 1.0]]))
    wps = zw.waypoints.map(lambda s: _apply(zoom_to_box, s) if np.isfinite(s).all() else s)
    box_cov, box_tr = segment.normalise(ink, size, "box")
    reg = (zoom_to_box @ np.vstack([zw.registration, [0, 0, 1.0]]))[:2]
    w = segment.ExtractedWriting(
        zw.char, wps, zw.statuses, np.round(255 * (1.0 - box_cov)).astype(np.uint8), zw.frame,
        zw.binarisation, box_tr, reg, zw.unexplained_px, zw.issues)
    return _finish(w, to_box, det)


def _finish(w: segment.ExtractedWriting, h3: np.ndarray, det: dict) -> segment.ExtractedWriting:
    from dataclasses import replace

    return replace(w, homography=h3, detection=det)


def _drop_dust(coverage: np.ndarray, min_px: float) -> np.ndarray:
    """Ink blobs of the S×S coverage spanning less than ``min_px`` are dust left by cleaning
    (pieces of printed lines, paper texture), not writing."""
    ink = coverage >= 0.5
    kept, dropped = remove_specks(ink, min_px)
    if not dropped:
        return coverage
    return np.where(ink & ~kept, 0.0, coverage).astype(coverage.dtype)


def _no_ink(reference: ReferenceCharacter, loc: Located, why: str) -> segment.ExtractedWriting:
    h3 = loc.work_to_box @ loc.to_work if loc.work_to_box is not None else None
    return segment.no_ink_writing(reference, loc.frame, why, loc.detection, h3)


def _drop_edge_blobs(ink: np.ndarray, band: int, share: float = 0.5) -> np.ndarray:
    """Blobs that lie mostly (``share``) within ``band`` of the picture's edge are what is left
    of the printed border, a shadow's edge, the desk or the page's edge, not writing (a stroke
    that runs into the edge lies mostly inside)."""
    import cv2

    n, labels = cv2.connectedComponents(ink.astype(np.uint8), connectivity=8)
    if n <= 1:
        return ink
    ink = ink.astype(bool, copy=False)
    edge = np.zeros(ink.shape, bool)
    edge[:band], edge[-band:], edge[:, :band], edge[:, -band:] = True, True, True, True
    near = np.bincount(labels[edge & ink], minlength=n)
    drop = near > share * np.bincount(labels[ink], minlength=n)  # each blob's area
    drop[0] = False
    return ink & ~np.take(drop, labels) if drop.any() else ink.astype(bool)


def _orientation(ink: np.ndarray, reference: ReferenceCharacter, loc: Located,
                 in_ink_frame: dict[int, tuple[np.ndarray, np.ndarray]] | None = None
                 ) -> tuple[int, int | None]:
    """(clockwise quarter turns that put the writing upright, the rival turn when the fit
    cannot tell them apart, else None) — without markers.

    The sheet's shape settles quarter turns (a page is portrait); what it cannot settle — 0°
    or 180°, or every turn when no sheet is seen — is judged by how well the reference fits
    the writing turned each way (capped symmetric chamfer in the ink frame). A turn the
    picture's own orientation does not suggest is taken only when it fits clearly better
    (``TURN_GAIN``); a rival within that margin is returned for :func:`extract_photo` to read
    both ways. ``in_ink_frame`` (if given) receives, per turn, the turned ink normalised to
    the ink frame (``segment.normalise``'s coverage and transform).
    """
    det = loc.detection
    on_sheet = det.get("method") == "sheet"
    candidates = (0, 2) if on_sheet else (0, 1, 2, 3)
    size = reference.image_size
    ref_box = reference.ink_bbox()
    ref_dt = _reference_distance_map(reference)
    ref_pts = reference.waypoints.concatenated()
    residual = {}
    for k in candidates:
        # (a turned copy in memory order: the normalising reads it several times)
        turned = _rotated(ink, k)
        cov, tr = segment.normalise(turned, size, "ink", ref_box)
        if in_ink_frame is not None:
            in_ink_frame[k] = (cov, tr)
        mask = cov >= 0.5
        if not mask.any():
            continue
        skel = skeleton.thin(mask, "guo_hall")
        uv = np.argwhere(skel)[:, ::-1] + 0.5
        if len(uv) < 3:
            continue
        a = _sample(_distance_map(skel), ref_pts)
        b = _sample(ref_dt, uv)
        residual[k] = 0.5 * (float(np.minimum(a, register.CHAMFER_CAP_PX).mean())
                             + float(np.minimum(b, register.CHAMFER_CAP_PX).mean()))
    if 0 not in residual:
        return 0, None
    det["orientation_residual_px"] = {str(90 * k): round(v, 3) for k, v in residual.items()}
    best = min(residual, key=residual.get)
    r0 = residual[0]
    if on_sheet and det.get("sideways"):
        choice = best  # both readings are a quarter turn from the picture: no prior
    else:
        choice = best if residual[best] <= TURN_GAIN * r0 else 0
    rival = min((k for k in residual if k != choice), key=residual.get, default=None)
    if rival is None or residual[rival] * TURN_GAIN >= residual[choice]:
        return choice, None
    return choice, rival


_REF_DT: dict[int, tuple[ReferenceCharacter, np.ndarray]] = {}


def _reference_distance_map(reference: ReferenceCharacter) -> np.ndarray:
    """The distance map of the reference's skeleton (computed once per reference object)."""
    hit = _REF_DT.get(id(reference))
    if hit is not None and hit[0] is reference:
        return hit[1]
    dt = _distance_map(skeleton.thin(reference.image < 128, "guo_hall"))
    dt.setflags(write=False)
    if len(_REF_DT) >= 32:
        _REF_DT.clear()
    _REF_DT[id(reference)] = (reference, dt)
    return dt


def _distance_map(mask: np.ndarray) -> np.ndarray:
    """Distance (px) from every pixel to the nearest True pixel of ``mask``."""
    import cv2

    return cv2.distanceTransform((~mask).astype(np.uint8), cv2.DIST_L2, 5)


def _sample(dmap: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """``dmap`` at continuous points (nearest pixel; outside the map: the cap)."""
    h, w = dmap.shape
    c = np.floor(uv).astype(int)
    inside = (c[:, 0] >= 0) & (c[:, 0] < w) & (c[:, 1] >= 0) & (c[:, 1] < h)
    out = np.full(len(uv), register.CHAMFER_CAP_PX)
    out[inside] = dmap[c[inside, 1], c[inside, 0]]
    return out


def extract(image: np.ndarray, reference: ReferenceCharacter, frame: str = "auto",
            box_mm: float = 200.0, key: str | None = None,
            config: SegmentationConfig | None = None) -> segment.ExtractedWriting:
    """One entry for every frame: ``auto`` and ``markers`` run the photo pipeline
    (:func:`extract_photo`); ``box`` (the image is the character box: resized only) and
    ``ink`` (the ink's extent is the box) run :func:`~teachingbot_cli.characters.segment.
    extract_writing`, as the simulated study does."""
    if frame in ("auto", "markers"):
        return extract_photo(image, reference, box_mm, frame, key, config)
    if frame in ("box", "ink"):
        return segment.extract_writing(image, reference, frame, config)  # type: ignore[arg-type]
    raise DataError(f"unknown frame {frame!r}: use {', '.join(FRAMES)}")


def read_labels(image: np.ndarray, box_mm: float, size: int = 128) -> list[sheet.SheetLabel]:
    """The sheet labels a picture shows: through the markers when they are seen (exact, fast),
    else by searching the picture for a QR code."""
    _, grey8 = prepare(image)
    markers = sheet.detect_markers(grey8, box_mm)
    if markers:
        return _marked_labels(grey8, markers, box_mm, size)
    lab = sheet.decode_label(sheet.shrink(grey8, 2000 / max(grey8.shape)))
    return [lab] if lab is not None else []


def _marked_labels(grey8: np.ndarray, markers, box_mm: float, size: int) -> list[sheet.SheetLabel]:
    """The labels of the boxes ``markers`` (detected in ``grey8``) place."""
    labels = []
    for s in sorted({m.slot for m in markers}):
        fix = sheet.locate_box(markers, s, box_mm, size)
        if fix is not None:
            lab = sheet.read_label(grey8, fix.homography, box_mm, size)
            if lab is not None:
                labels.append(lab)
    return labels


@dataclass(frozen=True)
class ViewCheck:
    """Whether a camera frame is good enough to keep: the sheet (or its markers) in view and
    sharp. ``sharpness`` is the 99.5th percentile of |Laplacian| of the upright box (or sheet)
    over its grey range: blur lowers it whatever the lighting."""

    ok: bool
    reason: str
    sharpness: float
    labels: tuple[sheet.SheetLabel, ...] = ()


def check_view(image: np.ndarray, box_mm: float, min_sharpness: float) -> ViewCheck:
    import cv2

    bgr, grey8 = prepare(image)
    markers = sheet.detect_markers(grey8, box_mm)
    fix = None
    if markers:
        slot = max({m.slot for m in markers}, key=lambda s: sum(m.slot == s for m in markers))
        fix = sheet.locate_box(markers, slot, box_mm, 128)
    if fix is not None:
        to_work = _scale(WORK_PX / 128) @ fix.homography
        region = _warp(bgr, to_work, (WORK_PX, WORK_PX))
        labels = tuple(_marked_labels(grey8, markers, box_mm, 128))
    else:
        quad = find_sheet(grey8)
        if quad is None:
            return ViewCheck(False, "neither the sheet's markers nor the sheet's edges are in "
                             "view: hold the whole sheet in front of the camera", 0.0)
        target = np.array([[0, 0], [600, 0], [600, 848], [0, 848]], np.float32)
        to_work = cv2.getPerspectiveTransform(quad.astype(np.float32), target)
        region = _warp(bgr, to_work, (600, 848))
        labels = ()
    g = cv2.cvtColor((region * 255).astype(np.uint8), cv2.COLOR_BGR2GRAY)
    lap = np.abs(cv2.Laplacian(g, cv2.CV_32F, ksize=3))
    lo, hi = np.percentile(g, [1, 99])
    sharp = float(np.percentile(lap, 99.5)) / max(float(hi - lo), 1.0)
    if sharp < min_sharpness:
        return ViewCheck(False, f"the picture is blurred (sharpness {sharp:.2f} < "
                         f"{min_sharpness:g}): hold the sheet still and let the camera focus",
                         sharp, labels)
    return ViewCheck(True, "", sharp, labels)
