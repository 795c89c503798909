"""The printable practice sheet: writing boxes at true scale, fiducial markers and a label each.

A photo of a sheet must say *which* writing it holds and *where* the character box is, exactly.
Each box on a sheet therefore carries

- four ArUco markers (OpenCV's ``DICT_4X4_50``), two above and two below its corners, whose ids
  say which box of the page (``slot``) and which corner (top-left, top-right, bottom-right,
  bottom-left) they belong to — so the box's position, size, perspective *and* which way is up
  follow from any one marker, and from four with sixteen corners to spare;
- a QR code with the writing's label (:class:`SheetLabel`: participant, writing key, box
  size, slot), read back by :func:`read_label`;
- a thin grey border and, optionally, a practice grid (田字格 or 米字格) in light red.

All geometry is in millimetres, page frame: origin at the page's top-left corner, ``x`` right,
``y`` down. The box frame (:func:`box_geometry`) has its origin at the box's top-left corner;
the markers and the QR code are placed relative to the box only, so that a photo of one box
needs nothing of the page around it. The box maps to the S×S pixel frame of
:mod:`~teachingbot_cli.characters.page` by ``u = x / box_mm · S``, ``v = y / box_mm · S``.

The printed character is never shown on the sheet (only its code point): pre-test and
evaluation writings are done without the reference.
"""

from __future__ import annotations

import os
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np

from teachingbot_cli.errors import DataError

PAPERS_MM = {"a4": (210.0, 297.0), "letter": (215.9, 279.4)}
MIN_MARGIN_MM = 4.0  # printers leave 3–5 mm unprinted
SPACING_MM = 8.0  # between the cells of a page with several boxes
ARUCO_DICT = "DICT_4X4_50"
MARKERS_PER_BOX = 4
MAX_SLOTS = 50 // MARKERS_PER_BOX  # ids 4·slot … 4·slot + 3 of a 50-marker dictionary
ROLES = ("top-left", "top-right", "bottom-right", "bottom-left")
LABEL_PREFIX = "TB1"
BORDER_MM = 0.35
BORDER_GREY = 0.55  # the printed box border: mid grey, lighter than any pen
GRID_BGR = (175, 175, 250)  # light red: seen by the writer, absent from the ink map (BGR)
GRIDS = ("none", "tian", "mi")
QR_SCALE = 1.5


def marker_mm(box_mm: float) -> float:
    """Side of the markers of a box: a tenth of the box, 10–20 mm."""
    return float(min(20.0, max(10.0, 0.1 * box_mm)))


def gap_mm(box_mm: float) -> float:
    """Between a marker and the box edge."""
    return 0.15 * marker_mm(box_mm)


@dataclass(frozen=True)
class BoxGeometry:
    """Everything printed for one box, in the box frame (mm, origin at the box's top-left)."""

    box_mm: float
    markers: dict[int, np.ndarray]  # role index → (4, 2) corners TL, TR, BR, BL of the marker
    qr: tuple[float, float, float]  # x, y, side of the QR code's square (quiet zone included)
    text: tuple[float, float]  # centre of the human-readable label line

    @property
    def cell(self) -> tuple[float, float, float, float]:
        """(x0, y0, x1, y1) of everything printed for the box (box frame)."""
        m, g = marker_mm(self.box_mm), gap_mm(self.box_mm)
        return 0.0, min(-(m + g), self.qr[1]), self.box_mm, self.box_mm + m + g


def box_geometry(box_mm: float) -> BoxGeometry:
    """Markers above (top-left, top-right) and below (bottom-right, bottom-left) the box's
    corners, flush with its sides; the QR code (1.3 × the marker side, so that a module is
    ~0.8 mm at a 200 mm box) between the top markers; the text between the bottom ones."""
    m, g, b = marker_mm(box_mm), gap_mm(box_mm), float(box_mm)

    def square(x: float, y: float) -> np.ndarray:
        return np.array([[x, y], [x + m, y], [x + m, y + m], [x, y + m]])

    markers = {0: square(0.0, -g - m), 1: square(b - m, -g - m),
               2: square(b - m, b + g), 3: square(0.0, b + g)}
    q = QR_SCALE * m
    qr = (b / 2 - q / 2, -g - q, q)
    return BoxGeometry(b, markers, qr, (b / 2, b + g + m / 2))


