"""Every column of every exported table: name, type, unit and meaning, in one place.

``tb export`` writes these as ``columns.json`` and ``README.md`` beside the tables, and
``docs/analysis.md`` lists them (a test checks that the two agree).
"""

from __future__ import annotations

from dataclasses import dataclass

from teachingbot_cli.record.schemas import SAMPLE_FIELDS


@dataclass(frozen=True)
class Column:
    name: str
    type: str  #: string, int, float, bool
    unit: str
    description: str

    def to_json(self) -> dict[str, str]:
        return {"name": self.name, "type": self.type, "unit": self.unit,
                "description": self.description}


C = Column
_ID = [
    C("participant", "string", "", "participant id (pseudonymous)"),
    C("level", "int", "", "prior experience: 0 none, 1 basic, 2 proficient"),
    C("kind", "string", "", "simulated or human"),
    C("char", "string", "", "the character"),
    C("strokes", "int", "", "its number of strokes (of the recorded reference)"),
    C("method", "string", "", "teaching method of the character (FC, RGW, TeachingBot, …)"),
]

WRITINGS = [
    *_ID,
    C("phase", "string", "", "pretest, teaching or evaluation"),
    C("trial", "int", "", "trial 1..L (pre-test, evaluation) or iteration 1..M (teaching)"),
    C("attempt", "int", "", "0 for the first attempt of a trial, k for …/retry<k>"),
    C("iteration", "int", "", "teaching iteration m (teaching writings), else empty"),
    C("key", "string", "", "the writing's key in its session, e.g. 木/pretest/2/retry1"),
    C("guided", "bool", "", "the robot guided the writing"),
    C("status", "string", "", "completed, stopped, skipped, aborted or failed"),
    C("stop_reason", "string", "", "why a guided writing stopped (safety rule, operator)"),
    C("usable", "bool", "", "every stroke was found (unguided) / the pen path was recorded "
                            "(guided)"),
    C("counted", "string", "", "D_pre or D_eval: the trial's attempt that counts for D; force: a "
                               "guided writing in the force; empty: not counted"),
    C("duration_s", "float", "s", "length of the writing's recording (its /writing message's "
                                  "end − start time)"),
    C("m1", "float", "mm|px", "M1 of this writing (the analysis unit); empty if not measurable"),
    C("m2", "float", "mm|px", "M2 of this writing; empty if not measurable"),
    C("force_n", "float", "N", "mean |F̂_h| per waypoint (guided writings with complete "
                               "samples)"),
    C("force_true_n", "float", "N", "the same from the true hand force (simulation only)"),
    C("ticks", "int", "", "control samples read back (guided writings)"),
    C("session", "string", "", "session folder, relative to the given folder"),
    C("file", "string", "", "the writing's MCAP file inside its session folder"),
    C("problems", "string", "", "what could not be read from the file, if anything"),
]

WAYPOINTS = [
    C("participant", "string", "", "participant id"),
    C("key", "string", "", "the writing's key (join with writings.key)"),
    C("phase", "string", "", "the writing's phase: pretest, teaching or evaluation"),
    C("kind", "string", "", "reference, written, training, viapoints, style or posterior "
                            "(topics /waypoints/reference, /waypoints/written, /plan/*)"),
    C("stroke", "int", "", "stroke index, 0-based, in stroke order"),
    C("index", "int", "", "point index within the stroke, 0-based"),
    C("t", "float", "", "phase of the point along its stroke, 0..1"),
    C("grid_index", "int", "", "index on the stroke's waypoint grid (via-points: the waypoint "
                               "they sit on)"),
    C("x_m", "float", "m", "x, workspace frame (to the writer's right)"),
    C("y_m", "float", "m", "y, workspace frame (away from the writer, up the page)"),
    C("var_x", "float", "m²", "variance of x (style and posterior sets)"),
    C("var_y", "float", "m²", "variance of y"),
    C("status", "string", "", "how the stroke was obtained (found, doubtful, missing, ok, …)"),
]

_AXES = {3: ("x", "y", "z")}


def sample_columns() -> list[Column]:
    """One column per component of every control-sample field (x → x_x, x_y, x_z; τ → tau_1..7)."""
    cols = [C("participant", "string", "", "participant id"),
            C("key", "string", "", "the guided writing's key (join with writings.key)"),
            C("tick", "int", "", "control tick, 0-based"),
            C("log_time_ns", "int", "ns", "MCAP log time (Unix ns; simulated sessions count "
                                          "from 2000-01-01)")]
    kinds = {"double": "float", "int": "int", "bool": "bool"}
    for f in SAMPLE_FIELDS:
        if f.size == 1:
            cols.append(C(f.name, kinds[f.kind], f.unit, f.description))
            continue
        names = _AXES.get(f.size) or tuple(str(i + 1) for i in range(f.size))
        for a in names:
            what = f"axis {a}" if f.size == 3 else f"joint {a}"
            cols.append(C(f"{f.name}_{a}", kinds[f.kind], f.unit, f"{f.description}, {what}"))
    return cols


METRICS = [
    *_ID,
    C("status", "string", "", "ok, excluded (by the session) or incomplete (fewer than L "
                              "trials count)"),
    C("metric", "string", "", "m1, m2 or force"),
    C("unit", "string", "", "unit of d_pre and d_eval (mm or px), or N for force"),
    C("n_pre", "int", "", "pre-test trials that count for D_pre"),
    C("n_eval", "int", "", "evaluation trials that count for D_eval"),
    C("d_pre", "float", "mm|px", "D_pre: mean metric over the counted pre-test trials"),
    C("d_eval", "float", "mm|px", "D_eval: mean metric over the counted evaluation trials"),
    C("improvement_pct", "float", "%", "(D_pre − D_eval) / D_pre × 100"),
    C("n_guided", "int", "", "force: guided writings counted (completed, complete samples)"),
    C("value", "float", "% | N", "the headline number: improvement_pct for m1/m2, mean force "
                                 "per waypoint (N) for force"),
]

TABLES = {"writings": WRITINGS, "waypoints": WAYPOINTS, "samples": sample_columns(),
          "metrics": METRICS}

TABLE_DESCRIPTIONS = {
    "writings": "one row per recorded writing",
    "waypoints": "one row per waypoint of every waypoint set of every writing",
    "samples": "one row per 1 kHz control tick of every guided writing",
    "metrics": "one row per participant × character × metric",
}


def markdown(tables: list[str] | None = None) -> str:
    """The column tables as Markdown (one section per table)."""
    out = []
    for name in tables or list(TABLES):
        out.append(f"### `{name}` — {TABLE_DESCRIPTIONS[name]}\n")
        out.append("| column | type | unit | meaning |")
        out.append("|---|---|---|---|")
        for c in TABLES[name]:
            out.append(f"| `{c.name}` | {c.type} | {c.unit} | {c.description} |")
        out.append("")
    return "\n".join(out)
