"""Third-party vehicle FMUs (pythonfmu, kN / mm) over a simply supported beam through mapping
files, against an independent ODE solution of the same system; the built-in train through a
mapping file against the built-in path; runs that stop on a bad FMU keep their results."""

from __future__ import annotations

import logging
import re
from pathlib import Path

import h5py
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from cosim.runner import run_scenario
from cosim.scenario import parse_scenario
from tests.cosim.conftest import MODELS

# The beam of scenarios/quick.toml: span, EI, mass per length, modal damping, modes kept.
L, EI, MU, ZETA, CUTOFF_HZ = 24.0, 5.0e10, 1.5e4, 0.02, 200.0
X0, SPEED, T_END, DT = -10.0, 30.0, 1.5, 1e-3
G = 9.81
# Quarter car: the FMU's defaults (fmu_models/quarter_car.py) and the master's linear contact.
MB, MH, KS, CS, KC = 38000.0, 2000.0, 1.6e6, 1.0e5, 5.0e7
# Sprung mass: the FMU's defaults (fmu_models/sprung_mass.py).
M1, K1, C1 = 30000.0, 1.9e7, 7.5e4


def _scenario(tmp_path: Path, vehicle: dict, **extra: dict) -> dict:
    data = {
        "name": "third-party",
        "bridge": {
            "kind": "simply-supported",
            "span": L,
            "EI": EI,
            "mass_per_length": MU,
            "elements_per_span": 24,
            "damping_ratio": ZETA,
            "modes": {"cutoff_hz": CUTOFF_HZ},
        },
        "track": {"approach_length": 60.0, "exit_length": 60.0, "transition_length": 0.0},
        "vehicle": vehicle,
        "motion": {"start_position": X0, "speed": SPEED},
        "integrator": {"dt": DT, "alpha": 0.0, "end_time": T_END},
        "observation": [{"name": "midspan", "x": L / 2}],
        "output": {"directory": str(tmp_path), "report": False, "mcap": False},
    }
    data.update(extra)
    return data


def _run(data: dict, out: Path):
    outcome = run_scenario(parse_scenario(data, "test"), out)
    with h5py.File(outcome.results) as f:
        res = {k: f[k][:] for k in ("time", "observation/midspan/displacement",
                                    "contact/force", "contact/wheel_z", "coupling/iterations")}
        res["scheme"] = f.attrs["scheme"]
        res["status"] = f.attrs["status"]
    return outcome, res


def _beam_modes() -> tuple[NDArray, NDArray]:
    """Mode numbers and circular frequencies of the simply supported Euler-Bernoulli beam,
    ``omega_n = (n pi / L)^2 sqrt(EI / mu)`` (e.g. Clough & Penzien, ch. 18), below the
    scenario's cut-off, as the modal bridge solver keeps them."""
    n = np.arange(1, 40)
    omega = (n * np.pi / L) ** 2 * np.sqrt(EI / MU)
    keep = omega / (2 * np.pi) <= CUTOFF_HZ
    return n[keep], omega[keep]


NDArray = np.ndarray


def _shape(n: NDArray, x: float) -> tuple[NDArray, NDArray]:
    """Mode shapes sin(n pi x / L) and their slopes at x; zero off the span (rigid ground)."""
    if not 0.0 <= x <= L:
        return np.zeros(n.size), np.zeros(n.size)
    k = n * np.pi / L
    return np.sin(k * x), k * np.cos(k * x)


def _beam_rhs(q, dq, omega, force, phi):
    """Modal equations ``(mu L / 2)(q'' + 2 zeta w q' + w^2 q) = -F phi(x)``."""
    return -2 * ZETA * omega * dq - omega**2 * q - force * phi / (MU * L / 2)