@dataclass(frozen=True)
class SheetLabel:
    """What a box's QR code says: whose writing, which one, the box's size and its place on
    the page (``slot``, which also names its markers)."""

    participant: str
    key: str
    box_mm: float
    slot: int

    def encode(self) -> str:
        for name in ("participant", "key"):
            if "|" in getattr(self, name):
                raise DataError(f"a sheet label's {name} cannot contain '|'")
        return "|".join((LABEL_PREFIX, self.participant, self.key, f"{self.box_mm:g}",
                         str(self.slot)))

    @classmethod
    def decode(cls, text: str) -> SheetLabel | None:
        """The label of a QR text, or None if it is not a TeachingBot sheet label."""
        parts = text.split("|")
        if len(parts) != 5 or parts[0] != LABEL_PREFIX:
            return None
        try:
            return cls(parts[1], parts[2], float(parts[3]), int(parts[4]))
        except ValueError:
            return None

    @property
    def base_key(self) -> str:
        return base_key(self.key)


def printable(text: str) -> str:
    """``text`` with every non-ASCII character as its code point: the sheet never shows the
    character itself (and needs no CJK font)."""
    return "".join(c if ord(c) < 128 else f"U+{ord(c):04X}" for c in text)


class WritingKey(NamedTuple):
    """A writing's key in its session, ``<char>/<phase>/<trial>`` and, for the k-th time the
    same writing is asked for again, ``/retry<k>`` (``木/pretest/1/retry1``): the name of its
    recording, its manifest entry and its sheet's label."""

    char: str
    phase: str
    trial: int
    attempt: int = 0

    def __str__(self) -> str:
        key = f"{self.char}/{self.phase}/{self.trial}"
        return key if self.attempt == 0 else f"{key}/retry{self.attempt}"


_KEY = re.compile(r"(?P<char>[^/]+)/(?P<phase>[a-z_]+)/(?P<trial>\d+)(?:/retry(?P<attempt>\d+))?")


def parse_key(key: str) -> WritingKey | None:
    """The parts of a writing key, or None when ``key`` is not one."""
    m = _KEY.fullmatch(key)
    if m is None:
        return None
    return WritingKey(m["char"], m["phase"], int(m["trial"]), int(m["attempt"] or 0))


def base_key(key: str) -> str:
    """A writing key without its retry suffix (``木/pretest/1/retry1`` → ``木/pretest/1``): a
    retry is written on a fresh copy of the same sheet."""
    parts = parse_key(key)
    return key if parts is None else str(parts._replace(attempt=0))


@dataclass(frozen=True)
class SheetLayout:
    """Where the boxes of one page go: ``origins[slot]`` is the box's top-left corner (page mm)."""

    paper: str
    box_mm: float
    origins: tuple[tuple[float, float], ...]

    @property
    def size_mm(self) -> tuple[float, float]:
        return PAPERS_MM[self.paper]

    @property
    def geometry(self) -> BoxGeometry:
        return box_geometry(self.box_mm)


