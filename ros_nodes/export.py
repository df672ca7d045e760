"""Export decoded Imu series to CSV (always) or Parquet (only when pyarrow is importable)."""

from __future__ import annotations

import csv
from collections.abc import Mapping
from pathlib import Path

from ros_nodes.errors import AnalysisError
from ros_nodes.reader import ImuSeries

COLUMNS = ("stamp_ns", "log_time_ns", "ax_m_s2", "ay_m_s2", "az_m_s2")


def _file_name(topic: str, suffix: str) -> str:
    return topic.strip("/").replace("/", "__") + suffix


def export_csv(series: Mapping[str, ImuSeries], out_dir: Path) -> list[Path]:
    """One CSV per topic in ``out_dir`` (values as recorded, gravity included)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for topic, s in series.items():
        path = out_dir / _file_name(topic, ".csv")
        with path.open("w", newline="") as f:
            w = csv.writer(f)
            w.writerow(COLUMNS)
            for i in range(len(s.stamp_ns)):
                w.writerow((int(s.stamp_ns[i]), int(s.log_time_ns[i]),
                            *(repr(float(v)) for v in s.acc[i])))
        paths.append(path)
    return paths


def export_parquet(series: Mapping[str, ImuSeries], out_dir: Path) -> list[Path]:
    """One Parquet file per topic; needs pyarrow.

    Raises:
        AnalysisError: pyarrow is not installed.
    """
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        msg = "parquet export needs pyarrow, not installed (pip install pyarrow); use --csv"
        raise AnalysisError(msg) from None
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for topic, s in series.items():
        table = pa.table({
            "stamp_ns": s.stamp_ns, "log_time_ns": s.log_time_ns,
            "ax_m_s2": s.acc[:, 0], "ay_m_s2": s.acc[:, 1], "az_m_s2": s.acc[:, 2],
        })
        path = out_dir / _file_name(topic, ".parquet")
        pq.write_table(table, path)
        paths.append(path)
    return paths
