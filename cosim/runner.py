"""One co-simulation run: a pure function of its scenario (plus the code version).

:func:`prepare_run` builds the bridge, the vehicle FMU, the track and the coupling plan from the
scenario and runs every check that needs them (:mod:`cosim.preflight`), so ``cosim validate``
refuses exactly what ``cosim run`` would. :func:`run_scenario` then runs the loop and writes the
run folder: ``results.h5``, ``scenario.toml``, ``report.md`` with its figures and
``summary.json``. Whatever happens mid-run, the results file is written with every completed
step and its ``status`` says how the run ended.
"""

from __future__ import annotations

import datetime as _dt
import logging
import os
import shutil
import time as _time
from collections.abc import Callable, Sequence
from contextlib import nullcontext
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from cosim import __version__
from cosim.bridge_factory import build_bridge, build_stepper
from cosim.coupling.config import CouplingPlan, build_scheme, plan_coupling, unsprung_masses
from cosim.coupling.guard import DivergenceGuard
from cosim.coupling.interface import ContactInterface
from cosim.coupling.loop import LoopSettings, Observer, run_loop
from cosim.errors import CosimError, ScenarioError
from cosim.preflight import (
    check_results_size,
    check_time_step,
    check_track_extent,
    contact_mode_hz,
)
from cosim.results import ModalTable, ResultsRecorder, estimate_results_size, git_revision
from cosim.scenario import MovingLoadVehicle, Scenario
from cosim.track.motion import TrainMotion
from cosim.track_factory import build_interface, step_count, track_extent
from cosim.vehicle import open_vehicle, vehicle_fmu_path

log = logging.getLogger(__name__)

RUN_FILES = (
    "results.h5",
    "run.mcap",
    "shm.mcap",
    "metadata.yaml",
    "report.md",
    "summary.json",
    "scenario.toml",
    "recorder.log",
    "run.log",
)
"""Files a run writes into its folder (``--overwrite`` removes these and ``figures/``)."""


class RunFolderError(CosimError):
    """The run folder cannot be used (exists with another run, unwritable, bad path)."""

    exit_code = 2


@dataclass
class RunOutcome:
    """Where a run wrote its files and how it ended."""

    run_dir: Path
    results: Path
    report: Path | None
    summary: dict
    error: BaseException | None


@dataclass
class PreparedRun:
    """Every part of a run, built and checked, before its first step."""

    scenario: Scenario
    model: Any
    bridge: Any
    vehicle: Any
    fmu: Path
    interface: ContactInterface
    motion: TrainMotion
    n_steps: int
    plan: CouplingPlan
    notes: list[str] = field(default_factory=list)
    """What the checks found worth saying (printed by ``cosim validate``)."""
    driver: str = "python"
    """Who runs the coupled steps: "compiled" or "python" (``coupling.driver``)."""
    driver_reason: str = ""
    """Why the Python loop runs where the compiled driver was possible to ask for."""

    def close(self) -> None:
        self.vehicle.close()


def make_run_dir(scenario: Scenario, out: Path | None, overwrite: bool = False) -> Path:
    """``out``, or ``<output.directory>/<scenario>-<UTC timestamp>`` (never reused).

    An ``out`` that already holds files is refused unless ``overwrite``, which removes the
    files of the earlier run (:data:`RUN_FILES` and ``figures/``) first, so that one folder
    never mixes two runs.

    Raises:
        RunFolderError: ``out`` holds files (without ``overwrite``), is a file, or cannot be
            created or written.
    """
    try:
        if out is None:
            stamp = _dt.datetime.now(_dt.UTC).strftime("%Y%m%dT%H%M%S")
            out = scenario.output.directory / f"{scenario.name}-{stamp}"
            n = 1
            while out.exists():
                n += 1
                out = scenario.output.directory / f"{scenario.name}-{stamp}-{n}"
        elif out.exists() and not out.is_dir():
            raise RunFolderError(f"--out {out}: is a file, not a folder")
        elif out.is_dir() and any(out.iterdir()):
            if not overwrite:
                raise RunFolderError(
                    f"--out {out}: the folder is not empty (an earlier run?); choose a new "
                    "folder, or pass --overwrite to replace that run's files"
                )
            _remove_run_files(out)
        out.mkdir(parents=True, exist_ok=True)
        if not os.access(out, os.W_OK | os.X_OK):
            raise RunFolderError(f"--out {out}: the folder is not writable")
    except OSError as exc:
        raise RunFolderError(f"--out {out}: cannot create the run folder: {exc.strerror}") from None
    return out


