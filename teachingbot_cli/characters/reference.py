"""Reference waypoints χ_c from the reference character's images (paper §III-A, Alg. 1 line 1).

The paper extracts the reference waypoints ``{χ_c^n}_{n=1..N}`` "from the image of the
reference character based on image processing". Here each stroke image ``S_c`` (rendered from
the data, :mod:`~teachingbot_cli.characters.render`) is

1. binarised at half ink coverage,
2. thinned (Guo–Hall by default, :func:`~teachingbot_cli.characters.skeleton.thin`),
3. turned into a skeleton graph whose longest path is the centre line (spurs dropped; a short
   end "foot" is swapped for the straight branch beside it,
   :func:`~teachingbot_cli.characters.skeleton.straighten_ends`),
4. smoothed along its arc and prolonged to just inside the ink's edge (thinning eats the ends),
5. given its writing direction by the rules of :mod:`~teachingbot_cli.characters.direction`
   (from the image only — the data's medians are the independent truth used to check it),
6. resampled uniformly in arc length to the stroke's share ``n_s`` of the N waypoints
   (:func:`share_waypoints`).

The data's medians, mapped to pixels and resampled to the same counts, ride along as
``medians_px`` so that anyone can compare against the independent truth.

What :func:`load_reference` builds is also stored in the cache (:func:`stored_path`), named by
everything it is made from — the character's outlines and medians, N, S, the extraction
settings and the source of the code that builds it — so a later process reads it back
(bit-identical) instead of rendering and thinning again, and any change to one of those
builds afresh.
"""

from __future__ import annotations

import hashlib
import os
import threading
import zipfile
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from teachingbot_cli.characters import direction, render, skeleton
from teachingbot_cli.characters.config import ExtractionConfig
from teachingbot_cli.characters.page import Page
from teachingbot_cli.characters.source import CharacterData, CharacterSource, open_source
from teachingbot_cli.characters.types import Waypoints
from teachingbot_cli.errors import ConfigError, DataError
from teachingbot_cli.paths import cache_dir

DEFAULT_N_WAYPOINTS = 200  # the paper's N
DEFAULT_IMAGE_SIZE = 128  # the paper's 128 × 128 images


def share_waypoints(lengths: Sequence[float], n_total: int, minimum: int) -> tuple[int, ...]:
    """Split ``n_total`` waypoints over strokes in proportion to their lengths.

    Rule (Hamilton's largest-remainder method with a floor): every stroke whose proportional
    quota ``n_total·ℓ_s/Σℓ`` is below ``minimum`` gets exactly ``minimum``; the remaining
    strokes share what is left in proportion to their lengths, each taking the integer part of
    its quota, and the leftover waypoints go one each to the largest fractional parts (ties:
    the earlier stroke). The counts sum to ``n_total`` exactly.
    """
    lengths = np.maximum(np.asarray(lengths, dtype=float), 0.0)
    k = len(lengths)
    if k == 0:
        raise ValueError("no strokes to share waypoints over")
    if k * minimum > n_total:
        raise ConfigError(f"n_waypoints = {n_total} cannot give {k} strokes at least "
                          f"{minimum} waypoints each: raise characters.n_waypoints or lower "
                          "characters.extraction.min_stroke_waypoints")
    if lengths.sum() <= 0:
        lengths = np.ones(k)
    fixed = np.zeros(k, dtype=bool)
    while True:
        pool = n_total - minimum * fixed.sum()
        free_len = lengths[~fixed].sum()
        quota = np.where(fixed, minimum, pool * lengths / free_len if free_len > 0 else 0.0)
        newly = (~fixed) & (quota < minimum)
        if not newly.any():
            break
        fixed |= newly
    counts = np.where(fixed, minimum, np.floor(quota)).astype(int)
    left = n_total - counts.sum()
    frac = np.where(fixed, -1.0, quota - np.floor(quota))
    order = sorted(range(k), key=lambda i: (-frac[i], i))
    for i in order[:left]:
        counts[i] += 1
    return tuple(int(c) for c in counts)


@dataclass(frozen=True)
class StrokeCentreline:
    """One stroke's centre line in writing order (dense, pixel frame) and its half-widths."""

    points: np.ndarray
    radius: np.ndarray = field(repr=False)

    @property
    def length(self) -> float:
        return skeleton.polyline_length(self.points)


def stroke_centreline(stroke_image: np.ndarray, config: ExtractionConfig) -> StrokeCentreline:
    """Steps 1–5 of the module docstring for one stroke image (paper 255, ink 0)."""
    import cv2

    mask = skeleton.binarise(stroke_image)
    if not mask.any():
        raise DataError("a stroke image has no ink: the stroke outline is empty or outside "
                        "the image")
    radius = cv2.distanceTransform(mask.astype(np.uint8), cv2.DIST_L2, 5)
    graph = skeleton.skeleton_graph(skeleton.thin(mask, config.thinning))
    path = skeleton.straighten_ends(graph, skeleton.longest_path(graph), radius)
    points = graph.uv[path]
    points = skeleton.smooth(points, config.smoothing_px)
    points = skeleton.extend_to_ink_edge(points, mask, config.end_margin_px)
    dense = skeleton.resample(points, max(int(np.ceil(skeleton.polyline_length(points) * 2)), 8))
    return StrokeCentreline(direction.orient(dense, radius), radius)