def sheet_layout(paper: str, box_mm: float) -> SheetLayout:
    """As many boxes as fit the page (at most ``MAX_SLOTS``), centred, row by row."""
    paper = paper.lower()
    if paper not in PAPERS_MM:
        raise DataError(f"paper {paper!r}: use one of {', '.join(PAPERS_MM)}")
    if not box_mm > 0:
        raise DataError(f"the box size must be positive, got {box_mm:g} mm")
    w, h = PAPERS_MM[paper]
    geo = box_geometry(box_mm)
    x0, y0, x1, y1 = geo.cell
    cw, ch = x1 - x0, y1 - y0 + 6.0  # + a line of text room below the bottom markers
    usable_w, usable_h = w - 2 * MIN_MARGIN_MM, h - 2 * MIN_MARGIN_MM - 8.0  # header line
    cols = int((usable_w + SPACING_MM) // (cw + SPACING_MM))
    rows = int((usable_h + SPACING_MM) // (ch + SPACING_MM))
    if cols < 1 or rows < 1:
        raise DataError(f"a {box_mm:g} mm box with its markers ({cw:.0f} × {ch:.0f} mm) does not "
                        f"fit on {paper} paper ({w:g} × {h:g} mm with {MIN_MARGIN_MM:g} mm "
                        "margins): use a smaller page.char_box_m or larger paper")
    n = min(cols * rows, MAX_SLOTS)
    grid_w = cols * cw + (cols - 1) * SPACING_MM
    grid_h = rows * ch + (rows - 1) * SPACING_MM
    left = (w - grid_w) / 2
    top = 8.0 + (h - 8.0 - grid_h) / 2
    origins = []
    for k in range(n):
        r, c = divmod(k, cols)
        origins.append((left + c * (cw + SPACING_MM) - x0, top + r * (ch + SPACING_MM) - y0))
    return SheetLayout(paper, float(box_mm), tuple(origins))


# ------------------------------------------------------------------------------ patterns

def marker_bits(marker_id: int) -> np.ndarray:
    """The marker's cells (6×6 with its black border; True = black)."""
    import cv2

    d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, ARUCO_DICT))
    img = cv2.aruco.generateImageMarker(d, int(marker_id), 6)
    return img < 128


def qr_modules(text: str) -> np.ndarray:
    """The QR code of ``text`` as modules (True = black), its quiet zone included."""
    import cv2

    params = cv2.QRCodeEncoder.Params()
    params.correction_level = cv2.QRCodeEncoder_CORRECT_LEVEL_L
    enc = cv2.QRCodeEncoder.create(params) if hasattr(cv2.QRCodeEncoder, "create") \
        else cv2.QRCodeEncoder(params)
    img = enc.encode(text)
    return img < 128


@dataclass(frozen=True)
class SheetPage:
    """One printed page: its layout and the label of each box (None leaves a box unused)."""

    layout: SheetLayout
    labels: tuple[SheetLabel | None, ...]
    header: str = ""
    captions: tuple[str, ...] = ()
    grid: str = "none"


def _cells_to_rects(cells: np.ndarray, x: float, y: float, side: float
                    ) -> list[tuple[float, float, float, float]]:
    """Black cells as rectangles (x, y, w, h), runs of a row merged."""
    n = cells.shape[0]
    cell = side / n
    out = []
    for r in range(n):
        c = 0
        while c < n:
            if cells[r, c]:
                start = c
                while c < n and cells[r, c]:
                    c += 1
                out.append((x + start * cell, y + r * cell, (c - start) * cell, cell))
            else:
                c += 1
    return out


def page_items(page: SheetPage) -> dict[str, list]:
    """What is printed on a page, in page mm: black rectangles (markers, QR), the box borders,
    the grid lines and the text lines."""
    geo = page.layout.geometry
    b = geo.box_mm
    rects, borders, grid, texts = [], [], [], []
    if page.header:
        texts.append((page.layout.size_mm[0] / 2, 6.0, page.header, 2.6))
    for slot, ((ox, oy), label) in enumerate(zip(page.layout.origins, page.labels, strict=False)):
        if label is None:
            continue
        for role, corners in geo.markers.items():
            x, y = corners[0] + (ox, oy)
            rects += _cells_to_rects(marker_bits(MARKERS_PER_BOX * slot + role), x, y,
                                     marker_mm(b))
        qx, qy, qs = geo.qr
        rects += _cells_to_rects(qr_modules(label.encode()), qx + ox, qy + oy, qs)
        borders.append((ox, oy, b))
        if page.grid in ("tian", "mi"):
            grid += [((ox + b / 2, oy), (ox + b / 2, oy + b)), ((ox, oy + b / 2), (ox + b, oy + b / 2))]
        if page.grid == "mi":
            grid += [((ox, oy), (ox + b, oy + b)), ((ox + b, oy), (ox, oy + b))]
        caption = page.captions[slot] if slot < len(page.captions) else printable(label.key)
        tx, ty = geo.text
        texts.append((tx + ox, ty + oy, caption, min(3.0, marker_mm(b) * 0.2)))
    return {"rects": rects, "borders": borders, "grid": grid, "texts": texts}