def _remove_run_files(folder: Path) -> None:
    for name in RUN_FILES:
        (folder / name).unlink(missing_ok=True)
    figures = folder / "figures"
    if figures.is_dir():
        shutil.rmtree(figures)


def _label(scenario: Scenario) -> str:
    return f"scenario {scenario.name!r}"


def prepare_run(scenario: Scenario) -> PreparedRun:
    """Build every part of the run and check it (see the module docstring).

    Raises:
        ScenarioError: a check failed; the message names the scenario field to change.
        CouplingError: no stable coupling exists for this vehicle.
    """
    integ = scenario.integrator
    model = build_bridge(scenario) if scenario.shm is None else _shm_model(scenario)
    bridge = _build_stepper(scenario, model)
    fmu = vehicle_fmu_path(scenario)
    vehicle = open_vehicle(scenario, integ, fmu)
    try:
        return _prepare(scenario, model, bridge, fmu, vehicle)
    except BaseException:
        vehicle.close()
        raise


def _shm_model(scenario: Scenario):
    """The bridge of a run with ``[shm]``: refused parts named, damage in force applied."""
    from cosim.shm.in_run import run_model, shm_problems

    problems = shm_problems(scenario)
    if problems:
        raise ScenarioError(_label(scenario), problems)
    return run_model(scenario)


def _build_stepper(scenario: Scenario, model):
    from bridge_solver.errors import EigenError

    try:
        return build_stepper(scenario, model, scenario.integrator)
    except EigenError as exc:
        if "no mode below cutoff_hz" not in str(exc):
            raise
        from bridge_solver.modal import compute_modes

        f1 = float(compute_modes(model, max_modes=1).frequencies_hz[0])
        raise ScenarioError(
            _label(scenario),
            [
                (
                    "bridge.modes.cutoff_hz",
                    f"= {scenario.bridge.modes.cutoff_hz:g}: below the bridge's first mode "
                    f"({f1:.3g} Hz), so no mode would be kept",
                )
            ],
        ) from None


def _prepare(scenario: Scenario, model, bridge, fmu: Path, vehicle) -> PreparedRun:
    integ = scenario.integrator
    wheels = vehicle.wheels
    interface, motion = build_interface(scenario, wheels, model)
    n_steps = step_count(scenario, motion, wheels, model.length)
    problems = check_track_extent(
        wheels.offsets,
        float(motion.position(0.0)),
        float(motion.position(n_steps * integ.dt)),
        *track_extent(scenario),
    )
    stiffness = interface.law.force(interface.delta0)[1]
    port = vehicle.capabilities.port

    def fresh():
        return open_vehicle(scenario, integ, fmu)

    masses = (
        unsprung_masses(vehicle, integ.dt, integ.alpha, fresh) if port == "force-driven" else None
    )
    contact_hz = contact_mode_hz(stiffness, masses)
    highest = _highest_mode_hz(scenario, bridge)
    notes = []
    if contact_hz is not None:
        notes.append(f"wheel-on-contact mode {contact_hz:.0f} Hz, {1 / (contact_hz * integ.dt):.1f}"
                     " steps per period")  # fmt: skip
    if not integ.allow_coarse_step:
        problems += check_time_step(integ.dt, contact_hz, highest)
    size = estimate_results_size(n_steps, wheels.n, len(model.observation_points), vehicle.n_cars)
    problems += check_results_size(size.typical_bytes, scenario.output.directory)
    notes.append(size.describe())
    if problems:
        raise ScenarioError(_label(scenario), problems)
    plan = plan_coupling(
        scenario.coupling,
        vehicle,
        stiffness,
        integ.dt,
        integ.alpha,
        n_steps,
        "scheme" in scenario.coupling.model_fields_set,
        fresh if port == "force-driven" else None,
    )
    if plan.reason:
        log.warning("coupling: %s", plan.describe())
    driver, why = _choose_driver(scenario, plan, vehicle, bridge, interface)
    notes.append(f"coupling driver: {driver}" + (f" ({why})" if why else ""))
    if scenario.shm is not None and plan.substeps > 1:
        from cosim.shm.in_run import shm_problems

        if problems := shm_problems(scenario, plan.substeps):
            raise ScenarioError(_label(scenario), problems)
    return PreparedRun(scenario, model, bridge, vehicle, fmu, interface, motion, n_steps, plan,
                       notes, driver, why)  # fmt: skip


