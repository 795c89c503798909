"""What the live view adds to the 3D panel: the workspace and the pen tip, as foxglove.SceneUpdate.

The recorded files already draw every waypoint set in metres on ``/scene/waypoints`` (reference,
training waypoints, via-points …, see ``record.writer``); the live view streams those as they
are written and adds, in the same frame ``workspace``:

- ``/scene/workspace`` — the workspace rectangle and the character box, from the page the
  writing records in its description;
- ``/scene/pen`` — the pen tip (a sphere, dark while it touches the paper) and the path it took,
  one line-strip entity per published batch (``ink/<n>``), so an update costs what is new.

Entities carry every field of Foxglove's ``foxglove.SceneEntity`` (empty lists where unused),
and the messages are checked against ``record.schemas`` in the tests.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from teachingbot_cli.record import schemas

PEN = "/scene/pen"
WORKSPACE = "/scene/workspace"
FRAME = "workspace"

_IDENTITY_Q = {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}
_ORIGIN = {"position": {"x": 0.0, "y": 0.0, "z": 0.0}, "orientation": _IDENTITY_Q}
_PEN_DOWN = {"r": 0.05, "g": 0.05, "b": 0.15, "a": 1.0}
_PEN_UP = {"r": 0.55, "g": 0.55, "b": 0.6, "a": 0.6}
_TIP_DOWN = {"r": 0.85, "g": 0.1, "b": 0.1, "a": 1.0}
_TIP_UP = {"r": 0.95, "g": 0.6, "b": 0.1, "a": 1.0}
_WORKSPACE = {"r": 0.4, "g": 0.4, "b": 0.4, "a": 1.0}
_CHAR_BOX = {"r": 0.3, "g": 0.6, "b": 0.9, "a": 0.8}
TIP_DIAMETER_M = 0.006
INK_EVERY = 5  #: of the published samples, every 5th draws the path (10 per second at 50 Hz)


def stamp(ns: int) -> dict[str, int]:
    """A ``{sec, nsec}`` time of Unix nanoseconds."""
    return {"sec": int(ns) // 1_000_000_000, "nsec": int(ns) % 1_000_000_000}


def entity(entity_id: str, ns: int, *, lines: Sequence[dict] = (), spheres: Sequence[dict] = (),
           metadata: Mapping[str, str] | None = None) -> dict[str, Any]:
    """A ``foxglove.SceneEntity`` in the workspace frame that stays until replaced or deleted."""
    return {
        "timestamp": stamp(ns), "frame_id": FRAME, "id": entity_id,
        "lifetime": {"sec": 0, "nsec": 0}, "frame_locked": False,
        "metadata": [{"key": k, "value": v} for k, v in (metadata or {}).items()],
        **{kind: [] for kind in schemas.SCENE_PRIMITIVES},
        "spheres": list(spheres), "lines": list(lines),
    }


def line(points: np.ndarray, color: dict[str, float], *, loop: bool = False,
         colors: Sequence[dict[str, float]] = (), thickness: float = 2.0) -> dict[str, Any]:
    """A ``foxglove.LinePrimitive`` through ``points`` ((n, 2) or (n, 3) metres)."""
    p = np.asarray(points, dtype=float)
    z = p[:, 2] if p.shape[1] > 2 else np.zeros(len(p))
    return {
        "type": schemas.LINE_LOOP if loop else schemas.LINE_STRIP, "pose": _ORIGIN,
        "thickness": thickness, "scale_invariant": True,
        "points": [{"x": x, "y": y, "z": zz} for x, y, zz in zip(p[:, 0].tolist(),
                                                                  p[:, 1].tolist(), z.tolist(),
                                                                  strict=True)],
        "color": color, "colors": list(colors), "indices": [],
    }


def update(entities: Sequence[dict] = (), *, delete_all_at: int | None = None) -> dict[str, Any]:
    """A ``foxglove.SceneUpdate``; ``delete_all_at`` first removes every entity of the topic."""
    deletions = [] if delete_all_at is None else [
        {"timestamp": stamp(delete_all_at), "type": 1, "id": ""}]
    return {"deletions": deletions, "entities": list(entities)}


def workspace(page: Mapping[str, Any], ns: int) -> dict[str, Any]:
    """The workspace rectangle and the character box (a writing's ``page``: ``workspace_m``,
    ``char_box_m``, ``centre_m``)."""
    w, h = (float(v) for v in page["workspace_m"])
    box, (cx, cy) = float(page["char_box_m"]), (float(v) for v in page["centre_m"])
    rect = np.array([[-w / 2, -h / 2], [w / 2, -h / 2], [w / 2, h / 2], [-w / 2, h / 2]])
    square = np.array([[cx - box / 2, cy - box / 2], [cx + box / 2, cy - box / 2],
                       [cx + box / 2, cy + box / 2], [cx - box / 2, cy + box / 2]])
    return update([
        entity("workspace", ns, lines=[line(rect, _WORKSPACE, loop=True)],
               metadata={"size_m": f"{w:g} x {h:g}"}),
        entity("character_box", ns, lines=[line(square, _CHAR_BOX, loop=True, thickness=1.0)],
               metadata={"side_m": f"{box:g}"}),
    ])


def pen(x: np.ndarray, contact: np.ndarray | None, ns: int, batch: int,
        previous: np.ndarray | None) -> dict[str, Any]:
    """The pen tip at the last of ``x`` ((n, 3) metres, n ≥ 1) and the path through ``x``
    (continuing from ``previous``, the last point of the batch before) as entity
    ``ink/<batch>``: every ``INK_EVERY``-th point and the last, in line strips dark where the
    pen touches the paper (``contact``; unknown: all dark) and light where it does not."""
    n = len(x)
    keep = list(range(0, n, INK_EVERY))
    if keep[-1] != n - 1:
        keep.append(n - 1)
    pts = np.asarray(x, dtype=float)[keep]
    down = np.ones(len(keep), bool) if contact is None else np.asarray(contact, bool)[keep]
    if previous is not None:
        pts = np.concatenate([np.asarray(previous, dtype=float)[None, :3], pts])
        down = np.concatenate([down[:1], down])
    pts = np.round(pts, 5)  # 10 µm: far below what a screen shows, and shorter text
    tip = pts[-1]
    sphere = {"pose": {"position": {"x": float(tip[0]), "y": float(tip[1]), "z": float(tip[2])},
                       "orientation": _IDENTITY_Q},
              "size": {"x": TIP_DIAMETER_M, "y": TIP_DIAMETER_M, "z": TIP_DIAMETER_M},
              "color": _TIP_DOWN if down[-1] else _TIP_UP}
    entities = [entity("pen", ns, spheres=[sphere])]
    if len(pts) > 1:
        # one strip per run of equal contact, each sharing its first point with the run before
        cuts = np.flatnonzero(np.diff(down.astype(np.int8))) + 1
        starts, ends = np.r_[0, cuts - 1], np.r_[cuts, len(pts)]
        strips = [line(pts[a:b], _PEN_DOWN if down[b - 1] else _PEN_UP, thickness=3.0)
                  for a, b in zip(starts.tolist(), ends.tolist(), strict=True) if b - a > 1]
        entities.append(entity(f"ink/{batch}", ns, lines=strips))
    return update(entities)