def render_page(page: SheetPage, px_per_mm: float) -> np.ndarray:
    """The page as a BGR uint8 image at ``px_per_mm`` (OpenCV; what a perfect print looks like).

    Used to synthesise photos; the printable files come from :func:`write_sheets`.
    """
    import cv2

    w, h = page.layout.size_mm
    W, H = int(round(w * px_per_mm)), int(round(h * px_per_mm))
    ss = 4 if px_per_mm < 8 else 2
    k = px_per_mm * ss
    img = np.full((H * ss, W * ss, 3), 255, np.uint8)
    items = page_items(page)
    shift = 4

    def pt(x: float, y: float) -> tuple[int, int]:
        return int(round((x * k - 0.5) * (1 << shift))), int(round((y * k - 0.5) * (1 << shift)))

    for a, b in items["grid"]:
        _dashed(img, np.array(a) * k, np.array(b) * k, GRID_BGR, max(1, int(round(0.3 * k))),
                dash=3.0 * k)
    grey = int(round(255 * BORDER_GREY))
    for ox, oy, b in items["borders"]:
        cv2.rectangle(img, pt(ox, oy), pt(ox + b, oy + b), (grey, grey, grey),
                      max(1, int(round(BORDER_MM * k))), cv2.LINE_AA, shift)
    for x, y, rw, rh in items["rects"]:
        x0, y0 = int(round(x * k)), int(round(y * k))
        x1, y1 = int(round((x + rw) * k)), int(round((y + rh) * k))
        img[y0:y1, x0:x1] = 0
    for x, y, text, size_mm in items["texts"]:
        scale = size_mm * k / 22.0
        thick = max(1, int(round(scale * 1.6)))
        (tw, th), _ = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, scale, thick)
        cv2.putText(img, text, (int(x * k - tw / 2), int(y * k + th / 2)),
                    cv2.FONT_HERSHEY_SIMPLEX, scale, (60, 60, 60), thick, cv2.LINE_AA)
    return cv2.resize(img, (W, H), interpolation=cv2.INTER_AREA)


def _dashed(img: np.ndarray, a: np.ndarray, b: np.ndarray, colour, thickness: int,
            dash: float) -> None:
    import cv2

    length = float(np.linalg.norm(b - a))
    n = max(int(length / dash), 1)
    for i in range(0, n, 2):
        p = a + (b - a) * (i / n)
        q = a + (b - a) * (min(i + 1, n) / n)
        cv2.line(img, tuple(int(v) for v in p), tuple(int(v) for v in q), colour, thickness,
                 cv2.LINE_AA)


