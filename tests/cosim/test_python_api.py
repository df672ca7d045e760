"""The Python API (docs/python-api.md): its examples run verbatim, overrides act like editing the
file, a run written from Python keeps a loadable scenario.toml, failures are typed."""

from __future__ import annotations

import re
from pathlib import Path

import h5py
import numpy as np
import pytest

import cosim
from cosim.errors import ScenarioError

ROOT = Path(__file__).resolve().parents[2]
DOC = ROOT / "docs" / "python-api.md"


def _examples() -> list[str]:
    return re.findall(r"```python\n(.*?)```", DOC.read_text(), re.S)


@pytest.mark.parametrize("index", range(len(_examples())))
def test_documented_example_runs(index: int, tmp_path: Path, monkeypatch) -> None:
    (tmp_path / "scenarios").symlink_to(ROOT / "scenarios")
    monkeypatch.chdir(tmp_path)
    exec(compile(_examples()[index], f"{DOC.name} example {index + 1}", "exec"), {})
    logs = tmp_path / "logs"
    assert any(logs.glob("quick-*/results.h5")) or any(logs.glob("quick-*/seed-*/results.h5"))


def test_override_equals_an_edited_file(tmp_path: Path) -> None:
    # Independent path: the same change written into a copy of the file.
    text = (ROOT / "scenarios/quick.toml").read_text().replace("speed = 75.0", "speed = 70.0")
    edited = tmp_path / "quick.toml"
    edited.write_text(text)
    a = cosim.run(ROOT / "scenarios/quick.toml", set={"motion.speed": 70.0}, out=tmp_path / "a",
                  report=False)  # fmt: skip
    b = cosim.run(edited, out=tmp_path / "b", report=False)
    with h5py.File(a.results) as fa, h5py.File(b.results) as fb:
        for name in ("contact/force", "observation/midspan/acceleration", "time"):
            np.testing.assert_array_equal(fa[name][()], fb[name][()])


def test_scenario_written_from_python_loads_back_to_the_same_scenario(tmp_path: Path) -> None:
    run = cosim.run(ROOT / "scenarios/quick.toml", set={"motion.speed": 70.0},
                    out=tmp_path / "run", report=False)  # fmt: skip
    written = run.run_dir / "scenario.toml"
    assert written.read_text().strip()  # once an empty file when called from Python
    assert cosim.load(written) == cosim.load(ROOT / "scenarios/quick.toml", {"motion.speed": 70.0})


def test_bad_override_names_the_field() -> None:
    with pytest.raises(ScenarioError, match=r"motion\.sped: unknown key 'sped' \(did you mean"):
        cosim.load(ROOT / "scenarios/quick.toml", {"motion.sped": 1.0})
    with pytest.raises(ScenarioError, match=r"motion\.speed: = -3\.0"):
        cosim.load(ROOT / "scenarios/quick.toml", {"motion.speed": -3.0})


def test_a_scenario_with_seeds_is_refused_by_run_and_run_by_run_seeds(tmp_path: Path) -> None:
    irregular = {"kind": "psd", "spectrum": "german-low", "seeds": [1, 2]}
    with pytest.raises(ScenarioError, match=r"track\.irregularity\.seeds: lists 2 seeds"):
        cosim.run(ROOT / "scenarios/quick.toml", set={"track.irregularity": irregular},
                  out=tmp_path / "refused")  # fmt: skip
    assert not (tmp_path / "refused").exists()
    both = cosim.run_seeds(ROOT / "scenarios/quick.toml", set={"track.irregularity": irregular},
                           out=tmp_path / "seeds", report=False)  # fmt: skip
    assert both.status == "completed" and sorted(both.runs) == [1, 2]
    # Independent path: seed 2 alone through cosim.run is the same run, bit for bit.
    seed_2 = {**irregular, "seeds": [], "seed": 2}
    alone = cosim.run(ROOT / "scenarios/quick.toml", out=tmp_path / "alone", report=False,
                      set={"track.irregularity": seed_2})  # fmt: skip
    with h5py.File(both.runs[2].results) as a, h5py.File(alone.results) as b:
        np.testing.assert_array_equal(a["contact/force"][()], b["contact/force"][()])
    values = [both.runs[k].summary["points"]["midspan"]["max_abs_gal"] for k in (1, 2)]
    assert both.statistics["statistics"]["midspan"]["max_abs_gal"]["max"] == max(values)
    with pytest.raises(ScenarioError, match=r"track\.irregularity\.seeds: lists no seeds"):
        cosim.run_seeds(ROOT / "scenarios/quick.toml")