def _choose_driver(
    scenario: Scenario, plan: CouplingPlan, vehicle, bridge, interface: ContactInterface
) -> tuple[str, str]:
    """``coupling.driver`` resolved: ("compiled" | "python", why Python where it is)."""
    asked = scenario.coupling.driver
    if asked == "python":
        return "python", "coupling.driver = 'python'"
    from cosim.coupling.driver import unsupported_reason

    why = unsupported_reason(plan, vehicle, bridge, interface.law)
    if why is None and scenario.shm is not None:
        # the ambient load is set on the bridge and the sensors read it at every step
        why = "an [shm] section (ambient load and sensors act at each step)"
    if why is None:
        return "compiled", ""
    if asked == "compiled":
        raise ScenarioError(
            _label(scenario),
            [("coupling.driver", f"= 'compiled': the compiled driver does not cover {why}; "
              "use 'auto' or 'python'")],
        )  # fmt: skip
    return "python", f"the compiled driver does not cover {why}"


def _highest_mode_hz(scenario: Scenario, bridge) -> float | None:
    """The highest bridge frequency the run keeps: the modal basis' top, or the full-order
    model's design band (``bridge.modes.cutoff_hz``)."""
    if bridge.capabilities.modal_basis:
        return float(bridge.basis.frequencies_hz[-1])
    return float(scenario.bridge.modes.cutoff_hz)


def run_scenario(
    scenario: Scenario,
    out: Path | None = None,
    *,
    scenario_text: str = "",
    progress: Callable[[int, int, float], None] | None = None,
    report: bool | None = None,
    extra_observers: Sequence[Observer] = (),
    overwrite: bool = False,
    run_dir: Path | None = None,
    overlap_report: bool = False,
) -> RunOutcome:
    """Run ``scenario`` end to end and write its run folder (see the module docstring).

    ``scenario_text``: the scenario file's text, kept as the folder's ``scenario.toml``
    (empty: the scenario is written out from its fields). ``run_dir``: an already made run
    folder (used by the ROS launcher); else one is made from ``out`` (:func:`make_run_dir`).
    ``overlap_report``: make the report and the summary in a second process started now, whose
    imports overlap the run (:mod:`cosim.analysis.report_process`; the command line's choice:
    the same files and summary either way).
    """
    if isinstance(scenario.vehicle, MovingLoadVehicle):
        from cosim.coupling.prescribed import run_moving_load

        if scenario.shm is not None:
            from cosim.shm.in_run import shm_problems

            if problems := shm_problems(scenario):  # what a moving-load run cannot apply
                raise ScenarioError(_label(scenario), problems)

        if run_dir is None:
            run_dir = make_run_dir(scenario, out, overwrite)
        write_scenario_file(run_dir / "scenario.toml", scenario, scenario_text)
        return run_moving_load(
            scenario, run_dir, scenario_text=scenario_text, progress=progress, report=report
        )
    from cosim.analysis.report_process import ReportProcess, write_outputs

    with ReportProcess() if overlap_report else nullcontext() as post:
        prepared = prepare_run(scenario)
        try:
            if run_dir is None:
                run_dir = make_run_dir(scenario, out, overwrite)
            write_scenario_file(run_dir / "scenario.toml", scenario, scenario_text)
            recorder, error = _execute(prepared, run_dir, progress, extra_observers)
        finally:
            prepared.close()
        results = recorder.path
        wanted = scenario.output.report if report is None else report
        with_report = bool(wanted and recorder.completed > 0 and recorder.write_error is None)
        finish = write_outputs if post is None else post.finish
        try:
            report_path, summary = finish(
                results, run_dir, scenario.output.lowpass_hz, with_report
            )
        except KeyboardInterrupt as exc:  # during the report: the results are complete
            exc.results = results  # type: ignore[attr-defined]  # for the one-line message
            raise
    summary["coupling"] = prepared.plan.describe()
    summary["coupling_driver"] = prepared.driver
    if error is not None and not isinstance(error, Exception):
        error.results = results  # type: ignore[attr-defined]  # for the one-line message
        raise error  # KeyboardInterrupt / SystemExit after the files are safe
    return RunOutcome(run_dir, results, report_path, summary, error)