def write_sheets(pages: Sequence[SheetPage], path: str | os.PathLike[str],
                 dpi: int = 300) -> list[Path]:
    """Print the pages: one multi-page PDF (vector, exact physical size), or PNG files at
    ``dpi`` (``F.png`` for one page, ``F-01.png``, ``F-02.png`` … for several)."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    from matplotlib.backends.backend_pdf import PdfPages
    from matplotlib.patches import PathPatch, Rectangle
    from matplotlib.path import Path as MplPath

    out = Path(path)
    suffix = out.suffix.lower()
    if suffix not in (".pdf", ".png"):
        raise DataError(f"{out}: the sheet is written as .pdf or .png")
    if not pages:
        raise DataError("no writings to print")
    out.parent.mkdir(parents=True, exist_ok=True)

    def figure(page: SheetPage, raster_dpi: float | None = None):
        w, h = page.layout.size_mm
        if raster_dpi:  # whole pixels at exactly dpi/25.4 px per mm: the page is ≤ ½ px short
            w = round(w / 25.4 * raster_dpi) / raster_dpi * 25.4
            h = round(h / 25.4 * raster_dpi) / raster_dpi * 25.4
        fig = plt.figure(figsize=(w / 25.4, h / 25.4))
        ax = fig.add_axes((0.0, 0.0, 1.0, 1.0))
        ax.set_xlim(0, w)
        ax.set_ylim(h, 0)
        ax.set_axis_off()
        items = page_items(page)
        pt_per_mm = 72 / 25.4
        for a, b in items["grid"]:
            ax.plot([a[0], b[0]], [a[1], b[1]], color=tuple(c / 255 for c in GRID_BGR[::-1]),
                    lw=0.3 * pt_per_mm, ls=(0, (3 / 0.3, 3 / 0.3)), solid_capstyle="butt")
        # patches are added as artists: the limits are fixed above, and add_patch would walk
        # every segment of the cells' path to update the data limits (two thirds of the time)
        for ox, oy, b in items["borders"]:
            ax.add_artist(Rectangle((ox, oy), b, b, fill=False, ec=(BORDER_GREY,) * 3,
                                    lw=BORDER_MM * pt_per_mm))
        if items["rects"]:  # every black cell in one compound path: one object per page
            r = np.asarray(items["rects"], float)
            x0, y0, x1, y1 = r[:, 0], r[:, 1], r[:, 0] + r[:, 2], r[:, 1] + r[:, 3]
            verts = np.stack([np.c_[x0, y0], np.c_[x1, y0], np.c_[x1, y1], np.c_[x0, y1],
                              np.c_[x0, y0]], axis=1).reshape(-1, 2)
            codes = np.tile([MplPath.MOVETO] + [MplPath.LINETO] * 3 + [MplPath.CLOSEPOLY],
                            len(r))
            ax.add_artist(PathPatch(MplPath(verts, codes), fc="black", ec="none", lw=0,
                                    antialiased=False))
        for x, y, text, size_mm in items["texts"]:
            ax.text(x, y, text, ha="center", va="center", fontsize=size_mm * pt_per_mm,
                    color="0.25", family="DejaVu Sans")
        return fig

    written: list[Path] = []
    if suffix == ".pdf":
        with PdfPages(out, metadata={"Title": "TeachingBot practice sheets",
                                     "Creator": "teachingbot"}) as pdf:
            for page in pages:
                fig = figure(page)
                pdf.savefig(fig)
                plt.close(fig)
        written.append(out)
    else:
        for i, page in enumerate(pages, 1):
            target = out if len(pages) == 1 else out.with_name(f"{out.stem}-{i:02d}{out.suffix}")
            fig = figure(page, dpi)
            fig.savefig(target, dpi=dpi)
            plt.close(fig)
            written.append(target)
    return written


# ----------------------------------------------------------------------------- reading

DETECT_SIDE = 1600  # markers are looked for in a copy no larger than this (px, long side)
DETECT_AS_IS = 0.8  # … or at most 1/0.8 of it (the photo's pyramid level, as it is)
CELL_PX = 10  # a candidate's cells are read from its square warped to 10 px a cell (OpenCV: 4),
CELL_MARGIN = 0.3  # … each from its middle 40 % (OpenCV: 74 %): a blurred cell's edge is grey
SHARPEN_SIGMA_PX = 2.0  # a box's markers not all found are looked for again in a copy
SHARPEN_AMOUNT = 1.5  # … sharpened by this unsharp mask (px of the search's scale)


@dataclass(frozen=True)
class Marker:
    """A detected marker: its id and its corners as printed (top-left, top-right,
    bottom-right, bottom-left of the marker), continuous image pixels — whichever way the
    photo is turned."""

    id: int
    corners: np.ndarray

    @property
    def slot(self) -> int:
        return self.id // MARKERS_PER_BOX

    @property
    def role(self) -> int:
        return self.id % MARKERS_PER_BOX

    def as_dict(self) -> dict:
        return {"id": self.id, "slot": self.slot, "corner": ROLES[self.role],
                "corners_px": np.round(self.corners, 2).tolist()}


class Pyramid:
    """An image's Gaussian pyramid (``cv2.pyrDown`` halvings), each level made once, when it
    is first asked for: the marker search and the sheet search shrink the same photo."""

    def __init__(self, image: np.ndarray):
        self._levels = [image]

    def level(self, i: int) -> np.ndarray:
        import cv2

        while len(self._levels) <= i:
            self._levels.append(cv2.pyrDown(self._levels[-1]))
        return self._levels[i]


def shrink(image: np.ndarray, factor: float, pyramid: Pyramid | None = None) -> np.ndarray:
    """``image`` scaled by ``factor`` ≤ 1, area-filtered (Gaussian pyramid halvings, then an
    area resize of what remains: fast on large photos). ``pyramid``: ``image``'s, if other
    steps shrink it too."""
    import cv2

    if factor >= 1:
        return image
    h, w = image.shape[:2]
    tw, th = max(int(round(w * factor)), 1), max(int(round(h * factor)), 1)
    pyramid = pyramid or Pyramid(image)
    out, level = image, 0
    while out.shape[1] / 2 >= tw * 1.05 and out.shape[0] / 2 >= th * 1.05:
        level += 1
        out = pyramid.level(level)
    if out.shape[1] != tw or out.shape[0] != th:
        out = cv2.resize(out, (tw, th), interpolation=cv2.INTER_AREA)
    return out


def _detector():
    import cv2

    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    params.perspectiveRemovePixelPerCell = CELL_PX
    params.perspectiveRemoveIgnoredMarginPerCell = CELL_MARGIN
    return cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(
        getattr(cv2.aruco, ARUCO_DICT)), params)


def sharpened(grey: np.ndarray, sigma_px: float = SHARPEN_SIGMA_PX) -> np.ndarray:
    """``grey`` with its edges steepened (unsharp mask of ``sigma_px``, ``SHARPEN_AMOUNT``): a
    blurred marker's grey cells and soft outline turn back into black and white squares."""
    import cv2

    soft = cv2.GaussianBlur(grey, (0, 0), sigma_px)
    return cv2.addWeighted(grey, 1.0 + SHARPEN_AMOUNT, soft, -SHARPEN_AMOUNT, 0)


