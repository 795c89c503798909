"""Writing sources for sessions with a person: images from a camera or scanner.

- :class:`PromptedImages`: the operator is asked for each writing's image file; the operator
  also marks when the participant starts and finishes, which times the writing.
- :class:`WatchedFolder`: the runner waits for the next image to appear in a folder (a scanner's
  or camera's output folder); the writing is timed from the moment it was asked for until the
  image file appears. That over-estimates (it includes taking the picture), and the protocol's
  per-stroke duration is a floor, so an image dropped in at once does not make a 0 s writing.
  Images of the printed practice sheet (``tb sheet make``) are matched to their writing by the
  sheet's label (:class:`LabelMatcher`), not by arrival order.
- :class:`CameraSource` (``camera:N``): the operator shows the sheet to a camera (OpenCV
  ``VideoCapture``) and confirms; the frame is kept if the sheet or its markers are in view,
  it is sharp, and its label names the writing asked for — otherwise the operator is told why
  and the picture is retaken.

Either way the image is read as a picture viewer shows it (``characters.segment.read_image``: as
stored, turned upright as its EXIF Orientation says) and returned unprocessed: the study
extracts the waypoints exactly as it does for a simulated trial. An
image that cannot be read (corrupt, truncated, not an image) is reported and asked for again,
at most ``[capture] max_retries`` times, before the session stops on it. The
pen path recorded by the robot in transparent mode is the third source
(``study.robot_capture``).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from teachingbot_cli.characters.segment import IMAGE_SUFFIXES, UNREADABLE_PHOTO_SUFFIXES, read_image
from teachingbot_cli.errors import DataError, TBError
from teachingbot_cli.study.capture import CapturedWriting, WritingRequest
from teachingbot_cli.study.config import CaptureConfig

_WATCHED = IMAGE_SUFFIXES + UNREADABLE_PHOTO_SUFFIXES
"""What a watched folder looks at: an iPhone's HEIC is reported as unreadable (and asked for
again as JPEG) rather than waited past."""


class PromptedImages:
    """Ask the operator for the image of each writing."""

    def __init__(self, operator, capture: CaptureConfig, n_strokes: Callable[[str], int],
                 clock: Callable[[], float] = time.monotonic,
                 announce: Callable[[str], None] | None = None,
                 matcher: LabelMatcher | None = None):
        self.operator = operator
        self.capture = capture
        self.n_strokes = n_strokes
        self.clock = clock
        self.announce = announce or (lambda _msg: None)
        self.matcher = matcher

    def write(self, request: WritingRequest) -> CapturedWriting:
        """The image the operator names; with a ``matcher`` (``[capture] match_labels``) a
        labelled sheet of another writing or participant is refused and asked for again (a
        file name mistyped by one digit is an easy mistake and would go unnoticed)."""
        timing = getattr(self.operator, "time_writing", None)
        duration = timing(request) if callable(timing) else None
        unreadable = _Unreadable(self.capture.max_retries, request)
        notes: dict[str, Any] = {}
        while True:
            path = self.operator.image_for(request)
            try:
                image = read_image(path)
            except DataError as e:
                unreadable.add(path, e)
                self.announce(f"{e} — give the image of {request.key} again")
                continue
            if self.matcher is None:
                break
            verdict, said = self.matcher.verdict(request, Path(path), image)
            if verdict == "label":
                notes = said
                break
            if verdict == "unlabelled":
                notes = {"label": None, "matched_by": "the operator (no sheet label)"}
                break
            self.announce(f"{said} — give the image of {request.key}")
        if duration is None:
            duration = self.capture.duration_per_stroke_s * self.n_strokes(request.char)
        return CapturedWriting(image, None, float(duration), {"image_file": str(path), **notes})

    def snapshot(self) -> dict[str, Any]:
        return {}

    def restore(self, snapshot: dict[str, Any]) -> None:
        pass


class WatchedFolder:
    """Wait for each writing's image to be dropped into ``folder`` (newest unseen image)."""

    def __init__(self, folder: Path, capture: CaptureConfig, n_strokes: Callable[[str], int],
                 clock: Callable[[], float] = time.monotonic, sleep: Callable[[float], None] = time.sleep,
                 announce: Callable[[str], None] | None = None,
                 matcher: LabelMatcher | None = None):
        self.matcher = matcher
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
        # images that could not be read, by name: (size, mtime_ns) as they were then. The
        # operator is asked to put the image in again, and may well copy it under the same
        # name; a file changed since is looked at anew.
        self._unreadable: dict[str, tuple[int, int]] = {}

    def _images(self) -> list[Path]:
        """The folder's image files, oldest first. Hidden files are not looked at: copying a
        photo from a Mac to a network share or a USB stick writes a ``._IMG_0001.jpg`` beside
        it (AppleDouble metadata, not an image), which would otherwise use up the retries."""
        return sorted((p for p in self.folder.iterdir()
                       if not p.name.startswith(".") and p.is_file()
                       and p.suffix.lower() in _WATCHED),
                      key=lambda p: (p.stat().st_mtime, p.name))

    @staticmethod
    def _identity(p: Path) -> tuple[int, int]:
        st = p.stat()
        return st.st_size, st.st_mtime_ns

    def _new(self) -> list[Path]:
        """Images not seen yet, and unreadable ones written anew since."""
        out = []
        for p in self._images():
            if p.name in self._seen:
                was = self._unreadable.get(p.name)
                if was is None or was == self._identity(p):
                    continue
                self._seen.discard(p.name)
                del self._unreadable[p.name]
            out.append(p)
        return out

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
            new = self._new()
            if new:
                as_found = {p.name: self._identity(p) for p in new}
                n_bad = len(unreadable.paths)
                if self.matcher is not None:
                    picked = self.matcher.pick(request, new, self._stable, self._seen,
                                               self.announce, unreadable)
                else:
                    picked = self._first(request, new[0], unreadable)
                for bad in unreadable.paths[n_bad:]:
                    self._unreadable[bad.name] = as_found[bad.name]
                if len(unreadable.paths) > n_bad:
                    waiting_since = self.clock()
                if picked is not None:
                    path, image, notes = picked
                    elapsed = self.clock() - t0
                    floor = self.capture.duration_per_stroke_s * self.n_strokes(request.char)
                    return CapturedWriting(image, None, float(max(floor, elapsed)),
                                           {"image_file": str(path), "waited_s": round(elapsed, 3),
                                            **notes})
            if self.clock() - waiting_since > self.capture.folder_timeout_s:
                raise TBError(f"no new image in {self.folder} within "
                              f"{self.capture.folder_timeout_s:g} s for writing {request.key} "
                              "([capture] folder_timeout_s)")
            self.sleep(self.capture.folder_poll_s)

    def _first(self, request: WritingRequest, path: Path, unreadable: _Unreadable):
        """Without labels: (path, image, no notes) of the oldest new image once complete, or
        None to keep waiting; an unreadable one is set aside and counted."""
        if not self._stable(path):
            return None
        self._seen.add(path.name)
        try:
            return path, read_image(path), {}
        except DataError as e:
            unreadable.add(path, e)
            self.announce(f"{e} — put the image of {request.key} into {self.folder} again")
            return None

    def snapshot(self) -> dict[str, Any]:
        return {"seen": sorted(self._seen),
                "unreadable": {n: list(v) for n, v in sorted(self._unreadable.items())}}

    def restore(self, snapshot: dict[str, Any]) -> None:
        self._seen |= set(snapshot.get("seen", []))
        for name, ident in dict(snapshot.get("unreadable") or {}).items():
            if isinstance(ident, list | tuple) and len(ident) == 2:
                self._unreadable[str(name)] = (int(ident[0]), int(ident[1]))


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


