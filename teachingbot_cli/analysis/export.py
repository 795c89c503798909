"""``tb export``: a study's recordings as tidy tables (CSV or Parquet) with their columns
documented beside them (``columns.json``, ``README.md``; see :mod:`.columns`).

Tables: ``writings`` (one row per recorded writing, with what the analysis made of it),
``waypoints`` (one row per point of every waypoint set), ``samples`` (one row per 1 kHz tick
of every guided writing) and ``metrics`` (participant × character × metric). The waypoints
and samples are streamed session by session, writing by writing — a paper-protocol study has
millions of ticks — so memory stays bounded; the tables are read from the recorded files with
the same reader as ``tb analyze``, and the writings and metrics tables are the analysis's own.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from teachingbot_cli import __version__
from teachingbot_cli.analysis import columns as cols
from teachingbot_cli.analysis.records import (
    WritingRecord,
    find_sessions,
    load_session,
    unlisted_folders,
)
from teachingbot_cli.errors import DataError, TBError, naming_path

FORMATS = ("csv", "parquet")
TABLES = ("writings", "waypoints", "samples", "metrics")
ROW_GROUP = 250_000  #: samples per Parquet row group (and per CSV append)


class _Sink:
    """Append DataFrames to one CSV or Parquet file with the table's declared columns."""

    def __init__(self, path: Path, fmt: str, table: list[cols.Column]):
        self.path, self.fmt, self.table = path, fmt, table
        self.names = [c.name for c in table]
        self.rows = 0
        self._writer = None
        self._buffer: list[Any] = []
        self._buffered = 0
        path.unlink(missing_ok=True)

    def _typed(self, df):
        import pandas as pd

        df = df.reindex(columns=self.names)
        for c in self.table:
            s = df[c.name]
            if c.type == "float":
                df[c.name] = pd.to_numeric(s, errors="coerce").astype("float64")
            elif c.type == "int":
                df[c.name] = pd.to_numeric(s, errors="coerce").astype("Int64")
            elif c.type == "bool":
                df[c.name] = s.astype("boolean")
            else:  # an empty text cell is a missing value, in CSV and Parquet alike
                df[c.name] = s.astype("string").replace("", pd.NA)
        return df

    def write(self, df) -> None:
        if len(df) == 0:
            return
        self._buffer.append(df)
        self._buffered += len(df)
        if self._buffered >= ROW_GROUP:
            self.flush()

    def flush(self) -> None:
        with naming_path(self.path):
            self._flush()

    def _flush(self) -> None:
        import pandas as pd

        if not self._buffer:
            return
        df = self._typed(pd.concat(self._buffer, ignore_index=True))
        self._buffer, self._buffered = [], 0
        if self.fmt == "csv":
            df.to_csv(self.path, mode="a", header=self.rows == 0, index=False)
        else:
            import pyarrow as pa
            import pyarrow.parquet as pq

            table = pa.Table.from_pandas(df, schema=self.schema(), preserve_index=False)
            if self._writer is None:
                self._writer = pq.ParquetWriter(self.path, table.schema, compression="zstd")
            self._writer.write_table(table)
        self.rows += len(df)

    def schema(self):
        import pyarrow as pa

        types = {"string": pa.string(), "int": pa.int64(), "float": pa.float64(),
                 "bool": pa.bool_()}
        return pa.schema([(c.name, types[c.type]) for c in self.table])

    def close(self) -> None:
        with naming_path(self.path):
            self._close()

    def _close(self) -> None:
        self._flush()
        if self.rows == 0:  # an empty table still has its header / schema
            import pandas as pd

            empty = self._typed(pd.DataFrame(columns=self.names))
            if self.fmt == "csv":
                empty.to_csv(self.path, index=False)
            else:
                import pyarrow as pa
                import pyarrow.parquet as pq

                pq.write_table(pa.Table.from_pandas(empty, schema=self.schema(),
                                                    preserve_index=False), self.path)
        if self._writer is not None:
            self._writer.close()


# ---------------------------------------------------------------------------------------------
# Rows