def detect_markers(grey: np.ndarray, box_mm: float | None = None,
                   pyramid: Pyramid | None = None) -> list[Marker]:
    """The sheet markers in a uint8 grey image (looked for at about ``DETECT_SIDE`` px, corners
    refined on the full image). A marker id seen twice (two sheets in one photo) keeps the
    larger. When the markers of a box are not all seen, they are looked for again in a
    sharpened copy (:func:`sharpened`), then in the full image; when none is seen, only if a
    sharpened look at half the size sees some.

    With ``box_mm`` (the box size the sheet was printed for), a box whose markers were not all
    found has the missing ones looked for where the layout puts them (OpenCV's
    ``refineDetectedMarkers`` with the box's four markers as a board): among the candidate
    squares the search rejected, one lying there whose cells read as that marker's, within a
    looser bit error than a marker found anywhere may have (a blurred marker's thin white cells
    turn grey). ``pyramid``: ``grey``'s, if other steps shrink it too."""
    import cv2

    h, w = grey.shape
    # halved (Gaussian pyramid) until no more than 1/DETECT_AS_IS of DETECT_SIDE: an area
    # resize to exactly DETECT_SIDE would cost more than the larger search
    pyramid = pyramid or Pyramid(grey)
    small, level = grey, 0
    while max(small.shape) * DETECT_AS_IS > DETECT_SIDE:
        level += 1
        small = pyramid.level(level)
    scale = small.shape[1] / w
    detector = _detector()
    corners, ids = _detect(detector, small, box_mm)
    seen = [] if ids is None else list(zip(corners, ids.ravel(), strict=True))
    retry = len(seen) % MARKERS_PER_BOX > 0  # some of a box's markers are missing
    if not seen:
        # none at all: in a dark, blurred photo the search can miss every marker at one scale
        # and see some at another or once sharpened; a look at half that size, sharpened
        # alike, tells whether the sheet has any (all an unmarked photo pays) before the
        # searches below (it saw some wherever the unsharpened half did, and in 15 more of
        # 491 marked hard photos)
        half = sharpened(pyramid.level(level + 1), SHARPEN_SIGMA_PX / 2)
        _, coarse = _detect(detector, half, None)
        retry = coarse is not None and len(coarse) > 0
    if retry:
        # blurred markers' cells read once sharpened, at the search's scale
        more, more_ids = _detect(detector, sharpened(small), box_mm)
        if more_ids is not None and len(more_ids) > len(seen):
            seen = list(zip(more, more_ids.ravel(), strict=True))
        retry = len(seen) % MARKERS_PER_BOX > 0 or not seen
    if retry and scale < 1:
        # small or blurred markers show at full size
        more, more_ids = _detect(detector, grey, box_mm)
        if more_ids is not None and len(more_ids) > len(seen):
            seen = list(zip(more, more_ids.ravel(), strict=True))
            scale = 1.0
    if not seen:
        return []
    found: dict[int, Marker] = {}
    for c, i in seen:
        pts = c.reshape(4, 2).astype(np.float32)
        if scale < 1:
            pts = (pts + 0.5) / scale - 0.5
            win = int(max(2, min(8, round(1.5 / scale))))
            cv2.cornerSubPix(grey, pts.reshape(-1, 1, 2), (win, win), (-1, -1),
                             (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 20, 0.01))
        m = Marker(int(i), pts.astype(float) + 0.5)  # OpenCV's pixel centres → continuous
        if int(i) >= MAX_SLOTS * MARKERS_PER_BOX:
            continue
        old = found.get(m.id)
        if old is None or cv2.contourArea(m.corners.astype(np.float32)) > \
                cv2.contourArea(old.corners.astype(np.float32)):
            found[m.id] = m
    return sorted(found.values(), key=lambda m: m.id)


