"""A learner's writing from an image: binarise, normalise, split into strokes by the reference.

In the paper the pre-test and evaluation writings are photographed, "resized to 128 × 128",
and their waypoints χ_a are extracted (Alg. 1 lines 3 and 13). A photo of a whole character
does not say where one stroke ends and the next begins, so the strokes are found with the
reference as a guide. The steps (this module and :mod:`~teachingbot_cli.characters.register`):

1. **Grey** (:func:`to_grey`): any size, uint8/uint16/float, grey/BGR/BGRA (transparent =
   paper) → float grey in [0, 1].
2. **Binarise** (:func:`binarise_ink`): the paper's brightness is estimated by a grey closing
   (a max- then min-filter wider than any stroke removes the ink) and blurred. If it varies by
   more than ``uneven_lighting`` × the ink contrast (a photo lit from one side) the image is
   divided by it and Otsu's threshold is taken on the result — a local threshold at a fixed
   fraction of the local paper brightness ("adaptive"). Otherwise Otsu's threshold on the grey
   image ("otsu"). An image whose Otsu classes differ by less than ``min_contrast`` holds no
   ink and is refused. Ink blobs smaller than ``speck_fraction`` of all ink are dropped.
3. **Normalise** to S×S (:func:`normalise`). ``frame="box"``: the image *is* the character
   box (a simulated trial rendered into the page box, a scan cropped to the printed box): it is
   only resized, so where and how large the learner wrote is kept — this is what the metrics
   M1/M2 need. ``frame="ink"``: a photo whose box is unknown: the ink's bounding box is scaled
   (aspect kept) and centred onto the reference character's ink box. Thin pen lines are
   thickened first so that they survive the down-sampling (at least ~2 px wide at S).
4. **Segment** (:func:`extract_writing`): thin the ink, register the reference waypoints to the
   skeleton (bounding box / identity start, then robust symmetric affine ICP), shift each
   registered stroke on its own by at most 2 × ``tolerance_px`` (learners misplace single
   strokes), and for each reference stroke find the cheapest skeleton path from near the first
   half to near the last half of its registered stroke, the cost of a skeleton edge rising with
   its distance d to that stroke, ``ℓ·(1 + (d/σ)²)`` with σ = ``corridor_px``, and entering it
   later along the stroke costing ``ALONG_WEIGHT`` per px. The path is continued along its
   branch where the learner overshoots, smoothed, prolonged to the ink's edge at free ends, and
   resampled to the reference's count for that stroke, so that writing waypoint n corresponds
   to reference waypoint n.
5. **Judge** every stroke: ``found``, ``doubtful`` or ``missing``, with a score in [0, 1] and
   the reason. The score is the product of how much of the registered reference stroke the path
   covers and how much of the path stays near it (within ``tolerance_px`` or 15 % of the
   stroke's length), reduced when
   the path is shared with another stroke. Skeleton pieces no stroke explains (an extra
   stroke) make the strokes next to them doubtful. Missing strokes get NaN waypoints, so that
   nothing downstream can use them by accident.

The graph search and the registration are standard; the judging rules are this project's.
"""

from __future__ import annotations

import os
import struct
import warnings
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from teachingbot_cli.characters import register, skeleton
from teachingbot_cli.characters.config import SegmentationConfig
from teachingbot_cli.characters.graph import Graph, walk_back
from teachingbot_cli.characters.reference import ReferenceCharacter, ink_bbox
from teachingbot_cli.characters.types import Waypoints
from teachingbot_cli.errors import DataError
from teachingbot_cli.jit_cache import optional_kernels

Frame = Literal["box", "ink"]
Status = Literal["found", "doubtful", "missing"]
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp", ".avif", ".pgm",
                  ".ppm")
UNREADABLE_PHOTO_SUFFIXES = (".heic", ".heif", ".pdf")
"""What a camera or scanner may write that cannot be decoded here (an iPhone's default HEIC,
a scanner's default PDF): a watched folder reports them instead of waiting past them."""
_HEIF_BRANDS = (b"heic", b"heix", b"hevc", b"hevx", b"heim", b"heis", b"mif1", b"msf1")
PDF_DO = ("a PDF (many scanners' default), not an image: set the scanner to save PNG or JPEG, "
          "or export the page as an image")
HEIC_DO = ("a HEIC/HEIF photo (an iPhone's default format), which cannot be decoded here: send "
           "or export it as JPEG (on the iPhone: Settings > Camera > Formats > Most Compatible)")
MAX_IMAGE_PIXELS = 200_000_000
"""Largest picture decoded (pixels, from the file's header): a 200 MP phone photo or an A4
page scanned at 1200 dpi (140 MP) fit; decoding it takes about 1 GB. A file declaring more is
refused before it is decoded (a small PNG can declare 30000 × 30000 and take 18 GB)."""
MAX_IMAGE_BYTES = 256 * 2**20
"""Largest image file read (bytes)."""
MIN_SIDE = 8
BOX_ASPECT_TOLERANCE = 0.1  # frame 'box': the longer side at most 10 % longer than the shorter
MIN_LINE_WIDTH_PX = 2.0  # thinner pen lines are thickened before down-sampling
ENDPOINT_WEIGHT = 2.0  # cost per px of starting/ending a stroke away from its registered stroke
LENGTH_TOLERANCE = 0.15  # long strokes may stray 15 % of their length and still count as near
ALONG_WEIGHT = 20.0  # cost per px of starting later (ending earlier) along the registered stroke
PROLONG_MAX_TURN_DEG = 30.0
PROLONG_HEADING_PX = 8.0  # the heading of a path end is taken over its last 8 px
EXPLAINED_PX = 3.0  # skeleton this close to a found stroke is explained by it
SPUR_REACH = 2.5  # thinning spurs reach about two half-widths out of a stroke

# What a doubtful or missing stroke's reason tells the operator to do.
NO_INK_NEAR = ("no ink near where this stroke belongs: if it is on the paper, retake the "
               "picture with the whole box in view and the ink dark enough; if not, the stroke "
               "was not written")
LOW_COVER_DO = ("if the stroke is whole on the paper, retake the picture (faint ink, glare or a "
                "shadow); if it is broken or short on the paper, it is as written")
FAR_DO = ("look at the figure (--figure): the stroke is misplaced, or another stroke or mark "
          "was taken for it")
SHARED_DO = "look at the figure (--figure): the two strokes run over each other"
EXTRA_NEXT_TO = ("ink next to this stroke is explained by no stroke (an extra stroke?): look at "
                 "the figure (--figure); marks on the paper outside the writing can be covered "
                 "or erased and the picture retaken")