def write_scenario_file(path: Path, scenario: Scenario, text: str = "") -> None:
    """The run's scenario as TOML: the file's own text, or its fields written out."""
    if not text:
        import tomli_w

        data = scenario.model_dump(mode="json", exclude_none=True)
        text = (
            "# written by cosim from the scenario's fields (all of them, defaults included)\n"
            + tomli_w.dumps(data)
        )
    path.write_text(text)


def _execute(
    prepared: PreparedRun,
    run_dir: Path,
    progress: Callable[[int, int, float], None] | None,
    extra_observers: Sequence[Observer],
) -> tuple[ResultsRecorder, BaseException | None]:
    """Run the loop into ``run_dir/results.h5``; the error that stopped it, if any."""
    scenario, model, bridge, vehicle = (
        prepared.scenario, prepared.model, prepared.bridge, prepared.vehicle
    )  # fmt: skip
    integ, interface, plan = scenario.integrator, prepared.interface, prepared.plan
    wheels = vehicle.wheels
    if plan.substeps > 1:
        # the sides exchange every dt / substeps: the bridge steps at that size too
        bridge = prepared.bridge = build_stepper(
            scenario, model, integ.model_copy(update={"dt": integ.dt / plan.substeps})
        )
    initial_forces = _initial_forces(scenario, vehicle, bridge, interface, prepared.fmu)
    scheme = build_scheme(
        plan,
        scenario.coupling,
        vehicle,
        bridge,
        interface,
        lambda t: float(prepared.motion.speed(t)),
        integ.alpha,
    )
    driver = _block_driver(prepared, scheme, bridge, interface, extra_observers)
    metadata, modes = _metadata(prepared, scheme.name)
    metadata["coupling_driver"] = prepared.driver
    if prepared.driver_reason:
        metadata["coupling_driver_reason"] = prepared.driver_reason
    recorder = ResultsRecorder(
        run_dir / "results.h5",
        prepared.n_steps,
        wheels,
        model.observation_points,
        vehicle.n_cars,
        metadata,
        modes=modes,
    )
    displacement_driven = vehicle.capabilities.port == "displacement-driven"
    recorder.set_initial(
        interface.positions(0.0),
        np.zeros(wheels.n) if displacement_driven else interface.delta0,
        initial_forces,
        bridge,
    )
    g = scenario.coupling.guard
    guard = DivergenceGuard(
        wheels.static_loads,
        [p.name for p in model.observation_points],
        g.max_force_ratio,
        g.max_wheel_displacement,
        g.max_acceleration,
    )
    log.info(
        "run %s: %d steps of %g s, %d wheels, coupling %s, %s driver%s",
        scenario.name, prepared.n_steps, integ.dt, wheels.n, plan.describe(), prepared.driver,
        f" ({prepared.driver_reason})" if prepared.driver_reason else "",
    )  # fmt: skip
    settings = LoopSettings(
        integ.dt, prepared.n_steps, scenario.coupling.extrapolation, initial_forces, plan.substeps
    )
    if driver is not None:
        driver = driver(settings)
    shm = None
    if scenario.shm is not None:
        from cosim.shm.in_run import ShmInRun

        shm = ShmInRun(scenario, model, bridge)
    error: BaseException | None = None
    status = "completed"
    started = _time.perf_counter()
    try:
        run_loop(
            vehicle,
            bridge,
            interface,
            scheme,
            settings,
            [recorder, guard, *extra_observers, *(shm.observers if shm else ())],
            None if progress is None else _progress_with_iterations(progress, prepared, recorder),
            driver,
        )
    except BaseException as exc:
        error = exc
        what = "interrupted" if isinstance(exc, KeyboardInterrupt) else "failed"
        status = f"{what} at step {recorder.completed + 1}: {exc}"
        log.error("run %s %s", scenario.name, status)
        if isinstance(exc, Exception):
            _write_run_log(run_dir / "run.log", status, exc)
    finally:
        recorder.metadata["wall_time_s"] = _time.perf_counter() - started
        recorder.close(status)
        for observer in extra_observers:  # e.g. the ROS feed ends while the report is made
            loop_finished = getattr(observer, "loop_finished", None)
            if loop_finished is not None:
                loop_finished(status)
        if shm is not None:
            try:
                shm.finish(run_dir, recorder.path)
            except Exception as exc:  # the results are safe; say what is missing
                log.error("run %s: SHM records not written: %s", scenario.name, exc)
                error = error or exc
    return recorder, error