@dataclass(frozen=True)
class ReferenceCharacter:
    """A reference character: its data, images and reference waypoints χ_c.

    ``image`` and ``stroke_images`` are S×S uint8 (paper 255, ink 0). ``waypoints`` are the
    image-extracted reference waypoints in pixels, per stroke in stroke order, uniform in arc
    length, summing to N. ``medians_px`` are the data's medians mapped to pixels and resampled
    to the same per-stroke counts (the independent truth; never used to make ``waypoints``).
    ``extraction`` are the settings it was made with (learner writings are smoothed and ended
    the same way).
    """

    char: str
    data: CharacterData = field(repr=False)
    image: np.ndarray = field(repr=False)
    stroke_images: tuple[np.ndarray, ...] = field(repr=False)
    waypoints: Waypoints = field(repr=False)
    medians_px: Waypoints = field(repr=False)
    extraction: ExtractionConfig = field(default_factory=ExtractionConfig, repr=False)

    @property
    def image_size(self) -> int:
        return int(self.image.shape[0])

    @property
    def n_strokes(self) -> int:
        return len(self.stroke_images)

    @property
    def counts(self) -> tuple[int, ...]:
        return self.waypoints.counts

    def waypoints_m(self, page: Page) -> Waypoints:
        """The reference waypoints in workspace metres on ``page``."""
        if page.image_size != self.image_size:
            raise ConfigError(f"page is for {page.image_size}-pixel images, the reference of "
                              f"{self.char!r} is {self.image_size} px: use the same image_size")
        return self.waypoints.map(page.to_metres, unit="m")

    def ink_bbox(self) -> tuple[float, float, float, float]:
        """(u0, v0, u1, v1) of the character's ink, continuous pixel frame."""
        return ink_bbox(skeleton.binarise(self.image))


def ink_bbox(mask: np.ndarray) -> tuple[float, float, float, float]:
    """(u0, v0, u1, v1) bounding the True pixels of ``mask`` (pixel edges, page frame)."""
    rows = np.flatnonzero(mask.any(axis=1))
    cols = np.flatnonzero(mask.any(axis=0))
    if len(rows) == 0:
        raise DataError("the image has no ink")
    return float(cols[0]), float(rows[0]), float(cols[-1] + 1), float(rows[-1] + 1)


def build_reference(data: CharacterData, n_waypoints: int = DEFAULT_N_WAYPOINTS,
                    image_size: int = DEFAULT_IMAGE_SIZE,
                    extraction: ExtractionConfig | None = None) -> ReferenceCharacter:
    """Render ``data``, extract its reference waypoints and share N over the strokes."""
    cfg = extraction or ExtractionConfig()
    stroke_images = tuple(render.render_stroke(o, image_size) for o in data.strokes)
    image = render.render_strokes(data.strokes, image_size)
    lines = [stroke_centreline(img, cfg) for img in stroke_images]
    counts = share_waypoints([ln.length for ln in lines], n_waypoints, cfg.min_stroke_waypoints)
    waypoints = Waypoints(tuple(skeleton.resample(ln.points, n)
                                for ln, n in zip(lines, counts, strict=True)), "px")
    medians = Waypoints(tuple(skeleton.resample(render.data_to_pixels(m, image_size), n)
                              for m, n in zip(data.medians, counts, strict=True)), "px")
    for img in (image, *stroke_images):
        img.setflags(write=False)
    return ReferenceCharacter(data.char, data, image, stroke_images, waypoints, medians, cfg)


_cache: dict[tuple, ReferenceCharacter] = {}
_lock = threading.Lock()


@lru_cache(maxsize=4)
def _default_source(spec: str | None) -> CharacterSource:
    return open_source(spec)


def default_source() -> CharacterSource:
    """``open_source()``, opened once per data location (``$TB_CHARACTER_DATA``)."""
    return _default_source(os.environ.get("TB_CHARACTER_DATA") or None)