IMPLAUSIBLE_DO = ("check that --char names the character written and that the picture shows "
                  "it whole and upright")


# ----------------------------------------------------------------------------- reading

def image_header(path: str | os.PathLike[str]) -> tuple[str, int, int] | None:
    """(format, width, height) from an image file's header alone (Pillow reads no pixels when
    it opens a file), or None when no image format is recognised."""
    header = _header(path)
    return None if header is None else header[:3]


EXIF_ORIENTATION = 0x0112
_EXIF_FORMATS = ("JPEG", "MPO", "WEBP")
"""Formats whose EXIF Orientation is read with the header and applied here: OpenCV decodes
them as stored. A TIFF's Orientation OpenCV's decoder applies itself; a PNG may keep its EXIF
after the pixels, and no camera writes one."""


def _header(path: str | os.PathLike[str]) -> tuple[str, int, int, int] | None:
    """:func:`image_header` and the EXIF Orientation (1–8; 1 when absent or invalid)."""
    from PIL import Image, UnidentifiedImageError

    saved = Image.MAX_IMAGE_PIXELS
    Image.MAX_IMAGE_PIXELS = None  # the bound is applied by the caller, from this same header
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            with Image.open(path) as im:
                fmt = str(im.format)
                orientation = 1
                if fmt in _EXIF_FORMATS:
                    try:
                        value = im.getexif().get(EXIF_ORIENTATION, 1)
                    except (struct.error, ValueError, SyntaxError, TypeError, KeyError,
                            IndexError, EOFError, OSError):
                        value = 1  # a damaged EXIF block: the pixels as stored
                    if isinstance(value, int) and 1 <= value <= 8:
                        orientation = value
                return fmt, int(im.size[0]), int(im.size[1]), orientation
    except (UnidentifiedImageError, SyntaxError, ValueError, struct.error, EOFError):
        return None
    except OSError as e:
        if e.errno is None:  # Pillow's own complaint ("Truncated File Read"), not the system's
            return None
        raise
    finally:
        Image.MAX_IMAGE_PIXELS = saved


def upright(image: np.ndarray, orientation: int) -> np.ndarray:
    """The picture as its EXIF ``orientation`` says it is to be seen (a phone held upright
    often stores the sensor's pixels sideways and records the turn in this tag instead of
    turning them): mirrored and/or turned, channels untouched; 1 (or anything outside 2–8)
    leaves it as stored."""
    if orientation == 2:
        out = image[:, ::-1]
    elif orientation == 3:
        out = image[::-1, ::-1]
    elif orientation == 4:
        out = image[::-1]
    elif orientation == 5:
        out = image.swapaxes(0, 1)
    elif orientation == 6:
        out = np.rot90(image, -1)
    elif orientation == 7:
        out = image.swapaxes(0, 1)[::-1, ::-1]
    elif orientation == 8:
        out = np.rot90(image, 1)
    else:
        return image
    return np.ascontiguousarray(out)


def _unreadable_kind(path: str) -> str | None:
    """What to tell about a file of a kind a camera or scanner writes that cannot be decoded
    here, from its first bytes: a HEIF photo (an ISO media file with a HEIF major brand, the
    ``ftyp`` box first as cameras write it) or a PDF; None for anything else."""
    try:
        with open(path, "rb") as f:
            head = f.read(1024)
    except OSError:
        return None
    if head[4:8] == b"ftyp" and head[8:12] in _HEIF_BRANDS:
        return HEIC_DO
    if b"%PDF-" in head:  # the header may follow a few bytes of junk
        return PDF_DO
    return None


def read_image(path: str | os.PathLike[str], *, max_pixels: int = MAX_IMAGE_PIXELS,
               max_bytes: int = MAX_IMAGE_BYTES) -> np.ndarray:
    """Read an image file (bit depth, channels, alpha kept), turned upright as its EXIF
    Orientation says (:func:`upright`; what any picture viewer shows). See
    :func:`read_oriented`, which also says the Orientation applied."""
    return read_oriented(path, max_pixels=max_pixels, max_bytes=max_bytes)[0]


def read_oriented(path: str | os.PathLike[str], *, max_pixels: int = MAX_IMAGE_PIXELS,
                  max_bytes: int = MAX_IMAGE_BYTES) -> tuple[np.ndarray, int]:
    """(picture, EXIF Orientation applied): :func:`read_image`, and 1–8 as the file's tag says
    (1: the pixels as stored; a TIFF's own orientation, which OpenCV's decoder applies, is not
    counted).

    The file's size and the picture's size (from its header) are checked before anything is
    decoded. Missing, empty, too large, unreadable, corrupt and non-image files raise a
    one-line DataError.
    """
    import cv2

    p = os.fspath(path)
    if not os.path.exists(p):
        raise DataError(f"{p}: file not found")
    if os.path.isdir(p):
        raise DataError(f"{p}: is a directory, expected an image file")
    try:
        size = os.path.getsize(p)
        if size > max_bytes:
            raise DataError(f"{p}: the file has {size / 1e6:.0f} MB, more than the "
                            f"{max_bytes / 1e6:.0f} MB an image may have: save it compressed "
                            "(PNG or JPEG) or scaled down")
        header = _header(p) if size else None
    except OSError as e:
        raise DataError(f"{p}: cannot be read ({e.strerror})") from None
    if size == 0:
        raise DataError(f"{p}: the file is empty, expected an image (PNG, JPEG, TIFF, …)")
    if header is None:
        raise _undecodable(p)
    fmt, width, height, orientation = header
    if width * height > max_pixels:
        raise DataError(f"{p}: the {fmt} declares {width} × {height} pixels "
                        f"({width * height / 1e6:.0f} megapixels), more than the "
                        f"{max_pixels / 1e6:.0f} megapixels an image may have: scale it down "
                        "(the character box needs only a few hundred pixels a side)")
    try:
        raw = np.fromfile(p, dtype=np.uint8)
    except OSError as e:
        raise DataError(f"{p}: cannot be read ({e.strerror})") from None
    log = cv2.utils.logging
    level = log.getLogLevel()
    log.setLogLevel(log.LOG_LEVEL_SILENT)
    try:
        image = cv2.imdecode(raw, cv2.IMREAD_UNCHANGED)
    except cv2.error:
        image = None
    finally:
        log.setLogLevel(level)
    if image is None or image.size == 0:
        raise _undecodable(p)
    return upright(image, orientation), orientation