def _quarter_car_ode(times: NDArray) -> dict[str, NDArray]:
    """Independent solution: beam modes + quarter car + linear contact spring, DOP853."""
    n, omega = _beam_modes()
    m = n.size
    f0 = (MB + MH) * G

    def rhs(t, y):
        q, dq = y[:m], y[m : 2 * m]
        zh, zb, vh, vb = y[2 * m :]
        phi, _ = _shape(n, X0 + SPEED * t)
        w = phi @ q
        force = f0 + KC * (w - zh)  # F = k (delta0 + w - z_h), delta0 = F0 / k
        ah = (KS * (zb - zh) + CS * (vb - vh) + force - f0) / MH
        ab = (KS * (zh - zb) + CS * (vh - vb)) / MB
        return np.concatenate([dq, _beam_rhs(q, dq, omega, force, phi), [vh, vb, ah, ab]])

    sol = solve_ivp(rhs, (0, times[-1]), np.zeros(2 * m + 4), method="DOP853",
                    t_eval=times, rtol=1e-10, atol=1e-13, max_step=2e-4)
    q = sol.y[:m]
    mid = np.sin(n * np.pi / 2) @ q
    return {"midspan": mid, "wheel_z": sol.y[2 * m]}


def _sprung_mass_ode(times: NDArray) -> dict[str, NDArray]:
    """Independent solution: beam modes + sprung mass whose spring-damper follows the rail
    top along the moving contact (rate dw/dt + v dw/dx), DOP853."""
    n, omega = _beam_modes()
    m = n.size
    f0 = M1 * G

    def rhs(t, y):
        q, dq = y[:m], y[m : 2 * m]
        z, v = y[2 * m :]
        phi, slope = _shape(n, X0 + SPEED * t)
        w = phi @ q
        w_rate = phi @ dq + SPEED * (slope @ q)
        rel = K1 * (w - z) + C1 * (w_rate - v)
        return np.concatenate([dq, _beam_rhs(q, dq, omega, f0 + rel, phi), [v, rel / M1]])

    sol = solve_ivp(rhs, (0, times[-1]), np.zeros(2 * m + 2), method="DOP853",
                    t_eval=times, rtol=1e-10, atol=1e-13, max_step=2e-4)
    q = sol.y[:m]
    z, v = sol.y[2 * m :]
    phi_w = np.array([_shape(n, X0 + SPEED * t) for t in times])
    w = np.einsum("tn,nt->t", phi_w[:, 0], q)
    w_rate = np.einsum("tn,nt->t", phi_w[:, 0], sol.y[m : 2 * m]) + SPEED * np.einsum(
        "tn,nt->t", phi_w[:, 1], q
    )
    force = f0 + K1 * (w - z) + C1 * (w_rate - v)
    return {"midspan": np.sin(n * np.pi / 2) @ q, "wheel_z": z, "force": force}


def _relative_error(a: NDArray, b: NDArray) -> float:
    """Largest difference over the run relative to the reference's peak magnitude."""
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


def _quarter_car_vehicle(fmu: Path) -> dict:
    return {"kind": "fmu", "path": str(fmu), "mapping": str(MODELS / "quarter_car.toml")}


def _sprung_mass_vehicle(fmu: Path) -> dict:
    return {"kind": "fmu", "path": str(fmu), "mapping": str(MODELS / "sprung_mass.toml")}


@pytest.mark.parametrize("acceleration", ["newton", "aitken"])
def test_force_driven_quarter_car_matches_independent_ode(
    pythonfmu_fmus: dict[str, Path], tmp_path: Path, acceleration: str
) -> None:
    data = _scenario(
        tmp_path,
        _quarter_car_vehicle(pythonfmu_fmus["quarter_car"]),
        contact={"law": "linear", "stiffness": KC},
        coupling={"scheme": "implicit", "acceleration": acceleration},
    )
    outcome, res = _run(data, tmp_path / "run")
    assert outcome.error is None
    ref = _quarter_car_ode(res["time"])
    err_mid = _relative_error(res["observation/midspan/displacement"], ref["midspan"])
    err_wheel = _relative_error(res["contact/wheel_z"][:, 0], ref["wheel_z"])
    logging.getLogger(__name__).info("quarter car: midspan %.3g, hub %.3g", err_mid, err_wheel)
    assert err_mid < 0.01 and err_wheel < 0.01, (err_mid, err_wheel)