def _block_driver(prepared: PreparedRun, scheme, bridge, interface, observers):
    """A factory of the compiled driver (given the loop settings) when it runs, else None;
    ``prepared.driver`` says which runs (an observer that needs each step of the Python loop
    turns "auto" into "python")."""
    if prepared.driver != "compiled":
        return None
    from cosim.coupling.driver import BlockDriver, check_scheme, observers_reason

    why = check_scheme(scheme) or (
        None if prepared.scenario.coupling.driver == "compiled" else observers_reason(observers)
    )
    if why is not None:
        prepared.driver, prepared.driver_reason = "python", why
        return None

    def make(settings: LoopSettings) -> BlockDriver:
        return BlockDriver(scheme, prepared.vehicle, bridge, interface, settings)

    return make


def _write_run_log(path: Path, status: str, exc: BaseException) -> None:
    """The failure's traceback beside the results (the command line shows one line)."""
    import traceback

    try:
        path.write_text(f"{status}\n\n" + "".join(traceback.format_exception(exc)))
    except OSError as err:
        log.warning("could not write %s: %s", path, err.strerror)


def _metadata(prepared: PreparedRun, scheme_name: str) -> tuple[dict[str, Any], ModalTable | None]:
    """The results file's attributes of a coupled run, and the bridge's modal table."""
    scenario = prepared.scenario
    extra: dict[str, Any] = {"track_structure": scenario.track.structure.kind}
    irr = scenario.track.irregularity
    if hasattr(irr, "band_label"):
        extra["irregularity_band"] = irr.band_label
    rough = scenario.track.roughness
    if rough is not None:
        extra["rail_roughness"] = rough.label(scenario.track.roughness_seed)
    coupling = {
        "scheme": scheme_name,
        "acceleration": scenario.coupling.acceleration,
        "coupling": prepared.plan.describe(),
        "coupling_substeps": prepared.plan.substeps,
    }
    return run_metadata(scenario, prepared.model, prepared.bridge, {**coupling, **extra})


def run_metadata(
    scenario: Scenario, model, bridge, fields: dict[str, Any]
) -> tuple[dict[str, Any], ModalTable | None]:
    """The results file's attributes every run has (scenario, versions, time step, bridge;
    the modal basis' size and first vertical bending mode where the bridge has one) with the
    run's own ``fields`` (scheme, ...), and the bridge's modal table where it has one."""
    integ = scenario.integrator
    metadata: dict[str, Any] = {
        "scenario_name": scenario.name,
        "scenario_json": scenario.model_dump_json(),
        "cosim_version": __version__,
        "git_revision": git_revision(),
        "numpy_version": np.__version__,
        "dt": integ.dt,
        "alpha": integ.alpha,
        "bridge_length": model.length,
        "speed": scenario.motion.speed,
        "bridge_solver": scenario.bridge.solver,
        "n_bridge_dof": model.n_dof,
        **fields,
    }
    modes = None
    if bridge.capabilities.modal_basis:
        from bridge_solver.eigen import classify_basis, first_vertical_bending_hz

        basis = bridge.basis
        metadata["n_modes"] = int(basis.omega.size)
        classified = classify_basis(model, basis.frequencies_hz, basis.phi)
        modes = ModalTable(
            classified.frequencies_hz, classified.kinds, classified.effective_mass_ratio
        )
        bending = first_vertical_bending_hz(classified)
        if bending is not None:
            metadata["first_vertical_bending_hz"] = bending
    return metadata, modes


def _progress_with_iterations(
    progress: Callable[[int, int, float], None], prepared: PreparedRun, recorder: ResultsRecorder
) -> Callable[[int], None]:
    """``progress(step, n_steps, mean iterations so far)`` after every step."""
    n_steps = prepared.n_steps

    def report(k: int) -> None:
        progress(k, n_steps, recorder.total_iterations / k)

    return report


def _initial_forces(scenario: Scenario, vehicle, bridge, interface: ContactInterface, fmu):
    """Wheel forces at t = 0: the static loads on rigid track, or, for a train that starts on
    the bridge or its transitions, those of the coupled static state both sides are put in."""
    if not interface.on_bridge(interface.positions(0.0)).size:
        return interface.wheels.static_loads.copy()
    from cosim.static_start import start_on_bridge

    return start_on_bridge(scenario, vehicle, bridge, interface, fmu)