def _undecodable(p: str) -> DataError:
    """The one-line error for a file that cannot be decoded: what it is when its first bytes
    say (a HEIC photo, a PDF), else a damaged image or not an image at all."""
    what = _unreadable_kind(p)
    if what is None:
        kind = "a corrupt or truncated image" if p.lower().endswith(IMAGE_SUFFIXES) \
            else "not an image file"
        what = f"{kind}: cannot be decoded (expected PNG, JPEG, TIFF, BMP, …)"
    return DataError(f"{p}: {what}")


def to_grey(image: np.ndarray) -> np.ndarray:
    """Any supported image → float32 grey in [0, 1] (1 = white paper).

    uint8, uint16, bool and float (0..1) images; grey (H, W) or (H, W, 1), BGR (H, W, 3) or
    BGRA (H, W, 4), the alpha channel composited over white paper.
    """
    a = np.asarray(image)
    if a.ndim not in (2, 3) or a.size == 0:
        raise DataError(f"an image must be H×W or H×W×C, got shape {a.shape}")
    if a.dtype == np.bool_:
        f = a.astype(np.float32)
    elif a.dtype == np.uint8:
        f = a.astype(np.float32) / 255.0
    elif a.dtype == np.uint16:
        f = a.astype(np.float32) / 65535.0
    elif np.issubdtype(a.dtype, np.floating):
        if not np.isfinite(a).all() or a.min() < 0 or a.max() > 1:
            raise DataError("a float image must hold values in [0, 1]")
        f = a.astype(np.float32)
    else:
        raise DataError(f"unsupported image type {a.dtype}: use 8- or 16-bit images")
    if f.ndim == 3:
        channels = f.shape[2]
        if channels == 1:
            f = f[..., 0]
        elif channels in (3, 4):
            grey = 0.114 * f[..., 0] + 0.587 * f[..., 1] + 0.299 * f[..., 2]  # BGR
            if channels == 4:
                alpha = f[..., 3]
                grey = alpha * grey + (1.0 - alpha)
            f = grey
        elif channels == 2:  # grey + alpha
            f = f[..., 1] * f[..., 0] + (1.0 - f[..., 1])
        else:
            raise DataError(f"an image with {channels} channels is not grey, BGR or BGRA")
    h, w = f.shape
    if min(h, w) < MIN_SIDE:
        raise DataError(f"the image is {w}×{h} pixels: too small to hold a character")
    return np.ascontiguousarray(f, dtype=np.float32)


# -------------------------------------------------------------------------- binarising

@dataclass(frozen=True)
class Binarised:
    ink: np.ndarray  # bool mask, input resolution
    method: Literal["otsu", "adaptive"]
    contrast: float  # paper − ink grey level (0..1)
    lighting_spread: float  # paper brightness spread / contrast


def _otsu(values: np.ndarray) -> tuple[float, float, float]:
    """Otsu's threshold of values in [0, 1] and the two class means (dark, light)."""
    import cv2

    v8 = np.clip(np.round(values * 255), 0, 255).astype(np.uint8).reshape(-1, 1)
    t, _ = cv2.threshold(v8, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    dark = v8 <= t
    lo = float(v8[dark].mean()) / 255 if dark.any() else 0.0
    hi = float(v8[~dark].mean()) / 255 if (~dark).any() else 1.0
    return float(t) / 255, lo, hi


def _paper_brightness(grey: np.ndarray) -> np.ndarray:
    """The paper's brightness everywhere: a grey closing wider than strokes, then a blur."""
    import cv2

    h, w = grey.shape
    side = max(h, w)
    scale = min(1.0, 256.0 / side)
    small = cv2.resize(grey, (max(int(w * scale), 1), max(int(h * scale), 1)),
                       interpolation=cv2.INTER_AREA) if scale < 1 else grey
    k = max(3, int(max(small.shape) / 8) | 1)
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k))
    closed = cv2.morphologyEx(small, cv2.MORPH_CLOSE, kernel, borderType=cv2.BORDER_REPLICATE)
    closed = cv2.GaussianBlur(closed, (0, 0), k / 2)
    return cv2.resize(closed, (w, h), interpolation=cv2.INTER_LINEAR) if scale < 1 else closed


def binarise_ink(grey: np.ndarray, config: SegmentationConfig) -> Binarised:
    """Step 2 of the module docstring: the ink mask of a grey image, specks removed."""
    import cv2

    paper = np.maximum(_paper_brightness(grey), 1e-3)
    flat = np.clip(grey / paper, 0.0, 1.0)
    t_flat, lo, hi = _otsu(flat)
    contrast = hi - lo
    if contrast < config.min_contrast:
        raise NoInk(f"the image holds no ink (contrast {contrast:.2f} < "
                    f"{config.min_contrast:g})")
    p99, p1 = np.percentile(paper, [99, 1])  # one partition for both (the same values)
    spread = float(p99 - p1) / contrast
    if spread > config.uneven_lighting:
        ink = flat <= t_flat
        method: Literal["otsu", "adaptive"] = "adaptive"
    else:
        t, _, _ = _otsu(grey)
        ink = grey <= t
        method = "otsu"
    n, labels, stats, _ = cv2.connectedComponentsWithStats(ink.astype(np.uint8), connectivity=8)
    areas = stats[1:, cv2.CC_STAT_AREA]
    if n <= 1:
        raise NoInk("the image holds no ink")
    keep = np.zeros(n, dtype=bool)
    keep[1:] = areas >= config.speck_fraction * areas.sum()
    ink = np.take(keep, labels)
    if ink.mean() > 0.5:
        raise DataError("more than half of the image is ink: expected dark writing on light "
                        "paper (is the image inverted or badly exposed?)")
    return Binarised(ink, method, float(contrast), float(spread))


# ------------------------------------------------------------------------- normalising

def _ink_window(u8: np.ndarray, margin: int) -> tuple[slice, slice] | None:
    """The rows and columns of the ink's bounding box grown by ``margin`` px (clipped to the
    picture), or None when there is no ink: where a neighbourhood operation reaching at most
    ``margin`` px gives what it gives on the whole picture."""
    import cv2

    x, y, w, h = cv2.boundingRect(u8)
    if w == 0:
        return None
    return (slice(max(y - margin, 0), min(y + h + margin, u8.shape[0])),
            slice(max(x - margin, 0), min(x + w + margin, u8.shape[1])))