def test_displacement_driven_sprung_mass_matches_independent_ode(
    pythonfmu_fmus: dict[str, Path], tmp_path: Path
) -> None:
    data = _scenario(tmp_path, _sprung_mass_vehicle(pythonfmu_fmus["sprung_mass"]))
    outcome, res = _run(data, tmp_path / "run")
    assert outcome.error is None
    ref = _sprung_mass_ode(res["time"])
    errors = {
        "midspan": _relative_error(res["observation/midspan/displacement"], ref["midspan"]),
        "mass": _relative_error(res["contact/wheel_z"][:, 0], ref["wheel_z"]),
        "dynamic force": _relative_error(
            res["contact/force"][:, 0] - M1 * G, ref["force"] - M1 * G
        ),
    }
    logging.getLogger(__name__).info("sprung mass: %s", errors)
    assert max(errors.values()) < 0.01, errors
    assert res["scheme"] == "implicit"
    assert np.max(res["coupling/iterations"]) <= 4  # Newton with the finite-difference K G


def test_builtin_train_through_a_mapping_file_is_identical_to_the_builtin_path(
    tmp_path: Path,
) -> None:
    import tomllib

    from train_fmu.build import build_fmu

    quick = Path(__file__).parents[2] / "scenarios" / "quick.toml"
    data = tomllib.loads(quick.read_text())
    data["integrator"]["end_time"] = 0.5
    data["output"] = {"directory": str(tmp_path), "report": False, "mcap": False}
    builtin, a = _run(data, tmp_path / "builtin")
    fmu = build_fmu(2, cache_dir=tmp_path / "cache")
    data["vehicle"] = {
        "kind": "fmu",
        "path": str(fmu),
        "mapping": str(MODELS / "builtin_train_2cars.toml"),
    }
    mapped, b = _run(data, tmp_path / "mapped")
    assert builtin.error is None and mapped.error is None
    for key in ("observation/midspan/displacement", "contact/force", "contact/wheel_z",
                "coupling/iterations"):
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)


