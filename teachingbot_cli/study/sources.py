"""Writing sources for sessions with a person: images from a camera or scanner.

- :class:`PromptedImages`: the operator is asked for each writing's image file; the operator
  also marks when the participant starts and finishes, which times the writing.
- :class:`WatchedFolder`: the runner waits for the next image to appear in a folder (a scanner's
  or camera's output folder); the writing is timed from the moment it was asked for until the
  image file appears. That over-estimates (it includes taking the picture), and the protocol's
  per-stroke duration is a floor, so an image dropped in at once does not make a 0 s writing.

Either way the image is read as stored (``characters.segment.read_image``) and returned
unprocessed: the study extracts the waypoints exactly as it does for a simulated trial. An
image that cannot be read (corrupt, truncated, not an image) is reported and asked for again,
at most ``[capture] max_retries`` times, before the session stops on it. The
pen path recorded by the robot in transparent mode is the third source
(``study.robot_capture``).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from teachingbot_cli.characters.segment import IMAGE_SUFFIXES, read_image
from teachingbot_cli.errors import DataError, TBError
from teachingbot_cli.study.capture import CapturedWriting, WritingRequest
from teachingbot_cli.study.config import CaptureConfig


class PromptedImages:
    """Ask the operator for the image of each writing."""

    def __init__(self, operator, capture: CaptureConfig, n_strokes: Callable[[str], int],
                 clock: Callable[[], float] = time.monotonic,
                 announce: Callable[[str], None] | None = None):
        self.operator = operator
        self.capture = capture
        self.n_strokes = n_strokes
        self.clock = clock
        self.announce = announce or (lambda _msg: None)

    def write(self, request: WritingRequest) -> CapturedWriting:
        timing = getattr(self.operator, "time_writing", None)
        duration = timing(request) if callable(timing) else None
        unreadable = _Unreadable(self.capture.max_retries, request)
        while True:
            path = self.operator.image_for(request)
            try:
                image = read_image(path)
                break
            except DataError as e:
                unreadable.add(path, e)
                self.announce(f"{e} — give the image of {request.key} again")
        if duration is None:
            duration = self.capture.duration_per_stroke_s * self.n_strokes(request.char)
        return CapturedWriting(image, None, float(duration), {"image_file": str(path)})

    def snapshot(self) -> dict[str, Any]:
        return {}

    def restore(self, snapshot: dict[str, Any]) -> None:
        pass


class WatchedFolder:
    """Wait for each writing's image to be dropped into ``folder`` (newest unseen image)."""

    def __init__(self, folder: Path, capture: CaptureConfig, n_strokes: Callable[[str], int],
                 clock: Callable[[], float] = time.monotonic, sleep: Callable[[float], None] = time.sleep,
                 announce: Callable[[str], None] | None = None):
        self.folder = Path(folder)
        if not self.folder.is_dir():
            raise TBError(f"{self.folder}: watched folder does not exist; create it or give "
                          "the scanner's output folder as --capture folder:DIR")
        self.capture = capture
        self.n_strokes = n_strokes
        self.clock = clock
        self.sleep = sleep
        self.announce = announce or (lambda _msg: None)
        self._seen: set[str] = {p.name for p in self._images()}

    def _images(self) -> list[Path]:
        return sorted((p for p in self.folder.iterdir()
                       if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES),
                      key=lambda p: (p.stat().st_mtime, p.name))

    def _stable(self, p: Path) -> bool:
        """A file still being written changes size between two looks."""
        size = p.stat().st_size
        self.sleep(min(self.capture.folder_poll_s, 0.2))
        return size > 0 and p.stat().st_size == size

    def write(self, request: WritingRequest) -> CapturedWriting:
        self.announce(f"waiting for the image of {request.key} in {self.folder}")
        t0 = waiting_since = self.clock()
        unreadable = _Unreadable(self.capture.max_retries, request)
        while True:
            new = [p for p in self._images() if p.name not in self._seen]
            if new and self._stable(new[0]):
                path = new[0]
                self._seen.add(path.name)
                try:
                    image = read_image(path)
                except DataError as e:
                    unreadable.add(path, e)
                    self.announce(f"{e} — put the image of {request.key} into {self.folder} "
                                  "again")
                    waiting_since = self.clock()
                    continue
                elapsed = self.clock() - t0
                floor = self.capture.duration_per_stroke_s * self.n_strokes(request.char)
                return CapturedWriting(image, None, float(max(floor, elapsed)),
                                       {"image_file": str(path), "waited_s": round(elapsed, 3)})
            if self.clock() - waiting_since > self.capture.folder_timeout_s:
                raise TBError(f"no new image in {self.folder} within "
                              f"{self.capture.folder_timeout_s:g} s for writing {request.key} "
                              "([capture] folder_timeout_s)")
            self.sleep(self.capture.folder_poll_s)

    def snapshot(self) -> dict[str, Any]:
        return {"seen": sorted(self._seen)}

    def restore(self, snapshot: dict[str, Any]) -> None:
        self._seen |= set(snapshot.get("seen", []))


class _Unreadable:
    """The unreadable images given for one writing; one more than ``max_retries`` stops it."""

    def __init__(self, max_retries: int, request: WritingRequest):
        self.max_retries = max_retries
        self.request = request
        self.paths: list[Path] = []

    def add(self, path: Path, error: DataError) -> None:
        self.paths.append(Path(path))
        if len(self.paths) > self.max_retries:
            names = ", ".join(p.name for p in self.paths)
            raise TBError(f"writing {self.request.key}: {len(self.paths)} unreadable image(s) "
                          f"({names}), as many as [capture] max_retries = {self.max_retries} "
                          f"allows; the last: {error}") from None
