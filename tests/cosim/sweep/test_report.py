"""The sweep report and ``cosim analyze`` on a sweep table, from a table written here."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from cosim.cli import main
from cosim.sweep.report import summarise_table, write_sweep_report
from cosim.sweep.table import sweep_metadata, write_table

# (train, speed km/h, seed, acceleration m/s^2): two seeds per speed
CASES = [
    ("HSLM-A1", 200.0, 1, 2.0), ("HSLM-A1", 200.0, 2, 2.4),
    ("HSLM-A1", 250.0, 1, 5.5), ("HSLM-A1", 250.0, 2, 4.0),
    ("HSLM-A2", 200.0, 1, 1.0), ("HSLM-A2", 200.0, 2, 3.9),
]  # fmt: skip


@pytest.fixture
def table(tmp_path: Path) -> Path:
    rows = []
    for i, (train, kmh, seed, acc) in enumerate(CASES):
        rows.append(
            {
                "point": i, "key": f"k{i}", "status": "ok", "message": "", "wall_time_s": 1.0,
                "vehicle.train": train, "motion.speed": kmh / 3.6, "motion.speed [km/h]": kmh,
                "track.irregularity.seed": seed, "mid.acc_max": acc,
                "mid.acc_max_filtered": math.nan, "mid.dynamic_factor": 1.0 + acc / 10,
                "first_vertical_bending_hz": 4.0,
            }
        )  # fmt: skip
    failed = {"point": 6, "key": "k6", "status": "failed", "message": "boom", "wall_time_s": 0.1}
    rows.append({**failed, "vehicle.train": "HSLM-A2", "motion.speed": 250 / 3.6})
    path = tmp_path / "sweep.parquet"
    write_table(path, rows, sweep_metadata("t", [], ["mid"]))
    return path


def test_envelope_is_the_max_over_seeds_per_train_and_speed(table: Path) -> None:
    s = summarise_table(table)
    assert (s.rows, s.ok, s.failed) == (7, 6, 1)
    assert s.envelope["mid"]["HSLM-A1"] == [[200.0, 2.4], [250.0, 5.5]]
    assert s.envelope["mid"]["HSLM-A2"] == [[200.0, 3.9]]
    assert s.worst[0]["acceleration_m_s2"] == 5.5
    assert s.worst[0]["axes"]["track.irregularity.seed"] == 1


def test_report_has_figures_limits_and_worst_cases(table: Path, tmp_path: Path) -> None:
    report = write_sweep_report(table, tmp_path / "r")
    text = report.read_text()
    assert (tmp_path / "r" / "figures" / "envelope_mid.png").is_file()
    assert (tmp_path / "r" / "figures" / "dynamic_factor_mid.png").is_file()
    assert "track.irregularity.seed axes (band: min to max)" in text
    assert "| mid | 5.500 | exceeds both |" in text  # above 5 m/s^2 (EN 1990 A2.4.4.2.1)
    assert "| mid | 3.900 | exceeds 3.5 |" in text
    assert "point 6: boom" in text


def test_analyze_reads_a_sweep_table(table: Path, capsys: pytest.CaptureFixture) -> None:
    assert main(["analyze", str(table), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["envelope"]["mid"]["HSLM-A1"][1] == [250.0, 5.5]


# HSLM-B (EN 1991-2, E.1(2)): N point forces at the uniform spacing d. A train of forces d
# apart excites the first bending mode (f0) once every i of its periods at v_i = f0 d / i
# (EN 1991-2, 6.4.6.2): with f0 = 15 Hz and d = 3 m, v_i = 45 / i m/s = 162 / i km/h.
F0_B, D_B, N_B = 15.0, 3.0, 10
HSLM_B_KMH = [50.0, 54.0, 81.0, 100.0, 162.0, 170.0]


def _hslm_b_rows(spacing_column: str = "hslm_b_spacing_m") -> list[dict]:
    rows = []
    for i, kmh in enumerate(HSLM_B_KMH):
        rows.append(
            {
                "point": i, "key": f"b{i}", "status": "ok", "message": "", "wall_time_s": 1.0,
                "vehicle.train": "HSLM-B", "motion.speed": kmh / 3.6,
                "motion.speed [km/h]": kmh, "mid.acc_max": 1.0 + kmh / 100,
                "mid.acc_max_filtered": math.nan, "mid.dynamic_factor": 1.1,
                "first_vertical_bending_hz": F0_B, spacing_column: D_B, "hslm_b_forces": N_B,
            }
        )  # fmt: skip
    return rows


@pytest.fixture
def hslm_b_table(tmp_path: Path) -> Path:
    path = tmp_path / "hslm-b.parquet"
    write_table(path, _hslm_b_rows(), sweep_metadata("b", [], ["mid"]))
    return path


@pytest.fixture
def drawn(monkeypatch: pytest.MonkeyPatch) -> list[tuple[str, float]]:
    """The resonance lines the report draws: (annotation, speed km/h), read off matplotlib."""
    from matplotlib.axes import Axes

    lines: list[float] = []
    labels: list[tuple[str, float]] = []
    axvline, annotate = Axes.axvline, Axes.annotate

    def record_line(self: Axes, x: float = 0, *args: object, **kwargs: object) -> object:
        lines.append(float(x))
        return axvline(self, x, *args, **kwargs)

    def record_label(self: Axes, text: str, xy: tuple, *args: object, **kwargs: object) -> object:
        labels.append((text, float(xy[0])))
        return annotate(self, text, xy, *args, **kwargs)

    monkeypatch.setattr(Axes, "axvline", record_line)
    monkeypatch.setattr(Axes, "annotate", record_label)
    yield labels
    assert [x for _, x in labels] == lines  # every dotted line has its label


def test_hslm_b_resonance_speeds_are_f0_d_over_i(
    hslm_b_table: Path, tmp_path: Path, drawn: list[tuple[str, float]]
) -> None:
    text = write_sweep_report(hslm_b_table, tmp_path / "r").read_text()
    expected = {i: F0_B * D_B / i * 3.6 for i in (1, 2, 3)}  # km/h
    assert expected == pytest.approx({1: 162.0, 2: 81.0, 3: 54.0}, rel=1e-12)
    assert sorted(drawn, key=lambda t: -t[1]) == [
        (f"HSLM-B d=3 m i={i}", pytest.approx(v, rel=1e-12)) for i, v in expected.items()
    ]
    assert "- HSLM-B d=3 m: i = 1: 162.0 km/h, i = 2: 81.0 km/h, i = 3: 54.0 km/h" in text
    assert "HSLM-B: v_i = f0 d / i." in text


def test_hslm_b_resonance_outside_the_swept_speeds_is_listed_not_drawn(
    tmp_path: Path, drawn: list[tuple[str, float]]
) -> None:
    rows = [r for r in _hslm_b_rows() if r["motion.speed [km/h]"] <= 100.0]
    path = tmp_path / "t.parquet"
    write_table(path, rows, sweep_metadata("b", [], ["mid"]))
    text = write_sweep_report(path, tmp_path / "r").read_text()
    assert [label for label, _ in drawn] == ["HSLM-B d=3 m i=2", "HSLM-B d=3 m i=3"]
    assert "i = 1: 162.0 km/h (outside), i = 2: 81.0 km/h, i = 3: 54.0 km/h" in text


def test_hslm_b_spacing_from_an_axis(tmp_path: Path, drawn: list[tuple[str, float]]) -> None:
    # a table whose rows carry d only as a swept field (vehicle.hslm_b.spacing): 2 and 3 m
    rows = _hslm_b_rows("vehicle.hslm_b.spacing")
    for r in rows[::2]:
        r["vehicle.hslm_b.spacing"] = 2.0
    path = tmp_path / "t.parquet"
    write_table(path, rows, sweep_metadata("b", [], ["mid"]))
    text = write_sweep_report(path, tmp_path / "r").read_text()
    assert "- HSLM-B d=2 m: i = 1: 108.0 km/h" in text  # 15 Hz x 2 m = 30 m/s
    assert "- HSLM-B d=3 m: i = 1: 162.0 km/h" in text
    assert ("HSLM-B d=2 m i=1", pytest.approx(108.0, rel=1e-12)) in drawn


def test_hslm_a_report_has_no_hslm_b_text(table: Path, tmp_path: Path) -> None:
    text = write_sweep_report(table, tmp_path / "r").read_text()
    assert "HSLM-B" not in text
    assert "dotted: resonance speeds v_i = f0 D / i (EN 1991-2, 6.4.6.2).\n" in text


def test_analyze_reads_a_table_with_hslm_b_rows(
    hslm_b_table: Path, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    assert main(["analyze", str(hslm_b_table), "--plots", str(tmp_path / "p")]) == 0
    out = capsys.readouterr().out
    assert "mid HSLM-B: max 2.700 m/s^2 at 170 km/h" in out
    assert (tmp_path / "p" / "figures" / "envelope_mid.png").is_file()
    assert main(["analyze", str(hslm_b_table), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["envelope"]["mid"]["HSLM-B"][-1] == [170.0, 2.7]
    assert not any("hslm_b" in k for w in summary["worst"] for k in w["axes"])  # outputs


# without speeds the dynamic-factor figure has no line to put in its legend
@pytest.mark.filterwarnings("ignore:No artists with labels found")
def test_hslm_b_resonance_speeds_listed_without_a_speed_axis(tmp_path: Path) -> None:
    rows = _hslm_b_rows()[:1]
    for key in ("motion.speed", "motion.speed [km/h]"):
        del rows[0][key]
    path = tmp_path / "t.parquet"
    write_table(path, rows, sweep_metadata("b", [], ["mid"]))
    text = write_sweep_report(path, tmp_path / "r").read_text()
    assert "E.1(2)):\n" in text  # no swept range to name
    assert "- HSLM-B d=3 m: i = 1: 162.0 km/h, i = 2: 81.0 km/h, i = 3: 54.0 km/h\n" in text