def waypoint_rows(pid: str, w: WritingRecord) -> dict[str, Any]:
    """Columns of the ``waypoints`` table for every waypoint set of one writing."""
    parts: dict[str, list] = {c.name: [] for c in cols.WAYPOINTS}
    ref = w.waypoints.get("reference")
    for kind, ws in w.waypoints.items():
        for k, pts in enumerate(ws.strokes):
            n = len(pts)
            if n == 0:
                continue
            idx = np.arange(n)
            ph = ws.phases[k]
            grid_n = len(ref.strokes[k]) if ref is not None and k < len(ref.strokes) else n
            if ph is not None and len(ph) == n:
                if np.nanmax(ph) > 1.0:  # phases recorded as indices on the stroke's grid
                    grid = np.rint(ph).astype(int)
                    t = ph / max(grid_n - 1, 1)
                else:
                    t = ph
                    grid = np.rint(ph * max(grid_n - 1, 1)).astype(int)
            else:
                t = idx / max(n - 1, 1)
                grid = idx
            var = ws.variances[k]
            has_var = var is not None and var.shape == (n, 2)
            parts["participant"] += [pid] * n
            parts["key"] += [w.key] * n
            parts["phase"] += [w.phase] * n
            parts["kind"] += [kind] * n
            parts["stroke"] += [k] * n
            parts["index"] += idx.tolist()
            parts["t"] += np.asarray(t, float).tolist()
            parts["grid_index"] += np.asarray(grid).tolist()
            parts["x_m"] += pts[:, 0].tolist()
            parts["y_m"] += pts[:, 1].tolist()
            parts["var_x"] += (var[:, 0].tolist() if has_var else [np.nan] * n)
            parts["var_y"] += (var[:, 1].tolist() if has_var else [np.nan] * n)
            parts["status"] += [ws.statuses[k]] * n
    return parts


def sample_frame(pid: str, key: str, samples: dict[str, np.ndarray]):
    """The ``samples`` rows of one guided writing (absent fields are empty)."""
    import pandas as pd

    n = len(samples.get("t", []))
    data: dict[str, Any] = {"participant": [pid] * n, "key": [key] * n,
                            "tick": np.arange(n), "log_time_ns": samples.get("log_time")}
    from teachingbot_cli.record.schemas import SAMPLE_FIELDS

    for f in SAMPLE_FIELDS:
        a = samples.get(f.name)
        if f.size == 1:
            data[f.name] = a if a is not None else None
            continue
        names = ("x", "y", "z") if f.size == 3 else tuple(str(i + 1) for i in range(f.size))
        for j, s in enumerate(names):
            data[f"{f.name}_{s}"] = a[:, j] if a is not None and a.ndim == 2 else None
    return pd.DataFrame({k: (v if v is not None else [None] * n) for k, v in data.items()})


def metric_rows(results) -> list[dict[str, Any]]:
    """The ``metrics`` table: one row per participant × character × metric."""
    rows = []
    for c in results.cells.to_dict(orient="records"):
        base = {k: c[k] for k in ("participant", "level", "kind", "char", "strokes", "method",
                                  "status")}
        for m in ("m1", "m2"):
            rows.append({**base, "metric": m, "unit": results.unit, "n_pre": c["n_pre"],
                         "n_eval": c["n_eval"], "d_pre": c[f"d_pre_{m}"],
                         "d_eval": c[f"d_eval_{m}"], "improvement_pct": c[f"improvement_{m}"],
                         "value": c[f"improvement_{m}"]})
        if c["n_guided"]:
            rows.append({**base, "metric": "force", "unit": "N",
                         "n_guided": c["n_guided_counted"], "value": c["force_n"]})
    return rows


# ---------------------------------------------------------------------------------------------
# Export


