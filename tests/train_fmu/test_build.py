"""Build, cache and validation of the train FMU (fmpy's validator and a second importer)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from train_fmu.build import build_fmu
from train_fmu.errors import FmuBuildError


@pytest.mark.parametrize("n_cars", [1, 16])
def test_fmpy_validate_reports_no_problems(train_fmu: Callable[[int], Path], n_cars: int) -> None:
    assert validate_fmu(str(train_fmu(n_cars))) == []


def test_variables_follow_the_contract(train_fmu: Callable[[int], Path]) -> None:
    md = read_model_description(str(train_fmu(2)))
    names = {v.name: v for v in md.modelVariables}
    # 8 wheels per car, cars numbered from 1, wheels from 1 (docs/vehicle-fmu-contract.md)
    for i in range(1, 17):
        assert names[f"wheel[{i}].F"].causality == "input"
        assert names[f"wheel[{i}].z"].causality == "output"
        assert names[f"wheel[{i}].vz"].causality == "output"
    assert "wheel[17].F" not in names
    for k in (1, 2):
        for key in ("az", "az_front", "az_rear"):
            assert names[f"car[{k}].{key}"].causality == "output"
    assert names["n_cars"].start == "2"
    cs = md.coSimulation
    assert cs.canGetAndSetFMUstate and cs.canSerializeFMUstate and cs.providesDirectionalDerivative


def test_cache_returns_the_same_file_without_rebuilding(tmp_path: Path) -> None:
    first = build_fmu(1, cache_dir=tmp_path)
    stamp = first.stat().st_mtime_ns
    again = build_fmu(1, cache_dir=tmp_path)
    assert again == first and again.stat().st_mtime_ns == stamp
    copy = build_fmu(1, out=tmp_path / "out" / "train.fmu", cache_dir=tmp_path)
    assert copy.read_bytes() == first.read_bytes()


def test_cache_key_covers_the_compile_flags_and_every_source(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # The flags are literal in build.py's _compile, so build.py must be a hashed source: an
    # edited flag (or any edited source) is a new key, never the old cached binary.
    from train_fmu import build

    assert Path(build.__file__).resolve() in build._SOURCES
    assert '"-O2"' in Path(build.__file__).read_text()
    copies = []
    for i, src in enumerate(build._SOURCES):
        copy = tmp_path / f"{i}-{src.name}"
        copy.write_bytes(src.read_bytes())
        copies.append(copy)
    monkeypatch.setattr(build, "_SOURCES", tuple(copies))
    key = build.source_hash(1)
    assert key != build.source_hash(2)
    for copy in copies:
        original = copy.read_bytes()
        edited = original.replace(b'"-O2"', b'"-O3"')
        copy.write_bytes(edited if edited != original else original + b"\n")
        assert build.source_hash(1) != key, copy.name
        copy.write_bytes(original)
    assert build.source_hash(1) == key


@pytest.mark.parametrize("n_cars", [0, 33, 2.5])
def test_n_cars_out_of_range_is_rejected(tmp_path: Path, n_cars: int) -> None:
    with pytest.raises(FmuBuildError, match=rf"n_cars = {n_cars}, must be an integer in 1\.\.32"):
        build_fmu(n_cars, cache_dir=tmp_path)


def test_libcosimpy_imports_and_steps_the_fmu(train_fmu: Callable[[int], Path]) -> None:
    """libcosim (an independent FMI importer) runs the FMU; an extra 1 kN on wheel 1 lifts it."""
    libcosimpy = pytest.importorskip("libcosimpy.CosimExecution")
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    fmu = train_fmu(1)
    names = {v.name: v for v in read_model_description(str(fmu)).modelVariables}
    execution = libcosimpy.CosimExecution.from_step_size(step_size=int(1e6))  # 1 ms in ns
    index = execution.add_local_slave(CosimLocalSlave(fmu_path=str(fmu), instance_name="train"))
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    f_ref = names["wheel[1].F"].valueReference
    z_refs = [names[f"wheel[{i}].z"].valueReference for i in (1, 2)]
    assert execution.real_initial_value(index, f_ref, 55512.0 + 1000.0)
    assert execution.step(50)
    z1, z2 = observer.last_real_values(index, z_refs)
    assert z1 > 0.0  # upward force on wheel 1 moves its contact point up
    assert z1 > abs(z2)  # the other wheel of the same axle moves less (roll)


def test_model_description_carries_metadata_and_si_unit_definitions(
        train_fmu: Callable[[int], Path]) -> None:
    from train_fmu.build import AUTHOR, LICENSE, MODEL_VERSION

    md = read_model_description(str(train_fmu(1)))
    assert md.generationTool.startswith("cosim-tbi")
    assert (md.version, md.author, md.license) == (MODEL_VERSION, AUTHOR, LICENSE)
    units = {u.name: u.baseUnit for u in md.unitDefinitions}
    # SI base-unit exponents (BIPM SI brochure, 9th ed., table 4): N = kg m s^-2
    n = units["N"]
    assert (n.kg, n.m, n.s) == (1, 1, -2)
    assert (units["N.s/m"].kg, units["N.s/m"].s) == (1, -1)
    assert (units["kg.m2"].kg, units["kg.m2"].m) == (1, 2)
    # every declared unit of a variable is defined
    used = {v.unit for v in md.modelVariables if v.unit}
    assert used <= set(units)


def test_fmpy_compiles_the_source_fmu_and_it_runs_like_the_shipped_binary(
        train_fmu: Callable[[int], Path], tmp_path: Path) -> None:
    """The FMU lists sources (platform "c-code"); fmpy's own build of them (CMake, its FMI
    headers) gives a binary with the FMU's GUID and N_CARS that steps like ours."""
    import shutil
    import zipfile

    import fmpy
    import numpy as np
    from fmpy.build import build_platform_binary

    from cosim.fmu import VehicleSlave

    if shutil.which("cmake") is None:
        pytest.skip("fmpy builds source FMUs with CMake, not installed here")
    fmu = train_fmu(2)
    assert "c-code" in fmpy.supported_platforms(str(fmu))
    md = read_model_description(str(fmu))
    assert md.buildConfigurations[0].sourceFileSets[0].sourceFiles == ["train_fmu.c"]
    unzip = tmp_path / "unzipped"
    with zipfile.ZipFile(fmu) as z:
        z.extractall(unzip)
    shutil.rmtree(unzip / "binaries")
    (tmp_path / "build").mkdir()
    build_platform_binary(unzip, build_dir=tmp_path / "build")
    rebuilt = tmp_path / "rebuilt.fmu"
    with zipfile.ZipFile(rebuilt, "w") as z:
        for p in unzip.rglob("*"):
            z.write(p, p.relative_to(unzip).as_posix())
    rng = np.random.default_rng(11)
    with VehicleSlave(fmu) as ours, VehicleSlave(rebuilt) as theirs:  # GUID must match
        assert theirs.n_wheels == 16  # N_CARS = 2 from the shipped defines, not 16
        np.testing.assert_array_equal(ours.static_loads(), theirs.static_loads())
        for _ in range(50):
            forces = ours.static_loads() + rng.normal(0.0, 5e3, 16)
            ours.step(1e-3, forces)
            theirs.step(1e-3, forces)
        a, b = np.concatenate(ours.get_outputs()), np.concatenate(theirs.get_outputs())
    assert np.abs(a).max() > 0.0
    # same C source, other compiler flags (CMake Release): equal to round-off
    np.testing.assert_allclose(b, a, rtol=1e-12, atol=1e-12 * np.abs(a).max())