# ------------------------------------------------------------------------- sheet labels

@dataclass
class LabelMatcher:
    """Matches images to writings by the practice sheet's label (``characters.sheet``).

    Of the new, complete images the one whose label names the writing asked for is taken (a
    retry, ``…/retry1``, is written on a copy of the same sheet). An image labelled for another
    writing of this participant is left for its own request; an image of another participant's
    sheet is refused (announced and set aside). Images without a readable label are taken in
    arrival order, and the notes say so. Labels are read once per file.
    """

    participant: str
    box_mm: float
    read_labels: Callable[[Any], list] | None = None
    _cache: dict | None = None

    def labels_of(self, path: Path, image) -> list:
        if self._cache is None:
            self._cache = {}
        key = (path.name, path.stat().st_mtime_ns)
        if key not in self._cache:
            reader = self.read_labels
            if reader is None:
                from teachingbot_cli.characters.photo import read_labels as reader
            self._cache[key] = reader(image, self.box_mm)
        return self._cache[key]

    def verdict(self, request: WritingRequest, path: Path, image) -> tuple[str, Any]:
        """What the image's label says for ``request``: ("label", notes) when it names this
        writing, ("unlabelled", notes) when no label reads, else ("other participant", why)
        or ("other writing", why)."""
        from teachingbot_cli.characters.sheet import base_key

        labels = self.labels_of(path, image)
        mine = [lab for lab in labels if lab.participant == self.participant]
        if labels and not mine:
            return "other participant", (
                f"{path.name}: refused: the sheet of participant {labels[0].participant} "
                f"({labels[0].key}), not of {self.participant}")
        hit = [lab for lab in mine if lab.base_key == base_key(request.key)]
        if hit:
            return "label", {"label": hit[0].encode(), "matched_by": "label"}
        if mine:
            return "other writing", f"{path.name} shows writing {mine[0].key}, not {request.key}"
        return "unlabelled", {"label": None, "matched_by": "no sheet label"}

    def pick(self, request: WritingRequest, paths: list[Path], stable: Callable[[Path], bool],
             seen: set[str], announce: Callable[[str], None],
             unreadable: _Unreadable | None = None):
        """(path, image, notes) of the image for ``request``, or None to keep waiting. An
        unreadable image is set aside and counted in ``unreadable`` (``[capture]
        max_retries``)."""
        from teachingbot_cli.errors import DataError

        unlabelled = None
        for p in paths:
            if not stable(p):
                continue
            try:
                image = read_image(p)
            except DataError as e:
                seen.add(p.name)
                if unreadable is not None:
                    unreadable.add(p, e)
                announce(f"{e} — put the image of {request.key} in again")
                continue
            verdict, said = self.verdict(request, p, image)
            if verdict == "other participant":
                seen.add(p.name)
                announce(said)
                continue
            if verdict == "label":
                seen.add(p.name)
                return p, image, said
            if verdict == "other writing":
                announce(f"{said}: kept for its own turn")
                continue
            if unlabelled is None:
                unlabelled = (p, image)
        if unlabelled is not None:
            p, image = unlabelled
            seen.add(p.name)
            return p, image, {"label": None, "matched_by": "arrival order (no sheet label)"}
        return None