def export(runs: list[str | Path], out: str | Path, *, format: str = "csv",
           tables: list[str] | tuple[str, ...] = TABLES, allow_mixed: bool = False,
           unit: str = "mm") -> dict[str, dict[str, Any]]:
    """Write the tables of the study under ``runs`` to ``out``; returns {table: {file, rows}}."""
    import pandas as pd

    from teachingbot_cli.analysis.study import Study, check_protocols

    if format not in FORMATS:
        raise TBError(f"--format {format}: use csv or parquet")
    unknown = [t for t in tables if t not in TABLES]
    if unknown or not tables:
        raise TBError(f"--tables {','.join(tables)}: choose from {', '.join(TABLES)}")
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise DataError(f"{out} is a file: give a folder for the tables")
    folders = find_sessions(list(runs))
    flags = check_protocols(folders, allow_mixed) + unlisted_folders(list(runs))
    out.mkdir(parents=True, exist_ok=True)
    ext = "csv" if format == "csv" else "parquet"
    sinks = {t: _Sink(out / f"{t}.{ext}", format, cols.TABLES[t]) for t in tables
             if t in ("waypoints", "samples")}

    def on_samples(rec: WritingRecord, samples: dict[str, np.ndarray]) -> None:
        if "samples" in sinks:
            sinks["samples"].write(sample_frame(rec.participant, rec.key, samples))

    if not sinks:  # nothing to stream: read the sessions in parallel, as tb analyze does
        from teachingbot_cli.analysis.study import load_study

        study = load_study(folders, allow_mixed=allow_mixed, unit=unit)
        study.roots = [Path(r) for r in runs]
        return _tables(study, out, format, tables, unit, {})
    sessions = []
    try:
        for f in folders:
            s = load_session(f, on_samples=on_samples if "samples" in sinks else None)
            if "waypoints" in sinks:
                for w in s.writings:
                    sinks["waypoints"].write(pd.DataFrame(waypoint_rows(s.participant, w)))
            sessions.append(s)
    finally:
        for sink in sinks.values():
            sink.close()
    sessions.sort(key=lambda s: s.participant)
    written = {t: {"file": sink.path.name, "rows": sink.rows} for t, sink in sinks.items()}
    return _tables(Study(sessions, flags, [Path(r) for r in runs]), out, format, tables, unit,
                   written)


def _tables(study, out: Path, format: str, tables, unit: str,
            written: dict[str, dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """The analysis's own tables (writings, metrics), and the description files."""
    import pandas as pd

    from teachingbot_cli.analysis.results import analyse

    ext = "csv" if format == "csv" else "parquet"
    results = analyse(study, unit=unit)
    for t, frame in (("writings", results.writings),
                     ("metrics", pd.DataFrame(metric_rows(results)))):
        if t in tables:
            sink = _Sink(out / f"{t}.{ext}", format, cols.TABLES[t])
            sink.write(frame)
            sink.close()
            written[t] = {"file": sink.path.name, "rows": sink.rows}
    written = {t: written[t] for t in TABLES if t in written}
    _describe(out, results, written, format)
    return written


def _describe(out: Path, results, written: dict[str, dict[str, Any]], fmt: str) -> None:
    proto = results.protocol_summary()
    meta = {
        "format": "teachingbot-export/1", "software": {"teachingbot": __version__},
        "label": results.label, "protocol": {"name": proto["name"], "digest": proto["digest"],
                                             "digests": proto["digests"]},
        "distance_unit": results.unit, "file_format": fmt,
        "tables": {t: {**info, "description": cols.TABLE_DESCRIPTIONS[t],
                       "columns": [c.to_json() for c in cols.TABLES[t]]}
                   for t, info in written.items()},
        "flags": [f.to_json() for f in results.flags],
    }
    with naming_path(out / "columns.json"):
        (out / "columns.json").write_text(json.dumps(meta, ensure_ascii=False, indent=1) + "\n",
                                          encoding="utf-8")
    lines = [
        f"# TeachingBot study export: {proto['name']}",
        "",
        f"{results.label}. Protocol digest {proto['digest'] or 'mixed'}; "
        f"{len(results.study.sessions)} participant(s). Files are {fmt.upper()} "
        "(UTF-8; empty cells are missing values). Column `unit` entries `mm|px` are in the "
        f"analysis unit, here **{results.unit}**; waypoints and samples are in SI units "
        "(workspace frame: x to the writer's right, y away from the writer, z up).",
        "",
        "| table | file | rows |",
        "|---|---|---|",
        *[f"| {t} | `{i['file']}` | {i['rows']} |" for t, i in written.items()],
        "",
        "Join `waypoints` and `samples` to `writings` on (`participant`, `key`).",
        f"{len(results.flags)} flag(s) — things left out or damaged — are listed in "
        "`columns.json` under `flags`.",
        "",
        cols.markdown(list(written)),
    ]
    with naming_path(out / "README.md"):
        (out / "README.md").write_text("\n".join(lines), encoding="utf-8")