def _line_width(ink: np.ndarray, over: np.ndarray | None = None) -> float:
    """Mean stroke width of an ink mask: a band of width w has mean distance-to-edge w/4.
    With ``over`` (a part of ``ink``) the mean is taken over that part's pixels only."""
    import cv2

    u8 = ink.astype(np.uint8)
    # the ink's box and a pixel of paper around it: every ink pixel's nearest paper pixel
    # lies within, so the same distances, in the same order, on fewer pixels
    win = _ink_window(u8, 1)
    if win is None:
        return 0.0
    dist = cv2.distanceTransform(u8[win], cv2.DIST_L2, 3)
    part = u8[win] > 0 if over is None else over[win]
    return 4.0 * float(dist[part].mean())


def _dilated(ink: np.ndarray, kernel: np.ndarray) -> np.ndarray:
    """``cv2.dilate`` of the ink mask by ``kernel`` (centred), made on the ink's bounding box
    and the kernel's reach around it: nothing reaches farther, so it is the whole picture's
    dilation, pixel for pixel."""
    import cv2

    u8 = ink.astype(np.uint8)
    out = np.zeros(ink.shape, bool)
    win = _ink_window(u8, max(kernel.shape) // 2 + 1)
    if win is not None:
        out[win] = cv2.dilate(u8[win], kernel) > 0
    return out


def normalise(ink: np.ndarray, size: int, frame: Frame,
              ref_box: tuple[float, float, float, float] | None = None
              ) -> tuple[np.ndarray, np.ndarray]:
    """Step 3: the ink mask at S×S as coverage in [0, 1], and the 2×3 affine from input pixels
    (continuous frame) to normalised pixels."""
    import cv2

    h, w = ink.shape
    if frame == "box":
        if abs(w - h) > BOX_ASPECT_TOLERANCE * min(w, h):  # not w / h: 110 / 100 - 1 > 0.1
            raise DataError(f"the image is {w}×{h}: frame 'box' expects the square character "
                            "box (crop it to the box, or use frame 'ink' for a photo)")
        sx, sy = size / w, size / h
        transform = np.array([[sx, 0.0, 0.0], [0.0, sy, 0.0]])
    elif frame == "ink":
        if ref_box is None:
            raise ValueError("frame 'ink' needs the reference's ink box")
        u0, v0, u1, v1 = ink_bbox(ink)
        r0, q0, r1, q1 = ref_box
        s = min((r1 - r0) / max(u1 - u0, 1.0), (q1 - q0) / max(v1 - v0, 1.0))
        sx = sy = s
        cx, cy = (u0 + u1) / 2, (v0 + v1) / 2
        transform = np.array([[s, 0.0, (r0 + r1) / 2 - s * cx],
                              [0.0, s, (q0 + q1) / 2 - s * cy]])
    else:
        raise DataError(f"unknown frame {frame!r}: use 'box' or 'ink'")
    mask = ink
    line_width = _line_width(ink)
    width_out = line_width * min(sx, sy)
    if 0 < width_out < MIN_LINE_WIDTH_PX:
        grow = int(np.ceil((MIN_LINE_WIDTH_PX / min(sx, sy) - line_width) / 2))
        if grow > 0:
            k = 2 * grow + 1
            mask = _dilated(ink, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k)))
    cov = mask.astype(np.float32)
    # continuous frame: u' = a·u + t; OpenCV's centre-integer frame differs by ½ on each side
    a, t = transform[:, :2], transform[:, 2]
    m = np.hstack([a, (t + a @ np.array([0.5, 0.5]) - 0.5)[:, None]])
    if min(sx, sy) < 1:
        # area-average first so that down-sampling does not alias, then place
        nw, nh = max(int(round(w * sx)), 1), max(int(round(h * sy)), 1)
        small = cv2.resize(cov, (nw, nh), interpolation=cv2.INTER_AREA)
        ax, ay = nw / w, nh / h
        # the small image's frame is u_s = (ax·u, ay·v); so u' = (sx/ax)·u_s + t
        pa = np.diag([sx / ax, sy / ay])
        m = np.hstack([pa, (t + pa @ np.array([0.5, 0.5]) - 0.5)[:, None]])
        cov = small
    out = cv2.warpAffine(cov, m, (size, size), flags=cv2.INTER_LINEAR,
                         borderMode=cv2.BORDER_CONSTANT, borderValue=0.0)
    return np.clip(out, 0.0, 1.0), transform


# ------------------------------------------------------------------------ segmentation

@dataclass(frozen=True)
class StrokeStatus:
    """How sure the segmentation is of one stroke: ``found``, ``doubtful`` or ``missing``,
    a score in [0, 1] (1 = the path covers the registered reference stroke and nothing else)
    and, unless found, the reason."""

    status: Status
    score: float
    reason: str = ""

    def as_dict(self) -> dict:
        return {"status": self.status, "score": round(self.score, 4), "reason": self.reason}


@dataclass(frozen=True)
class ExtractedWriting:
    """A learner's writing split into the reference's strokes.

    ``waypoints`` are in the S×S normalised pixel frame, per stroke with the reference's
    per-stroke counts (NaN for missing strokes). ``transform`` maps input-image pixels to
    normalised pixels; ``registration`` maps reference pixels onto the writing (2×3 affines,
    continuous pixel frame).
    """

    char: str
    waypoints: Waypoints = field(repr=False)
    statuses: tuple[StrokeStatus, ...]
    normalised_image: np.ndarray = field(repr=False)
    frame: str
    binarisation: str
    transform: np.ndarray = field(repr=False)
    registration: np.ndarray = field(repr=False)
    unexplained_px: float
    issues: tuple[str, ...] = ()
    no_ink: bool = False
    #: image pixels → normalised pixels as a 3×3 homography (None: the 2×3 ``transform``)
    homography: np.ndarray | None = field(default=None, repr=False)
    #: what was detected in a photo (markers, sheet, box, label, turn); see ``characters.photo``
    detection: dict = field(default_factory=dict, repr=False)

    @property
    def ok(self) -> bool:
        """True only if every stroke was found and no ink is left unexplained."""
        return not self.no_ink and all(s.status == "found" for s in self.statuses) \
            and not self.issues

    @property
    def status(self) -> str:
        """``no_ink`` (nothing written), ``ok``, ``incomplete`` (a stroke missing) or
        ``doubtful`` (every stroke seen, not all cleanly)."""
        if self.no_ink:
            return "no_ink"
        if self.ok:
            return "ok"
        return "incomplete" if any(s.status == "missing" for s in self.statuses) else "doubtful"

    @property
    def pixel_to_box(self) -> np.ndarray:
        """Image pixels → normalised S×S pixels, 3×3 (continuous pixel frames)."""
        if self.homography is not None:
            return self.homography
        return np.vstack([self.transform, [0.0, 0.0, 1.0]])

    def as_dict(self) -> dict:
        return {
            "char": self.char,
            "status": self.status,
            "ok": self.ok,
            "frame": self.frame,
            "binarisation": self.binarisation,
            "pixel_to_box": np.round(self.pixel_to_box, 9).tolist(),
            "detection": self.detection,
            "unexplained_px": round(self.unexplained_px, 2),
            "issues": list(self.issues),
            "strokes": [
                {**s.as_dict(), "n_waypoints": len(w),
                 "waypoints_px": None if s.status == "missing" else np.round(w, 3).tolist()}
                for s, w in zip(self.statuses, self.waypoints, strict=True)
            ],
        }