def test_fmu_without_state_runs_explicitly_with_a_warning(
    pythonfmu_fmus: dict[str, Path], tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    data = _scenario(
        tmp_path,
        _quarter_car_vehicle(pythonfmu_fmus["quarter_car_no_state"]),
        contact={"law": "linear", "stiffness": KC},
    )
    data["integrator"]["end_time"] = 0.05
    with caplog.at_level(logging.WARNING, logger="cosim.runner"):
        outcome, res = _run(data, tmp_path / "run")
    assert outcome.error is None and res["scheme"] == "gauss-seidel"
    assert "cannot roll back" in caplog.text and "canGetAndSetFMUstate" in caplog.text


def test_fmu_without_state_and_forced_implicit_is_refused(
    pythonfmu_fmus: dict[str, Path], tmp_path: Path
) -> None:
    from cosim.coupling.errors import CouplingError

    data = _scenario(
        tmp_path,
        _quarter_car_vehicle(pythonfmu_fmus["quarter_car_no_state"]),
        coupling={"scheme": "implicit"},
    )
    with pytest.raises(CouplingError, match=r"can roll back \(canGetAndSetFMUstate"):
        run_scenario(parse_scenario(data, "test"), tmp_path / "run")


@pytest.mark.parametrize(
    ("parameter", "message"),
    [
        ("nan_after", r"QuarterCar.fmu: output 'hub.z' = nan at t = 0.1\d* s is not finite"),
        # pythonfmu turns a do_step that returns False into fmi2Discard
        ("fail_after", r"QuarterCar.fmu: fmi2DoStep at t = 0.1 s returned discard \(2\)"),
    ],
)
def test_bad_output_or_failing_step_stops_the_run_and_keeps_results(
    pythonfmu_fmus: dict[str, Path], tmp_path: Path, parameter: str, message: str
) -> None:
    _assert_fails_at_0_1_s_keeping_results(pythonfmu_fmus["quarter_car"], tmp_path, parameter,
                                           message)  # fmt: skip


def _assert_fails_at_0_1_s_keeping_results(
    fmu: Path, tmp_path: Path, parameter: str, message: str
) -> None:
    """The quarter car told (``parameter`` = 0.1 s) to misbehave from t = 0.1 s: the run
    fails with ``message`` (a regex) and keeps what it computed."""
    vehicle = _quarter_car_vehicle(fmu)
    vehicle["parameters"] = {parameter: 0.1}
    data = _scenario(tmp_path, vehicle, contact={"law": "linear", "stiffness": KC})
    outcome, res = _run(data, tmp_path / "run")
    assert outcome.error is not None
    assert re.search(message, str(outcome.error)), str(outcome.error)
    # Steps up to t = 0.1 s were completed and written (t = 0 plus 100 steps).
    assert res["time"].size == 101 and res["status"].startswith("failed at step 101")


def test_fmi3_quarter_car_matches_the_independent_ode_and_its_fmi2_twin(
    pythonfmu_fmus: dict[str, Path], pythonfmu3_fmus: dict[str, Path], tmp_path: Path
) -> None:
    # The FMI 3.0 quarter car (pythonfmu3) and the FMI 2.0 one (pythonfmu) share their
    # dynamics (fmu_models/quarter_car_dynamics.py), names, units and mapping file.
    runs = {}
    for version, fmus in (("3.0", pythonfmu3_fmus), ("2.0", pythonfmu_fmus)):
        data = _scenario(
            tmp_path,
            _quarter_car_vehicle(fmus["quarter_car"]),
            contact={"law": "linear", "stiffness": KC},
            # the same master for both: the Python loop (FMI 3.0 is not in the compiled
            # driver, which equals the Python loop to round-off only: tests/cosim/test_driver.py)
            coupling={"scheme": "implicit", "acceleration": "newton", "driver": "python"},
        )
        outcome, runs[version] = _run(data, tmp_path / version)
        assert outcome.error is None
    res = runs["3.0"]
    assert res["scheme"] == "implicit"
    ref = _quarter_car_ode(res["time"])
    err_mid = _relative_error(res["observation/midspan/displacement"], ref["midspan"])
    err_wheel = _relative_error(res["contact/wheel_z"][:, 0], ref["wheel_z"])
    logging.getLogger(__name__).info("FMI 3.0 quarter car: midspan %.3g, hub %.3g",
                                     err_mid, err_wheel)
    assert err_mid < 0.01 and err_wheel < 0.01, (err_mid, err_wheel)
    # Same Python arithmetic behind both FMI versions and the same master: the FMI version
    # must not change a single bit of the run.
    for key in ("observation/midspan/displacement", "contact/wheel_z", "contact/force",
                "coupling/iterations"):
        np.testing.assert_array_equal(res[key], runs["2.0"][key], err_msg=key)


@pytest.mark.parametrize(
    ("parameter", "message"),
    [
        ("nan_after", r"QuarterCar3.fmu: output 'hub.z' = nan at t = 0.1\d* s is not finite"),
        # pythonfmu3 turns a do_step that returns False into fmi3Discard; the FMU's logged
        # message follows.
        ("fail_after", r"QuarterCar3.fmu: fmi3DoStep at t = 0.1 s returned discard \(2\): "
                       r"doStep at t = 0.1: hub solver diverged"),
        ("terminate_after", r"QuarterCar3.fmu: fmi3DoStep at t = 0.1 s asked to terminate"),
    ],
)
def test_fmi3_bad_output_or_failing_step_stops_the_run_and_keeps_results(
    pythonfmu3_fmus: dict[str, Path], tmp_path: Path, parameter: str, message: str
) -> None:
    _assert_fails_at_0_1_s_keeping_results(pythonfmu3_fmus["quarter_car"], tmp_path, parameter,
                                           message)  # fmt: skip


def test_fmi3_fmu_without_state_runs_explicitly(
    pythonfmu3_fmus: dict[str, Path], tmp_path: Path
) -> None:
    data = _scenario(
        tmp_path,
        _quarter_car_vehicle(pythonfmu3_fmus["quarter_car_no_state"]),
        contact={"law": "linear", "stiffness": KC},
    )
    data["integrator"]["end_time"] = 0.05
    outcome, res = _run(data, tmp_path / "run")
    assert outcome.error is None and res["scheme"] == "gauss-seidel"