def load_reference(char: str, source: CharacterSource | None = None,
                   n_waypoints: int = DEFAULT_N_WAYPOINTS,
                   image_size: int = DEFAULT_IMAGE_SIZE,
                   extraction: ExtractionConfig | None = None) -> ReferenceCharacter:
    """The reference character ``char`` (cached in-process per data, char, N, S, settings).

    ``source=None`` uses the default character data (:func:`source.open_source`). Unknown
    characters raise a one-line :class:`DataError` naming the character.
    """
    if not isinstance(char, str) or len(char) != 1:
        raise DataError(f"{char!r} is not a single character")
    src = source if source is not None else default_source()
    cfg = extraction or ExtractionConfig()
    key = (getattr(src, "description", id(src)), char, int(n_waypoints), int(image_size), cfg)
    with _lock:
        hit = _cache.get(key)
    if hit is not None:
        return hit
    data = src.get(char)
    path = stored_path(data, n_waypoints, image_size, cfg)
    ref = _read_stored(path, data, n_waypoints, image_size, cfg)
    if ref is None:
        ref = build_reference(data, n_waypoints, image_size, cfg)
        _store(ref, path)
    with _lock:
        _cache[key] = ref
    return ref


STORE_FORMAT = 1
BUILD_SOURCES = ("reference.py", "render.py", "skeleton.py", "graph.py", "graph_kernel.py",
                 "direction.py", "types.py", "config.py")
"""The files of :mod:`teachingbot_cli.characters` whose code decides what a reference is."""


@lru_cache(maxsize=1)
def _code_digest() -> str:
    h = hashlib.sha256()
    here = os.path.dirname(os.path.abspath(__file__))
    for name in BUILD_SOURCES:
        h.update(name.encode())
        with open(os.path.join(here, name), "rb") as f:
            h.update(f.read())
    return h.hexdigest()


def stored_path(data: CharacterData, n_waypoints: int, image_size: int,
                config: ExtractionConfig) -> os.PathLike[str]:
    """Where the reference of ``data`` with these settings is stored in the cache: a file
    named by a digest of the data's outlines and medians, N, S, the settings and the code."""
    h = hashlib.sha256()
    h.update(f"v{STORE_FORMAT} {_code_digest()} {data.char} {int(n_waypoints)} "
             f"{int(image_size)} {config.model_dump_json()}".encode())
    for outline in data.strokes:
        h.update(outline.encode() + b"\0")
    for median in data.medians:
        m = np.ascontiguousarray(median, dtype=float)
        h.update(str(m.shape).encode() + m.tobytes())
    return cache_dir() / "references" / f"{h.hexdigest()[:40]}.npz"


def _read_stored(path, data: CharacterData, n_waypoints: int, image_size: int,
                 config: ExtractionConfig) -> ReferenceCharacter | None:
    """The stored reference, or None when there is none or it does not read back whole."""
    try:
        with np.load(path, allow_pickle=False) as z:
            image, strokes = z["image"], z["stroke_images"]
            points, medians, counts = z["waypoints"], z["medians_px"], z["counts"]
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile):
        return None
    k, s = data.n_strokes, int(image_size)
    if (image.shape != (s, s) or strokes.shape != (k, s, s) or counts.shape != (k,)
            or image.dtype != np.uint8 or strokes.dtype != np.uint8
            or int(counts.sum()) != n_waypoints or points.shape != (n_waypoints, 2)
            or medians.shape != (n_waypoints, 2)):
        return None
    cuts = np.cumsum(counts)[:-1]
    stroke_images = tuple(strokes[i] for i in range(k))
    for img in (image, *stroke_images):
        img.setflags(write=False)
    return ReferenceCharacter(data.char, data, image, stroke_images,
                              Waypoints(tuple(np.split(points, cuts)), "px"),
                              Waypoints(tuple(np.split(medians, cuts)), "px"), config)


def _store(ref: ReferenceCharacter, path) -> None:
    """Write ``ref`` to ``path`` atomically (concurrent processes may store the same one); an
    unwritable cache only costs the speed-up."""
    import io

    from teachingbot_cli.config import atomic_write_bytes

    blob = io.BytesIO()
    np.savez_compressed(blob, image=ref.image, stroke_images=np.stack(ref.stroke_images),
                        waypoints=np.concatenate(ref.waypoints.strokes),
                        medians_px=np.concatenate(ref.medians_px.strokes),
                        counts=np.asarray(ref.counts, dtype=np.int64))
    try:
        atomic_write_bytes(path, blob.getvalue())
    except OSError:
        pass


def reference_for(protocol, char: str, source: CharacterSource | None = None
                  ) -> ReferenceCharacter:
    """:func:`load_reference` with the protocol's N, S and extraction settings."""
    c = protocol.characters
    return load_reference(char, source, c.n_waypoints, c.image_size, c.extraction)


def stroke_counts(chars, source: CharacterSource | None = None) -> dict[str, int]:
    """Each character's number of strokes, read from the data (a reference's ``n_strokes``,
    without rendering and extracting it: what planning and checking a study need)."""
    src = source if source is not None else default_source()
    return {c: src.get(c).n_strokes for c in chars}


def page_for(protocol) -> Page:
    """The protocol's page mapping for its image size."""
    return Page.from_config(protocol.page, protocol.characters.image_size)
