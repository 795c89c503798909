"""The protocol's ``[metrics]`` table: how M1 and M2 are computed (:mod:`.metrics`).

Kept apart from the metrics themselves, like every package's ``config`` module, so that loading
a protocol does not import the DTW library.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from teachingbot_cli.config import Section

Centre = Literal["mean", "bbox"]
StrokeWeight = Literal["length", "points", "equal"]


class MetricsConfig(Section):
    """How M1 and M2 are computed (protocol table ``[metrics]``; the paper leaves both open)."""

    centre: Centre = Field(description="M1: centre of a character — mean of its waypoints "
                                       "or centre of its bounding box")
    stroke_weight: StrokeWeight = Field(description="M2: weight of each stroke — reference arc "
                                                    "length, waypoint count, or equal")
