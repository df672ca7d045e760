"""Verification of the coupling.

(a) the implicit co-simulation solves the same discrete equations as the monolithic reference
    (cosim.monolithic), for every acceleration, on the quick case (modal bridge), a 2-car
    case over a 2-span continuous beam (full-order bridge) and a 2-car case entering the
    3-block frame viaduct of the reference scenario (modal bridge, random irregularity);
(b) a 1-car train over a simply supported beam against an independent ODE solution
    (analytic beam modes + the train's own matrices, scipy solve_ivp);
(c) a bump that lifts wheels: contact loss recorded, force never negative, contact regained;
(d) the quick scenario through the CLI: run folder and JSON summary;
(e) a run that fails mid-way keeps its completed steps and the CLI names time, wheel, residual.
"""

from __future__ import annotations

import json
import math
import tomllib
from pathlib import Path

import h5py
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from cosim.cli import main
from cosim.monolithic import run_monolithic
from cosim.runner import run_scenario
from cosim.scenario import Scenario, parse_scenario

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
QUICK = SCENARIOS / "quick.toml"
ACCELERATIONS = ("constant", "aitken", "iqn-ils", "newton")

# Tight coupling tolerances: at convergence the co-simulation differs from the monolithic
# solution by the tolerance only, so 1e-6 relative can be asked of it (the defaults, 1e-3 N
# absolute per wheel, accumulate to ~1e-6 relative in the accelerations over a run).
TIGHT = {
    "force_abs": 1e-7,
    "force_rel": 1e-13,
    "displacement_abs": 1e-15,
    "displacement_rel": 1e-12,
}


def quick_data() -> dict:
    return tomllib.loads(QUICK.read_text())


def scenario(data: dict, label: str = "test") -> Scenario:
    return parse_scenario(data, label, base_dir=SCENARIOS)


def read(results: Path, names) -> dict:
    with h5py.File(results, "r") as f:
        return {
            "status": str(f.attrs["status"]),
            "force": f["contact/force"][()],
            "penetration": f["contact/penetration"][()],
            "acceleration": np.stack(
                [f[f"observation/{n}/acceleration"][()] for n in names], axis=1
            ),
            "displacement": np.stack(
                [f[f"observation/{n}/displacement"][()] for n in names], axis=1
            ),
            "iterations": f["coupling/iterations"][1:],
            "loss_events": f["contact/loss_events"][()],
            "time": f["time"][()],
        }


def rel_diff(a: np.ndarray, b: np.ndarray) -> float:
    """Largest difference relative to the largest magnitude of the reference ``b``."""
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


# --------------------------------------------------------------------------- (a)


def _quick_case() -> dict:
    data = quick_data()
    data["integrator"]["end_time"] = 0.45  # the first car is on the span from 0.167 s
    return data


def _continuous_case() -> dict:
    """2 cars over a 2 x 15 m continuous beam, full-order bridge, a cosine rail wave."""
    data = quick_data()
    data["bridge"] = {
        "kind": "continuous",
        "spans": [15.0, 15.0],
        "EI": 5.0e10,
        "mass_per_length": 1.5e4,
        "elements_per_span": 12,
        "damping_ratio": 0.02,
        "solver": "full",
        "rayleigh_frequencies_hz": [5.0, 50.0],
    }
    data["observation"] = [{"name": "span1", "x": 7.5}, {"name": "support", "x": 14.0}]
    # 20 um: well below the static contact compression (~50 um), so no wheel lifts off
    data["track"]["irregularity"] = {"kind": "wave", "wavelength": 5.0, "amplitude": 2e-5}
    data["integrator"]["end_time"] = 0.45
    return data


def _viaduct_case() -> dict:
    """2 cars onto the 3-block frame viaduct (reference scenario), its first 40 modes."""
    data = tomllib.loads((SCENARIOS / "shinkansen-viaduct-direct.toml").read_text())
    data["vehicle"]["cars"] = 2
    data["bridge"]["modes"] = {"max_modes": 40}  # ~28 Hz; enough to exercise the coupling
    data["motion"]["start_position"] = -22.0  # rails (with transitions) start at -20 m
    data["integrator"]["end_time"] = 0.35  # the first axle reaches the first block's deck
    data["output"] = {"mcap": False, "report": False}
    return data


