"""The sweep file: grid and zip expansion, units, validation of the file and of every point,
content keys."""

from __future__ import annotations

from pathlib import Path

import pytest

from cosim.errors import ScenarioError
from cosim.sweep.spec import expand, read_sweep_file

BEAM = """
name = "beam"
[bridge]
kind = "simply-supported"
span = 20.0
EI = 1.0e10
mass_per_length = 1.0e4
elements_per_span = 10
modes = { cutoff_hz = 30.0 }
[track]
approach_length = 10.0
exit_length = 10.0
transition_length = 0.0
[vehicle]
kind = "moving-load"
train = "csv"
path = "axles.csv"
[motion]
start_position = 0.0
speed = 50.0
[[observation]]
name = "mid"
x = 10.0
[output]
mcap = false
"""


@pytest.fixture
def folder(tmp_path: Path) -> Path:
    (tmp_path / "base.toml").write_text(BEAM)
    (tmp_path / "axles.csv").write_text("position,load\n0,1e5\n3,1e5\n")
    return tmp_path


def _sweep(folder: Path, body: str) -> Path:
    path = folder / "sweep.toml"
    path.write_text('name = "s"\nbase = "base.toml"\n' + body)
    return path


def test_axes_form_a_grid_first_axis_slowest(folder: Path) -> None:
    sweep = expand(
        _sweep(
            folder,
            '[[axis]]\npath = "bridge.damping_ratio"\nvalues = [0.01, 0.02]\n'
            '[[axis]]\npath = "motion.speed"\nrange = { start = 120, stop = 130, step = 5 }\n'
            'unit = "km/h"\n',
        )
    )
    got = [(p.scenario.bridge.damping_ratio, p.scenario.motion.speed) for p in sweep.points]
    # 120, 125, 130 km/h = v / 3.6 m/s (the stop is included: a whole number of steps)
    speeds = [120 / 3.6, 125 / 3.6, 130 / 3.6]
    assert got == [(z, v) for z in (0.01, 0.02) for v in speeds]
    assert sweep.points[4].given == {"bridge.damping_ratio": 0.02, "motion.speed [km/h]": 125.0}


def test_zipped_axes_vary_together(folder: Path) -> None:
    sweep = expand(
        _sweep(
            folder,
            '[[axis]]\npath = "motion.speed"\nvalues = [40.0, 50.0]\nzip = "z"\n'
            '[[axis]]\npath = "bridge.damping_ratio"\nvalues = [0.01, 0.02]\nzip = "z"\n'
            '[[axis]]\npath = "observation[0].x"\nvalues = [5.0, 10.0, 15.0]\n',
        )
    )
    assert len(sweep.points) == 2 * 3
    pairs = {(p.scenario.motion.speed, p.scenario.bridge.damping_ratio) for p in sweep.points}
    assert pairs == {(40.0, 0.01), (50.0, 0.02)}


def test_zip_lengths_must_agree(folder: Path) -> None:
    path = _sweep(
        folder,
        '[[axis]]\npath = "motion.speed"\nvalues = [40.0, 50.0]\nzip = "z"\n'
        '[[axis]]\npath = "bridge.damping_ratio"\nvalues = [0.01]\nzip = "z"\n',
    )
    with pytest.raises(ScenarioError, match="zip 'z' has 1 values"):
        read_sweep_file(path)


def test_bad_sweep_fields_are_named(folder: Path) -> None:
    path = _sweep(
        folder,
        '[[axis]]\npath = "motion.speed"\nvaluez = [1]\n[engine]\nworkers = -1\n',
    )
    with pytest.raises(ScenarioError) as info:
        read_sweep_file(path)
    text = str(info.value)
    assert "axis[0].valuez: unknown key" in text
    assert "engine.workers" in text


def test_every_bad_point_is_reported_before_anything_runs(folder: Path) -> None:
    path = _sweep(
        folder,
        '[[axis]]\npath = "motion.speed"\nvalues = [-1.0, 50.0, 0.0]\n'
        '[[axis]]\npath = "bridge.damping_ratio"\nvalues = [0.02]\n',
    )
    with pytest.raises(ScenarioError) as info:
        expand(path)
    lines = str(info.value).splitlines()
    assert len(lines) == 2
    assert "point 0 (motion.speed=-1.0, bridge.damping_ratio=0.02): motion.speed" in lines[0]
    assert "point 2 (motion.speed=0.0" in lines[1]


def test_unknown_field_path_is_named(folder: Path) -> None:
    path = _sweep(folder, '[[axis]]\npath = "motion.sped"\nvalues = [40.0]\n')
    with pytest.raises(ScenarioError, match=r"point 0 .*motion\.sped: unknown key 'sped'"):
        expand(path)


def test_key_is_the_content_of_the_point(folder: Path) -> None:
    body = '[[axis]]\npath = "motion.speed"\nvalues = [40.0, 50.0, 40.0]\n'
    a = expand(_sweep(folder, body))
    assert a.points[0].key == a.points[2].key != a.points[1].key
    # the same file gives the same keys; an edited input file (the train CSV) new ones
    assert [p.key for p in expand(_sweep(folder, body)).points] == [p.key for p in a.points]
    (folder / "axles.csv").write_text("position,load\n0,1e5\n3,2e5\n")
    assert expand(_sweep(folder, body)).points[0].key != a.points[0].key


def test_a_base_with_seeds_gives_them_to_the_seed_axis_or_is_refused(folder: Path) -> None:
    # The base scenario lists seeds (cosim run's one run per seed, as the reference case does).
    text = BEAM + "[track.irregularity]\nkind = 'psd'\nspectrum = 'german-low'\nseeds = [1, 2]\n"
    (folder / "base.toml").write_text(text)
    sweep = expand(_sweep(folder, '[[axis]]\npath = "track.irregularity.seed"\nvalues = [3, 4]\n'))
    assert [(p.scenario.track.irregularity.seed, p.scenario.track.irregularity.seeds)
            for p in sweep.points] == [(3, ()), (4, ())]  # fmt: skip
    with pytest.raises(ScenarioError) as exc:
        expand(_sweep(folder, '[[axis]]\npath = "motion.speed"\nvalues = [40.0, 50.0]\n'))
    field, message = exc.value.problems[0]
    assert field == "base" and "vary the seed as an axis" in message