def _edge_costs(graph: skeleton.SkeletonGraph, node_dist: np.ndarray, sigma: float):
    """Edge lengths ℓ of the skeleton graph reweighted by ℓ·(1 + (d/σ)²)."""
    adj = graph.adjacency
    d = 0.5 * (node_dist[adj.rows] + node_dist[adj.indices])
    return adj.rows, adj.indices, adj.data * (1.0 + (d / sigma) ** 2)


def _entry_costs(uv: np.ndarray, stroke: np.ndarray, reach: float,
                 dense: np.ndarray | None = None, first_half: tuple | None = None
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Where a stroke's path may begin, and at what cost (nodes, costs).

    A node may start the path if it lies within ``reach`` of the first half of the registered
    stroke; starting at distance d ≤ ``reach`` from its point at arc length s costs
    ``ENDPOINT_WEIGHT·d + ALONG_WEIGHT·s`` (the cheapest such point counts). Starting later along the stroke costs more than
    tracing the ink there (edges cost at least their length), so the path starts at the
    stroke's start when the learner's ink is there, and later only when it is not (a stroke
    begun too late, or far from where the registration puts it); the judging then sees the
    shorter coverage. ``dense``: the stroke resampled at ½ px, and ``first_half``:
    :func:`_first_half` of it, if made already.
    """
    if dense is None:
        dense = skeleton.resample(stroke, max(int(skeleton.polyline_length(stroke) * 2), 2))
    s, half, d = first_half if first_half is not None else _first_half(uv, dense)
    near = np.flatnonzero(d.min(axis=1) <= reach)
    d = d[near]
    cost = np.where(d <= reach, ENDPOINT_WEIGHT * d + ALONG_WEIGHT * s[half][None, :], np.inf)
    return near, cost.min(axis=1)


def _first_half(uv: np.ndarray, dense: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A resampled stroke's arc length, which of its points lie on its first half, and every
    node's distance to each of those (``skeleton.pairwise_distances``)."""
    s = skeleton.arc_length(dense)
    half = s <= s[-1] / 2 + 1e-9
    return s, half, skeleton.pairwise_distances(uv, dense[half])


def _node_distances(uv: np.ndarray, dense: np.ndarray, first: tuple) -> np.ndarray:
    """``skeleton.nearest_distances(uv, dense)`` from the distances to the stroke's first half
    (:func:`_first_half`, made for the entry costs) and those to the rest: the root is
    monotonic, so the least of the roots is the root of the least square."""
    node_dist = first[2].min(axis=1, initial=np.inf)
    rest = dense[~first[1]]
    if len(rest):
        np.minimum(node_dist, skeleton.nearest_distances(uv, rest), out=node_dist)
    return node_dist


def _compiled():
    """:mod:`.stroke_kernel` where numba is loaded already (the study's process), else None."""
    return optional_kernels("teachingbot_cli.characters.stroke_kernel")


def _dense(stroke: np.ndarray) -> np.ndarray:
    """A registered stroke resampled at ½ px (at least its two ends)."""
    return skeleton.resample(stroke, max(int(skeleton.polyline_length(stroke) * 2), 2))


def _compiled_distances(kernel, uv: np.ndarray, dense: np.ndarray, reach: float, whole: bool
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(``_node_distances`` if ``whole``, and ``_entry_costs``' nodes and costs) of a finite
    resampled stroke by :func:`.stroke_kernel.stroke_distances`: the same numbers."""
    s = skeleton.arc_length(dense)
    half = s <= s[-1] / 2 + 1e-9
    near_d, cost, node = kernel.stroke_distances(uv, dense, s, half, float(reach),
                                                 ENDPOINT_WEIGHT, ALONG_WEIGHT, whole)
    near = np.flatnonzero(near_d <= reach)
    return node, near, cost[near]


def _stroke_path(graph: skeleton.SkeletonGraph, stroke: np.ndarray, sigma: float,
                 reach: float) -> np.ndarray:
    """Cheapest skeleton path from near the start to near the end of a registered ``stroke``
    (node indices; empty when there is no ink near one of its halves)."""
    n = graph.n
    uv = graph.uv
    dense = _dense(stroke)
    back = stroke[::-1]
    dense_back = _dense(back)
    kernel = _compiled()
    if kernel is not None and np.isfinite(dense).all() and np.isfinite(dense_back).all():
        uv = np.ascontiguousarray(uv, dtype=float)
        node_dist, starts, start_cost = _compiled_distances(kernel, uv, dense, reach, True)
        _, ends, end_cost = _compiled_distances(kernel, uv, dense_back, reach, False)
    else:
        first = _first_half(uv, dense)
        node_dist = _node_distances(uv, dense, first)
        starts, start_cost = _entry_costs(uv, stroke, reach, dense, first)
        ends, end_cost = _entry_costs(uv, back, reach, dense_back)
    if len(starts) == 0 or len(ends) == 0:
        return np.zeros(0, dtype=np.int64)
    rows, cols, costs = _edge_costs(graph, node_dist, sigma)
    src, snk = n, n + 1
    cat = np.concatenate
    r = cat((rows, np.full(len(starts), src, dtype=np.int64), ends))
    c = cat((cols, starts, np.full(len(ends), snk, dtype=np.int64)))
    w = cat((costs, start_cost + 1e-6, end_cost + 1e-6))
    dist, pred = Graph.from_edges(r, c, w, n + 2).dijkstra(src)
    if not np.isfinite(dist[snk]):
        return np.zeros(0, dtype=np.int64)
    return walk_back(pred, src, snk)[1:-1]


def _prolong_along_branch(graph: skeleton.SkeletonGraph, path: np.ndarray, max_px: float,
                          stroke: np.ndarray, corridor_px: float) -> np.ndarray:
    """Continue each end of ``path`` along its skeleton branch while the branch goes straight on.

    The path search stops near the *registered* stroke end; the learner's stroke may go on
    (novices overshoot). An end is walked along the skeleton while the branch has no junction,
    for at most ``max_px``, only as far as the chord from the end keeps within
    ``PROLONG_MAX_TURN_DEG`` of the path's heading, and the walk stays inside a cone of that
    half-angle (widened by ``corridor_px``) from the path's end along the registered stroke's
    end tangent — so that a stroke ending on another
    stroke, or turning a corner into the next one, does not run along it.
    """
    if len(path) < 2:
        return path
    adj = graph.adjacency
    uv = graph.uv
    on = {int(x) for x in path}
    cos_max = np.cos(np.radians(PROLONG_MAX_TURN_DEG))
    tan_max = np.tan(np.radians(PROLONG_MAX_TURN_DEG))

    def walk(node: int, heading: np.ndarray, out_dir: np.ndarray) -> list[int]:
        out: list[int] = []
        kept = 0
        seen = set(on)
        cur = node
        length = 0.0
        while True:
            nbrs = [int(x) for x in adj.indices[adj.indptr[cur]:adj.indptr[cur + 1]]
                    if int(x) not in seen]
            if len(nbrs) != 1:
                break  # a free end, or a junction: the branch is not this stroke's alone
            nxt = nbrs[0]
            length += float(np.linalg.norm(uv[nxt] - uv[cur]))
            if length > max_px:
                break
            cur = nxt
            seen.add(cur)
            out.append(cur)
            rel = uv[cur] - uv[node]
            along = float(np.dot(rel, out_dir))
            across = abs(float(rel[0] * out_dir[1] - rel[1] * out_dir[0]))
            if across > corridor_px + max(along, 0.0) * tan_max or along < -corridor_px:
                break  # outside the cone around the registered stroke's prolongation
            chord = uv[cur] - uv[node]
            n = float(np.linalg.norm(chord))
            if n >= 2.0:
                if float(np.dot(chord / n, heading)) < cos_max:
                    break
                kept = len(out)
        return out[:kept]

    pts = uv[path]
    head = walk(int(path[0]), -skeleton.heading(pts, PROLONG_HEADING_PX),
                -skeleton.heading(stroke, PROLONG_HEADING_PX))
    tail = walk(int(path[-1]), -skeleton.heading(pts[::-1], PROLONG_HEADING_PX),
                -skeleton.heading(stroke[::-1], PROLONG_HEADING_PX))
    return np.r_[np.array(head[::-1], dtype=np.int64), path, np.array(tail, dtype=np.int64)]


def extract_writing(image: np.ndarray, reference: ReferenceCharacter, frame: Frame = "box",
                    config: SegmentationConfig | None = None) -> ExtractedWriting:
    """A learner's image of ``reference.char`` → per-stroke waypoints and statuses.

    A page with nothing written on it (no contrast, or nothing but specks) comes back as
    ``no_ink`` with every stroke missing. Raises a one-line DataError for an unsupported image
    (or one that is mostly ink).
    """
    cfg = config or SegmentationConfig()
    size = reference.image_size
    grey = to_grey(image)
    try:
        binar = binarise_ink(grey, cfg)
    except NoInk as e:
        return no_ink_writing(reference, frame, str(e))
    if specks_only(binar.ink, SPECK_EXTENT * min(grey.shape)):
        return no_ink_writing(reference, frame, "the page holds only specks, no writing")
    coverage, transform = normalise(binar.ink, size, frame, reference.ink_bbox())
    return segment_coverage(coverage, reference, cfg, frame, binar.method, transform)


class NoInk(DataError):
    """Nothing is written on the page (it is not an error of the input: the status is no_ink)."""


SPECK_EXTENT = 0.02  # an ink blob spanning less than 2 % of the image's side is a speck


def specks_only(ink: np.ndarray, min_extent_px: float) -> bool:
    """True if no ink blob spans ``min_extent_px`` or more (a blank page with dust on it: every
    blob is small, so the share-of-all-ink rule cannot drop them)."""
    import cv2

    n, _, stats, _ = cv2.connectedComponentsWithStats(ink.astype(np.uint8), connectivity=8)
    if n <= 1:
        return True
    extent = np.maximum(stats[1:, cv2.CC_STAT_WIDTH], stats[1:, cv2.CC_STAT_HEIGHT])
    return bool(extent.max() < min_extent_px)


def no_ink_writing(reference: ReferenceCharacter, frame: str, why: str,
                   detection: dict | None = None, homography: np.ndarray | None = None
                   ) -> ExtractedWriting:
    """The result for a page without writing: every stroke missing, status ``no_ink``."""
    size = reference.image_size
    reason = (f"no ink: {why}; if the participant wrote, retake the picture with the writing "
              "dark and in view, otherwise record the writing as not done")
    statuses = tuple(StrokeStatus("missing", 0.0, reason) for _ in range(reference.n_strokes))
    nan = Waypoints(tuple(np.full((c, 2), np.nan) for c in reference.counts), "px")
    eye = np.hstack([np.eye(2), np.zeros((2, 1))])
    return ExtractedWriting(reference.char, nan, statuses, np.full((size, size), 255, np.uint8),
                            frame, "none", eye, eye, 0.0, (reason,), True, homography,
                            detection or {})


def segment_coverage(coverage: np.ndarray, reference: ReferenceCharacter,
                     cfg: SegmentationConfig, frame: str, binarisation: str,
                     transform: np.ndarray, bridge_px: float = 0.0) -> ExtractedWriting:
    """Steps 4–5 of the module docstring on the S×S ink coverage (``normalise``'s output):
    thin, register, find and judge every stroke. ``bridge_px`` > 0 first joins facing stroke
    ends across dry-pen gaps up to that length (:func:`bridge_gaps`)."""
    import cv2

    size = reference.image_size
    ink = coverage >= 0.5
    if not ink.any():
        raise DataError("no ink is left after normalising the image to "
                        f"{size}×{size}: the writing is too faint or too small")
    normalised_image = np.round(255 * (1.0 - coverage)).astype(np.uint8)
    radius = cv2.distanceTransform(ink.astype(np.uint8), cv2.DIST_L2, 5)
    graph = skeleton.skeleton_graph(skeleton.thin(ink, "guo_hall"))
    if bridge_px > 0:
        graph = bridge_gaps(graph, bridge_px)

    ref_box = reference.ink_bbox()
    ref_wp = reference.waypoints
    uv = graph.uv
    reg = register.register_to_skeleton(ref_wp, uv, ref_box, ink_bbox(ink),
                                        prune_starts=bridge_px > 0)
    registered = [register.apply(reg.matrix, s) for s in ref_wp]
    if graph.n:
        registered = [register.shift_stroke(s, uv, 2.0 * cfg.tolerance_px,
                                            cfg.corridor_px) for s in registered]

    paths: list[np.ndarray] = []
    for stroke in registered:
        reach = 2.0 * cfg.tolerance_px
        p = _stroke_path(graph, stroke, cfg.corridor_px, reach)
        paths.append(_prolong_along_branch(graph, p, 4 * reach, stroke, cfg.tolerance_px)
                     if len(p) else p)

    strokes_out: list[np.ndarray] = []
    statuses: list[StrokeStatus] = []
    dense_found: list[np.ndarray | None] = []
    deg = graph.degrees()
    for p, stroke in zip(paths, registered, strict=True):
        n_k = len(stroke)
        if len(p) < 2:
            dense_found.append(None)
            strokes_out.append(np.full((n_k, 2), np.nan))
            statuses.append(StrokeStatus("missing", 0.0, NO_INK_NEAR))
            continue
        pts = skeleton.smooth(uv[p], reference.extraction.smoothing_px)
        end_r = [float(radius[tuple(graph.rc[q])]) if deg[q] <= 1 else 0.0
                 for q in (p[0], p[-1])]
        pts = _extend_ends(pts, ink, end_r, reference.extraction.end_margin_px)
        dense_found.append(skeleton.resample(pts, max(int(skeleton.polyline_length(pts) * 2), 2)))
        strokes_out.append(skeleton.resample(pts, n_k))
        statuses.append(StrokeStatus("found", 1.0))

    statuses = _judge(statuses, dense_found, registered, cfg)
    unexplained, issues, near = _unexplained(graph, radius, dense_found, registered, cfg,
                                             end_hooks=bridge_px > 0, gap_px=bridge_px)
    for k in near:
        s = statuses[k]
        if s.status == "found":
            statuses[k] = StrokeStatus("doubtful", min(s.score, cfg.found_score - 1e-3),
                                       EXTRA_NEXT_TO)
    if reg.implausible:
        issues.append(reg.implausible)
        statuses = [StrokeStatus("doubtful" if s.status == "found" else s.status,
                                 min(s.score, cfg.found_score - 1e-3),
                                 s.reason or f"{reg.implausible}: {IMPLAUSIBLE_DO}")
                    for s in statuses]
    for k, s in enumerate(statuses):
        if s.status == "missing":
            strokes_out[k] = np.full((len(registered[k]), 2), np.nan)
    return ExtractedWriting(
        reference.char, Waypoints(tuple(strokes_out), "px"), tuple(statuses),
        normalised_image, frame, binarisation, transform, reg.matrix, unexplained, tuple(issues))


BRIDGE_COST = 2.0  # a bridged gap costs twice its length in the path search
BRIDGE_TURN_DEG = 35.0  # a gap is bridged within this angle of the end's outward tangent


def bridge_gaps(graph: skeleton.SkeletonGraph, max_px: float,
                max_turn_deg: float = BRIDGE_TURN_DEG) -> skeleton.SkeletonGraph:
    """The skeleton graph with *gap edges* across dry-pen breaks.

    From every free end (a node of degree 1) an edge goes to the nearest node of another piece
    of skeleton that lies within ``max_px`` and within ``max_turn_deg`` of the end's outward
    tangent (over its last 4 px): the pen went on in that direction and the ink did not. The
    edge's length counts ``BRIDGE_COST`` times, so a path crosses a gap only when the stroke
    it follows goes that way; the ink itself is left as it is.
    """
    if graph.n < 2:
        return graph
    adj = graph.adjacency
    deg = graph.degrees()
    ends = np.flatnonzero(deg == 1)
    if len(ends) == 0:
        return graph
    _, piece = adj.components()
    uv = graph.uv
    cos_max = np.cos(np.radians(max_turn_deg))
    edges: dict[tuple[int, int], float] = {}
    for e in ends:
        cur, prev, walked = int(e), -1, 0.0
        while walked < 4.0:
            nbrs = [int(x) for x in adj.indices[adj.indptr[cur]:adj.indptr[cur + 1]] if x != prev]
            if len(nbrs) != 1:
                break
            walked += float(np.linalg.norm(uv[nbrs[0]] - uv[cur]))
            prev, cur = cur, nbrs[0]
        out_dir = uv[e] - uv[cur]
        norm = float(np.linalg.norm(out_dir))
        if norm == 0:
            continue
        out_dir /= norm
        rel = uv - uv[e]
        dist = np.linalg.norm(rel, axis=1)
        ok = (dist > 0) & (dist <= max_px) & (piece != piece[e])
        if not ok.any():
            continue
        cand = np.flatnonzero(ok)
        facing = (rel[cand] @ out_dir) >= cos_max * dist[cand]
        cand = cand[facing]
        if len(cand) == 0:
            continue
        t = int(cand[np.argmin(dist[cand])])
        edges[(min(int(e), t), max(int(e), t))] = BRIDGE_COST * float(dist[t])
    if not edges:
        return graph
    (r, c), w = np.array(list(edges)).T, np.array(list(edges.values()))
    extra = Graph.from_edges(np.r_[r, c], np.r_[c, r], np.r_[w, w], adj.n)
    return skeleton.SkeletonGraph(graph.rc, adj.plus(extra), graph.shape)


def _extend_ends(points: np.ndarray, ink: np.ndarray, end_radius: list[float],
                 margin_px: float) -> np.ndarray:
    """Prolong the found centre line to ``margin_px`` inside the ink edge at its free ends, as
    the reference's are (thinning eats about a half-width at a stroke end), by no more than the
    local half-width + 1 px. An end with radius 0 (a junction, or the middle of another stroke)
    is left where it is."""
    limits = tuple(r + 1.0 if r > 0 else 0.0 for r in end_radius)
    return skeleton.extend_to_ink_edge(points, ink, margin_px, max_px=limits)


def _judge(statuses: list[StrokeStatus], found: list[np.ndarray | None],
           registered: list[np.ndarray], cfg: SegmentationConfig) -> list[StrokeStatus]:
    """Score each found stroke against its registered reference stroke and its neighbours.

    "Near" is within ``tolerance_px`` or ``LENGTH_TOLERANCE`` of the stroke's length, whichever
    is larger: a learner's long stroke strays further than a short one and is still that
    stroke."""
    out = list(statuses)
    # the share of each found path lying within 1.5 px of each other one, both ways from one
    # matrix per pair
    near_share: dict[tuple[int, int], float] = {}
    for k, f in enumerate(found):
        for j in range(k + 1, len(found)):
            if f is None or found[j] is None:
                continue
            to_j, to_k = skeleton.nearest_both(f, found[j])
            near_share[k, j] = float(np.mean(to_j <= 1.5))
            near_share[j, k] = float(np.mean(to_k <= 1.5))
    for k, f in enumerate(found):
        if f is None:
            continue
        length = skeleton.polyline_length(registered[k])
        tol = max(cfg.tolerance_px, LENGTH_TOLERANCE * length)
        ref = skeleton.resample(registered[k], max(int(length * 2), 2))
        ref_to_f, f_to_ref = skeleton.nearest_both(ref, f)
        cover = float(np.mean(ref_to_f <= tol))
        inside = float(np.mean(f_to_ref <= tol))
        shared = 0.0
        partner = -1
        for j, g in enumerate(found):
            if j == k or g is None:
                continue
            near = near_share[k, j]
            if near > shared:
                shared, partner = near, j
        overlap_penalty = max(0.0, shared - 0.3) / 0.7
        score = cover * inside * (1.0 - overlap_penalty)
        if score >= cfg.found_score:
            out[k] = StrokeStatus("found", score)
            continue
        worst = min((cover, f"covers only {cover:.0%} of the registered reference stroke "
                     f"(low ink coverage): {LOW_COVER_DO}"),
                    (inside, f"{1 - inside:.0%} of its path is far from the registered "
                     f"reference stroke: {FAR_DO}"),
                    (1.0 - overlap_penalty, f"shares {shared:.0%} of its path with stroke "
                     f"{partner + 1}: {SHARED_DO}"))[1]
        status: Status = "doubtful" if score >= cfg.doubtful_score else "missing"
        out[k] = StrokeStatus(status, score, worst)
    return out


def _unexplained(graph: skeleton.SkeletonGraph, radius: np.ndarray,
                 found: list[np.ndarray | None], registered: list[np.ndarray],
                 cfg: SegmentationConfig, end_hooks: bool = False, gap_px: float = 0.0
                 ) -> tuple[float, list[str], set[int]]:
    """Skeleton pieces that no found stroke explains (an extra stroke, a wrong path).

    Skeleton pixels farther than ``EXPLAINED_PX`` from every found path form pieces. Thinning
    leaves short spurs at stroke ends and sharp corners that reach about two half-widths out,
    so a piece counts only if it is longer than ``extra_ink_px`` or reaches farther than
    ``max(0.6·extra_ink_px, SPUR_REACH × r)`` from the found strokes, r being the largest
    half-width along the piece (a spur starts in the thick blob of the corner it comes from).
    With ``end_hooks`` (photos) a piece shorter than ``extra_ink_px`` that starts at a found
    stroke's end is that stroke's hook or landing blot, not extra writing; and so is one, as
    short, beyond a dry-pen gap of up to ``gap_px`` past a found stroke's end, in the
    direction the stroke goes there (within ``BRIDGE_TURN_DEG`` of its last 4 px): the pen
    went on or landed there and the ink broke off (a path ends where the ink it follows does).
    """
    all_found = [f for f in found if f is not None]
    if graph.n == 0:
        return 0.0, [], set()
    if not all_found:
        return float(graph.n), ["no stroke was found"], set()
    d = skeleton.nearest_distances(graph.uv, np.concatenate(all_found))
    far = d > EXPLAINED_PX
    if not far.any():
        return 0.0, [], set()
    node_radius = radius[graph.rc[:, 0], graph.rc[:, 1]]
    ends = np.array([p for f in all_found for p in (f[0], f[-1])])
    beyond = _beyond_ends(all_found) if end_hooks and gap_px > 0 else None
    idx = np.flatnonzero(far)
    sub = graph.adjacency.induced(idx)
    n_comp, labels = sub.components()
    total = 0.0
    issues: list[str] = []
    near: set[int] = set()
    for c in range(n_comp):
        members = labels == c
        nodes = idx[members]
        length = sub.induced(np.flatnonzero(members)).total_length() / 2 + 1.0
        reach = float(d[nodes].max())
        reach_limit = max(0.6 * cfg.extra_ink_px, SPUR_REACH * float(node_radius[nodes].max()))
        if length < cfg.extra_ink_px and reach < reach_limit:
            continue
        if end_hooks and length < cfg.extra_ink_px and float(skeleton.nearest_distances(
                graph.uv[nodes], ends).min()) <= EXPLAINED_PX + 2.0:
            continue
        if beyond is not None and length < cfg.extra_ink_px and _past_an_end(
                graph.uv[nodes], beyond, gap_px + EXPLAINED_PX):
            continue
        total += length
        centre = graph.uv[nodes].mean(axis=0)
        dists = [float(skeleton.nearest_distances(centre[None], r)[0]) for r in registered]
        k = int(np.argmin(dists))
        near.add(k)
        issues.append(f"{length:.0f} px of ink near stroke {k + 1} belong to no stroke "
                      "(an extra stroke?)")
    return total, issues, near


def _beyond_ends(found: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Both ends of every found path and their outward tangents (unit vectors, over the last
    4 px of the path; a path shorter than that: its chord)."""
    ends, out = [], []
    for f in found:
        s = skeleton.arc_length(f)
        for p, inner in ((f[0], f[min(int(np.searchsorted(s, 4.0)), len(f) - 1)]),
                         (f[-1], f[max(int(np.searchsorted(s, s[-1] - 4.0, "right")) - 1, 0)])):
            d = p - inner
            n = float(np.hypot(d[0], d[1]))
            if n > 0:
                ends.append(p)
                out.append(d / n)
    return np.array(ends).reshape(-1, 2), np.array(out).reshape(-1, 2)


def _past_an_end(pts: np.ndarray, beyond: tuple[np.ndarray, np.ndarray], max_px: float
                 ) -> bool:
    """Whether the point of ``pts`` nearest to some found path's end lies within ``max_px``
    of it and within ``BRIDGE_TURN_DEG`` of the path's outward tangent there
    (:func:`_beyond_ends`)."""
    ends, out = beyond
    cos_max = np.cos(np.radians(BRIDGE_TURN_DEG))
    for p, t in zip(ends, out, strict=True):
        rel = pts - p
        dist = np.hypot(rel[:, 0], rel[:, 1])
        j = int(np.argmin(dist))
        if 0 < dist[j] <= max_px and float(rel[j] @ t) >= cos_max * dist[j]:
            return True
    return False