CASES = {
    "quick-modal": _quick_case,
    "continuous-full": _continuous_case,
    "viaduct-modal": _viaduct_case,
}


@pytest.fixture(scope="module", params=list(CASES))
def case(request):
    data = CASES[request.param]()
    # the full-order case exercises the sparse (SuperLU) path, the modal ones the dense one
    dense = request.param != "continuous-full"
    mono = run_monolithic(scenario(data, request.param), dense=dense)
    return request.param, data, mono


@pytest.mark.parametrize("acceleration", ACCELERATIONS)
def test_implicit_cosim_equals_monolithic(case, acceleration, tmp_path):
    name, data, mono = case
    data = json.loads(json.dumps(data))
    data["coupling"] = {
        "acceleration": acceleration,
        "max_iterations": 400,
        "tolerance": TIGHT,
    }
    assert_cosim_equals_monolithic(scenario(data, f"{name}-{acceleration}"), mono, tmp_path)


def assert_cosim_equals_monolithic(s: Scenario, mono: dict, tmp_path: Path) -> None:
    """The co-simulation of ``s`` has the monolithic solution's ``mono`` forces and bridge
    accelerations within 1e-6, on a case that exercises the coupling."""
    outcome = run_scenario(s, tmp_path, report=False)
    assert outcome.error is None
    got = read(outcome.results, mono["point_names"])
    assert got["force"].shape == mono["force"].shape
    # the case must exercise the coupling: forces and bridge motion depart from rest. No wheel
    # may lift off: the landing step of a wheel in flight hangs on round-off (a penetration of
    # +-1e-15 m either side of zero), so two exact solvers part there (a few % in the forces)
    assert np.ptp(mono["force"]) > 100.0
    assert np.min(mono["force"]) > 0.0
    assert np.max(np.abs(mono["acceleration"])) > 1e-3
    assert rel_diff(got["force"], mono["force"]) < 1e-6
    assert rel_diff(got["acceleration"], mono["acceleration"]) < 1e-6


# --------------------------------------------------------------------------- (b)

# Reference car geometry (shinkansen-case.md, Table 1): car half length c = 12.5 m, half bogie
# spacing x1 = 8.75 m, half wheelbase x2 = 1.25 m, so the axles sit c - x1 -+ x2 and
# c + x1 -+ x2 behind the car front.
C_HALF, X1, X2 = 12.5, 8.75, 1.25
AXLE_OFFSETS = np.array([C_HALF - X1 - X2, C_HALF - X1 + X2, C_HALF + X1 - X2, C_HALF + X1 + X2])
K_CONTACT = 1.0e9  # N/m, linear penalty (the order of the reference's 1.1e9 N/m)


def _one_car_case(dt: float) -> dict:
    data = quick_data()
    data["vehicle"]["cars"] = 1
    data["contact"] = {"law": "linear", "stiffness": K_CONTACT}
    data["integrator"].update(dt=dt, end_time=0.8, alpha=-0.05)
    return data