def _detect(detector, image: np.ndarray, box_mm: float | None):
    """``detectMarkers`` on ``image`` (corners, ids), refined by the layout with ``box_mm``."""
    corners, ids, rejected = detector.detectMarkers(image)
    if box_mm is None:
        return corners, ids
    return _refine_by_layout(detector, image, corners, ids, rejected, box_mm)


def _refine_by_layout(detector, image: np.ndarray, corners, ids, rejected, box_mm: float):
    """``detectMarkers``' result with the missing markers of each partly seen box recovered
    from the rejected candidates where the box's layout puts them (see :func:`detect_markers`).
    """
    import cv2

    if ids is None or not len(rejected):
        return corners, ids
    geo = box_geometry(box_mm)
    dictionary = detector.getDictionary()
    for slot in sorted({int(i) // MARKERS_PER_BOX for i in ids.ravel()}):
        mine = [int(i) for i in ids.ravel() if int(i) // MARKERS_PER_BOX == slot]
        if len(mine) >= MARKERS_PER_BOX or slot >= MAX_SLOTS:
            continue
        board = cv2.aruco.Board(
            [np.c_[geo.markers[r], np.zeros(4)].astype(np.float32) for r in range(MARKERS_PER_BOX)],
            dictionary, np.arange(MARKERS_PER_BOX * slot, MARKERS_PER_BOX * (slot + 1)))
        corners, ids, rejected, _ = detector.refineDetectedMarkers(
            image, board, corners, ids, rejected)
        if not len(rejected):
            break
    return corners, ids


@dataclass(frozen=True)
class BoxFix:
    """A box located by its markers: ``homography`` maps continuous image pixels to the box's
    S×S pixel frame; ``rms_px`` is the markers' reprojection error in box pixels."""

    slot: int
    homography: np.ndarray
    markers: tuple[Marker, ...]
    rms_px: float


def locate_box(markers: Sequence[Marker], slot: int, box_mm: float, size: int) -> BoxFix | None:
    """The homography image → box frame from the markers of ``slot`` (None if none is seen)."""
    import cv2

    mine = [m for m in markers if m.slot == slot]
    if not mine:
        return None
    geo = box_geometry(box_mm)
    src = np.concatenate([m.corners for m in mine]).astype(np.float64)
    dst = np.concatenate([geo.markers[m.role] for m in mine]) * (size / box_mm)
    h, _ = cv2.findHomography(src, dst, 0)
    if h is None:
        return None
    proj = cv2.perspectiveTransform(src.reshape(-1, 1, 2), h).reshape(-1, 2)
    rms = float(np.sqrt(np.mean(np.sum((proj - dst) ** 2, axis=1))))
    return BoxFix(slot, h, tuple(mine), rms)


def read_label(grey: np.ndarray, image_to_box: np.ndarray, box_mm: float, size: int
               ) -> SheetLabel | None:
    """The QR label of the box whose homography is ``image_to_box``: the code's square (and a
    margin) is warped upright from the photo and decoded (:func:`decode_label`) as thresholded
    against its neighbourhood (about four modules wide: a dark or unevenly lit code), then
    sharpened (a blurred one), then as it is."""
    import cv2

    geo = box_geometry(box_mm)
    qx, qy, qs = geo.qr
    k = size / box_mm
    side = 264  # px of the upright crop
    pad = 0.12 * qs
    square = np.array([[qx - pad, qy - pad], [qx + qs + pad, qy - pad],
                       [qx + qs + pad, qy + qs + pad], [qx - pad, qy + qs + pad]]) * k
    target = np.array([[0, 0], [side, 0], [side, side], [0, side]], np.float64)
    # continuous box px → continuous crop px, composed with image → box
    to_crop = cv2.getPerspectiveTransform(square.astype(np.float32), target.astype(np.float32))
    m = to_crop @ image_to_box
    m = _continuous_to_opencv(m)
    crop = cv2.warpPerspective(grey, m, (side, side), flags=cv2.INTER_LINEAR,
                               borderMode=cv2.BORDER_REPLICATE)
    local = cv2.adaptiveThreshold(crop, 255, cv2.ADAPTIVE_THRESH_GAUSSIAN_C,
                                  cv2.THRESH_BINARY, (side // 8) | 1, 2)
    sharp = cv2.addWeighted(crop, 1.8, cv2.GaussianBlur(crop, (0, 0), 2.0), -0.8, 0)
    for img in (local, sharp, crop):
        label = decode_label(img)
        if label is not None:
            return label
    return None


def decode_label(grey: np.ndarray) -> SheetLabel | None:
    """A TeachingBot label from the first QR code found in ``grey`` that holds one.

    Decoded by zxing-cpp, with its local-average binariser, then its global histogram one (a
    clean scan's code the first misreads). On the generated photo set's 426 marked photos it
    read the labels of 55 of the 142 hard photos (OpenCV's ``QRCodeDetector``, given the
    code's corners, as warped, sharpened and thresholded: 18), every label OpenCV read, with
    the same text, and none wrong; a read takes ~2.4 ms with the crop's warp, a failure ~2.6 ms
    (OpenCV's twelve tries and two searches ~70 ms)."""
    import zxingcpp

    grey = np.ascontiguousarray(grey)
    for binarizer in (zxingcpp.Binarizer.LocalAverage, zxingcpp.Binarizer.GlobalHistogram):
        for code in zxingcpp.read_barcodes(grey, formats=zxingcpp.BarcodeFormat.QRCode,
                                            binarizer=binarizer):
            label = SheetLabel.decode(code.text)
            if label is not None:
                return label
    return None


def _continuous_to_opencv(h: np.ndarray) -> np.ndarray:
    """A homography between continuous pixel frames → the same between OpenCV's frames
    (integer = pixel centre): conjugate by the ½-pixel shift."""
    t = np.array([[1.0, 0, 0.5], [0, 1.0, 0.5], [0, 0, 1.0]])
    ti = np.array([[1.0, 0, -0.5], [0, 1.0, -0.5], [0, 0, 1.0]])
    return ti @ h @ t