# ------------------------------------------------------------------------------ camera

class CameraSource:
    """Pictures from a camera (OpenCV ``VideoCapture``), taken when the operator confirms.

    For each writing the operator is asked to show the finished sheet to the camera and
    confirm. The frame (after ``camera_warmup_frames`` dropped ones) is kept when the sheet's
    markers or its edges are in view, it is sharp enough (``camera_min_sharpness``) and,
    with ``match_labels``, its label names this participant's writing; otherwise the
    operator is told why and asked again, up to ``camera_attempts`` pictures. The writing is
    timed from the request to the confirmation (per-stroke floor as for the watched folder).
    ``video`` builds the capture object (``cv2.VideoCapture`` by default; tests pass a fake).
    """

    def __init__(self, device: int, capture: CaptureConfig, n_strokes: Callable[[str], int],
                 confirm: Callable[[str], bool], box_mm: float, participant: str,
                 video: Callable[[int], Any] | None = None,
                 clock: Callable[[], float] = time.monotonic,
                 announce: Callable[[str], None] | None = None):
        self.device = int(device)
        self.capture = capture
        self.n_strokes = n_strokes
        self.confirm = confirm
        self.box_mm = float(box_mm)
        self.participant = participant
        self.clock = clock
        self.announce = announce or (lambda _msg: None)
        self._video = video
        self._cap = None

    def _camera(self):
        if self._cap is None:
            make = self._video
            if make is None:
                import cv2

                make = cv2.VideoCapture
            cap = make(self.device)
            if not cap.isOpened():
                raise TBError(f"camera {self.device} cannot be opened: check that it is "
                              "connected and not in use, or choose another camera:N")
            self._cap = cap
        return self._cap

    def close(self) -> None:
        if self._cap is not None:
            self._cap.release()
            self._cap = None

    def _frame(self):
        cap = self._camera()
        frame = None
        for _ in range(self.capture.camera_warmup_frames + 1):
            ok, img = cap.read()
            if ok and img is not None:
                frame = img
        return frame

    def write(self, request: WritingRequest) -> CapturedWriting:
        from teachingbot_cli.characters.photo import check_view
        from teachingbot_cli.characters.sheet import base_key

        t0 = self.clock()
        elapsed = None
        last = ""
        prompt = (f"writing {request.key}: when it is finished, hold the whole sheet in front "
                  f"of camera {self.device} and confirm")
        for attempt in range(1, self.capture.camera_attempts + 1):
            if not self.confirm(prompt if attempt == 1 else f"{last} — confirm to retake"):
                raise TBError(f"the picture of writing {request.key} was not taken (the "
                              "operator cancelled)")
            if elapsed is None:
                elapsed = self.clock() - t0
            frame = self._frame()
            if frame is None:
                last = f"camera {self.device} gave no picture"
                self.announce(last)
                continue
            view = check_view(frame, self.box_mm, self.capture.camera_min_sharpness)
            if not view.ok:
                last = view.reason
                self.announce(f"retake: {last}")
                continue
            label = None
            if self.capture.match_labels and view.labels:
                mine = [lab for lab in view.labels if lab.participant == self.participant
                        and lab.base_key == base_key(request.key)]
                if not mine:
                    shown = view.labels[0]
                    last = (f"the camera shows the sheet of {shown.participant} {shown.key}, "
                            f"not {self.participant} {request.key}: show the right sheet")
                    self.announce(f"retake: {last}")
                    continue
                label = mine[0].encode()
            floor = self.capture.duration_per_stroke_s * self.n_strokes(request.char)
            return CapturedWriting(frame, None, float(max(floor, elapsed)),
                                   {"camera": self.device, "attempts": attempt,
                                    "sharpness": round(view.sharpness, 3), "label": label})
        raise TBError(f"camera {self.device}: no usable picture of writing {request.key} after "
                      f"{self.capture.camera_attempts} tries ({last})")

    def snapshot(self) -> dict[str, Any]:
        return {}

    def restore(self, snapshot: dict[str, Any]) -> None:
        pass


def console_confirm(message: str) -> bool:
    """Ask on the terminal: Enter takes the picture, ``c`` cancels."""
    from rich.console import Console
    from rich.prompt import Prompt

    ans = Prompt.ask(f"{message} — [Enter] take the picture, [c]ancel", choices=["", "c"],
                     default="", show_choices=False, console=Console(stderr=True))
    return ans == ""