def _independent_solution(data: dict, t_eval: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Midspan deflection and wheel forces from analytic modes + the train's own matrices.

    Simply supported Euler-Bernoulli beam: phi_n(x) = sqrt(2/(m L)) sin(n pi x / L),
    omega_n = (n pi / L)^2 sqrt(EI/m) (e.g. Fryba, Vibration of solids and structures under
    moving loads, 1972, ch. 1), modal damping zeta, the modes below the scenario's cut-off.
    The car: M u'' + C u' + K u = B (F - F0) with the FMU's exported matrices; wheel
    contact displacement B^T u; contact F = k max(F0/k + w(x) - B^T u, 0), w = 0 off the span.
    """
    from train_fmu.build import build_fmu
    from train_fmu.matrices import train_matrices

    mats = train_matrices(build_fmu(1), {"alpha": data["integrator"]["alpha"]})
    b = data["bridge"]
    L, EI, m, zeta = b["span"], b["EI"], b["mass_per_length"], b["damping_ratio"]
    n = np.arange(1, 50)
    omega = (n * math.pi / L) ** 2 * math.sqrt(EI / m)
    n = n[omega <= 2 * math.pi * b["modes"]["cutoff_hz"]]
    omega = omega[: n.size]
    offsets = np.repeat(AXLE_OFFSETS, 2)  # left and right wheel of each wheelset
    x0, speed = data["motion"]["start_position"], data["motion"]["speed"]
    Minv = np.linalg.inv(mats.M)
    nt, nm = mats.M.shape[0], n.size
    F0 = mats.F0

    def shapes(x):
        on = (x >= 0.0) & (x <= L)
        modes = math.sqrt(2 / (m * L)) * np.sin(np.outer(x, n) * math.pi / L)
        return np.where(on[:, None], modes, 0.0)

    def forces(t, y):
        phi = shapes(x0 + speed * t - offsets)
        w = phi @ y[nt : nt + nm]
        delta = F0 / K_CONTACT + w - mats.B.T @ y[:nt]
        return K_CONTACT * np.maximum(delta, 0.0), phi

    def rhs(t, y):
        u, q = y[:nt], y[nt : nt + nm]
        v, qd = y[nt + nm : 2 * nt + nm], y[2 * nt + nm :]
        F, phi = forces(t, y)
        a_t = Minv @ (mats.B @ (F - F0) - mats.C @ v - mats.K @ u)
        a_q = -2 * zeta * omega * qd - omega**2 * q - phi.T @ F
        return np.concatenate([v, qd, a_t, a_q])

    sol = solve_ivp(
        rhs, (0.0, t_eval[-1]), np.zeros(2 * (nt + nm)), method="DOP853",
        t_eval=t_eval, rtol=1e-10, atol=1e-13, max_step=2e-4,
    )
    assert sol.success, sol.message
    mid = math.sqrt(2 / (m * L)) * np.sin(n * math.pi / 2)
    F = np.array([forces(t, y)[0] for t, y in zip(sol.t, sol.y.T, strict=True)])
    return sol.y[nt : nt + nm].T @ mid, F


def test_one_car_over_simple_beam_matches_independent_ode(tmp_path):
    """Deflection peak within 1 %, 40 Hz low-passed wheel forces within 2 % at dt = 0.25 ms.

    Where the tolerances come from: the time discretisation. Entering and leaving the span
    the wheel meets a slope kink of the deflected beam, which kicks the wheelset-on-contact
    mode (sqrt(2 k / m_wheelset) ~ 168 Hz); the co-simulation places that kick only to within
    one step, so the raw force history converges slowly (measured: 155 %, 65 %, 25 % max
    error at dt = 1, 0.5, 0.25 ms). Below the wheel mode (the 40 Hz low-pass of the reference
    report) HHT-alpha's second order shows: 15 % at 0.5 ms, 1 % at 0.25 ms. The quasi-static
    midspan deflection peak agrees to ~1e-5. The test asks for the 0.25 ms figures and for the
    filtered error to fall at least 4-fold (second order) when dt halves.
    """
    from scipy.signal import butter, sosfiltfilt

    runs = {}
    for dt in (5e-4, 2.5e-4):
        data = _one_car_case(dt)
        out = run_scenario(scenario(data, f"one-car-{dt}"), tmp_path / f"{dt}", report=False)
        assert out.error is None
        runs[dt] = read(out.results, ["midspan"])
    fine = runs[2.5e-4]
    w_ref, F_ref = _independent_solution(_one_car_case(2.5e-4), fine["time"])
    errors = {}
    for dt, got, stride in ((5e-4, runs[5e-4], 2), (2.5e-4, fine, 1)):
        w = got["displacement"][:, 0]
        peak_err = abs(w.min() - w_ref.min()) / abs(w_ref.min())
        sos = butter(4, 40.0, fs=1.0 / dt, output="sos")
        ref = sosfiltfilt(sos, F_ref[::stride] - F_ref[0], axis=0)
        sim = sosfiltfilt(sos, got["force"] - got["force"][0], axis=0)
        errors[dt] = (peak_err, rel_diff(sim, ref))
    assert errors[2.5e-4][0] < 0.01, errors
    assert errors[5e-4][0] < 0.01, errors
    assert errors[2.5e-4][1] < 0.02, errors
    assert errors[2.5e-4][1] < errors[5e-4][1] / 4.0, errors


# --------------------------------------------------------------------------- (c)


BUMP_HEIGHT = 1e-3


def test_bump_lifts_wheels_and_contact_is_regained(tmp_path):
    data = quick_data()
    # a 1 mm, 1 m cosine bump at midspan: at 75 m/s a 75 Hz pulse; a wheel following it would
    # need (2 pi 75)^2 * 0.5 mm ~ 110 m/s^2 downwards, far beyond what the static load (g) and
    # the suspension can give, so it flies over the bump and lands again
    data["track"]["irregularity"] = {
        "kind": "bump", "position": 12.0, "length": 1.0, "height": BUMP_HEIGHT
    }
    data["integrator"]["end_time"] = 1.2
    out = run_scenario(scenario(data, "bump"), tmp_path, report=False)
    assert out.error is None
    got = read(out.results, ["midspan"])
    events = got["loss_events"]
    assert events.shape[0] > 0
    assert np.all(got["force"] >= 0.0)
    assert np.all(events["duration"] > 0.0)
    assert np.all(events["time"] + events["duration"] < got["time"][-1])  # every loss closed
    assert np.all(got["force"][-1] > 0.0)


# --------------------------------------------------------------------------- (d), (e)


def test_cli_run_quick_writes_run_folder_and_json(tmp_path, capsys):
    code = main(["run", str(QUICK), "--out", str(tmp_path), "--json", "--quiet"])
    assert code == 0
    for name in ("results.h5", "report.md", "summary.json"):
        assert (tmp_path / name).is_file()
    summary = json.loads(capsys.readouterr().out)
    for key in ("steps", "mean_iterations", "wall_time_s", "contact_loss_count"):
        assert key in summary
    assert summary["steps"] > 0 and summary["mean_iterations"] >= 1
    assert set(summary["points"]) == {"midspan", "quarter"}
    for point in summary["points"].values():
        assert point["max_abs_gal"] > 0 and point["rms_gal"] > 0
        assert isinstance(point["dominant_frequencies_hz"], list)


def test_failed_run_keeps_completed_steps_and_cli_names_the_failure(tmp_path, capsys):
    text = QUICK.read_text().replace('end_time = "auto"', "end_time = 0.4")
    # one iteration cannot meet the tolerance once a wheel is on the span (t > 0.167 s)
    text += "\n[coupling]\nmax_iterations = 1\n"
    path = tmp_path / "failing.toml"
    path.write_text(text)
    code = main(["run", str(path), "--out", str(tmp_path / "run"), "--json", "--quiet"])
    assert code == 1
    err = capsys.readouterr().err
    assert "did not converge" in err and "t = " in err and "wheel" in err and "residual" in err
    with h5py.File(tmp_path / "run" / "results.h5", "r") as f:
        status = str(f.attrs["status"])
        completed = int(f.attrs["steps_completed"])
        assert f["time"].shape[0] == completed + 1
    assert status.startswith("failed at step") and "did not converge" in status
    assert 100 < completed < 400


def test_converged_forces_are_never_negative_at_a_coarse_step(tmp_path):
    """Regression: unprojected iterates converged at F ~ -1e-17 N for a wheel in a gap and the
    contact-loss recorder aborted the run (ImplicitScheme now projects onto F >= 0)."""
    data = quick_data()
    data["track"]["irregularity"] = {
        "kind": "bump", "position": 12.0, "length": 1.0, "height": BUMP_HEIGHT
    }
    data["integrator"]["dt"] = 0.01  # the coarse step of the source: many losses
    data["integrator"]["allow_coarse_step"] = True  # refused otherwise (cosim.preflight)
    # the coarse step's forces reach 10x static: the divergence guard would stop the run
    data["coupling"] = {"acceleration": "aitken", "guard": {"max_force_ratio": 1000.0}}
    out = run_scenario(scenario(data, "coarse-bump"), tmp_path, report=False)
    assert out.error is None, out.error
    assert np.all(read(out.results, ["midspan"])["force"] >= 0.0)
