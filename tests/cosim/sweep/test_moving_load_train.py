"""Moving-load trains (``vehicle.kind = "moving-load"``) through the whole run path.

References, independent of the project's stepper:
- Fryba, *Vibration of Solids and Structures under Moving Loads* (1972), eq. 1.30: the series
  solution of one constant force crossing a simply supported Euler-Bernoulli beam (undamped).
- A modal solution written here: the analytic sine modes of the simply supported beam,
  q_j'' + 2 zeta w_j q_j' + w_j^2 q_j = (2 / (mu L)) sum_k F_k sin(j pi x_k(t) / L), each
  integrated by scipy's DOP853 (solve_ivp) at tight tolerances, for a whole HSLM-A1 train.
- The resonance speeds of a train of regularly spaced coaches, v_i = f0 D / i (EN 1991-2,
  6.4.6.2 and E.1: D the coach length): the excitation period D / v equals i periods of f0.
"""

from __future__ import annotations

import math
from pathlib import Path

import h5py
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from cosim.errors import ScenarioError
from cosim.moving_load import HSLM_A, HSLM_B_FORCE, hslm_a, hslm_b
from cosim.runner import run_scenario
from cosim.scenario import parse_scenario
from tests.closed_forms import fryba_deflection

L, MU, F0 = 20.0, 1.5e4, 4.0  # span m, kg/m, first bending frequency Hz
EI = (2 * F0 * L**2 / math.pi) ** 2 * MU  # f1 = (pi / (2 L^2)) sqrt(EI / mu)  (beam theory)
ZETA = 0.01


def _scenario(tmp: Path, vehicle: dict, speed: float, **extra: object) -> dict:
    data: dict = {
        "name": "ml-beam",
        "bridge": {
            "kind": "simply-supported",
            "span": L,
            "EI": EI,
            "mass_per_length": MU,
            "elements_per_span": 40,
            "damping_ratio": ZETA,
            "modes": {"cutoff_hz": 30.0},
        },
        "track": {"approach_length": 10.0, "exit_length": 10.0, "transition_length": 0.0},
        "vehicle": vehicle,
        "motion": {"start_position": 0.0, "speed": speed},
        "integrator": {"alpha": 0.0, "free_vibration_time": 0.5},
        "observation": [{"name": "mid", "x": L / 2}, {"name": "quarter", "x": L / 4}],
        "output": {"mcap": False, "report": False, "directory": str(tmp)},
    }
    for path, value in extra.items():
        node = data
        *parents, leaf = path.split(".")
        for p in parents:
            node = node.setdefault(p, {})
        node[leaf] = value
    return data


def _run(tmp: Path, data: dict) -> h5py.File:
    scenario = parse_scenario(data, "test", base_dir=tmp)
    outcome = run_scenario(scenario, tmp / f"run-{data['motion']['speed']:g}", report=False)
    assert outcome.error is None and outcome.summary["status"] == "completed"
    return h5py.File(outcome.results, "r")


def test_hslm_a_trains_follow_table_e1() -> None:
    # EN 1991-2 Annex E, Figure E.2: power car (4 axles), end coach (2 + the first shared
    # bogie), N intermediate coaches on N + 1 shared bogies of axle spacing d, D apart.
    for name, (n, coach, d, p_kn) in HSLM_A.items():
        train = hslm_a(name)
        assert train.offsets.size == 2 * 4 + 2 * 2 + 2 * (n + 1), name
        assert np.all(train.loads == p_kn * 1e3)
        np.testing.assert_allclose(train.offsets, train.length - train.offsets[::-1], atol=1e-9)
        shared = train.offsets[6 : 6 + 2 * (n + 1)]
        np.testing.assert_allclose(np.diff(shared)[::2], d)  # axles of one bogie
        np.testing.assert_allclose(np.diff(shared[::2]), coach)  # bogie to bogie


# Published axle files of CALDINTAV (Computational Mechanics Group, Technical University of
# Madrid; github.com/khanh-nguyen-gia/caldintav, caldintav/trains/a01.def .. a10.def): per
# train the number of axles and the last axle's position (m behind the first).
CALDINTAV_AXLES_AND_LENGTH = {
    "HSLM-A1": (50, 397.525), "HSLM-A2": (48, 398.525), "HSLM-A3": (46, 397.525),
    "HSLM-A4": (44, 394.525), "HSLM-A5": (42, 389.525), "HSLM-A6": (40, 382.525),
    "HSLM-A7": (40, 397.525), "HSLM-A8": (38, 387.525), "HSLM-A9": (36, 375.525),
    "HSLM-A10": (36, 388.525),
}  # fmt: skip
# The same files' first eight axles of HSLM-A1 (d = 2 m) and HSLM-A2 (d = 3.5 m): power car,
# the end coach's outer bogie (spacing d), the first shared bogie.
CALDINTAV_FIRST_AXLES = {
    "HSLM-A1": (0.0, 3.0, 14.0, 17.0, 20.525, 22.525, 35.7625, 37.7625),
    "HSLM-A2": (0.0, 3.0, 14.0, 17.0, 20.525, 24.025, 36.0125, 39.5125),
}


def test_hslm_a_composition_matches_published_axle_files() -> None:
    for name, (count, length) in CALDINTAV_AXLES_AND_LENGTH.items():
        train = hslm_a(name)
        assert train.offsets.size == count, name
        assert train.length == pytest.approx(length, abs=1e-9), name
    for name, first in CALDINTAV_FIRST_AXLES.items():
        np.testing.assert_allclose(hslm_a(name).offsets[:8], first, atol=1e-9)


def test_hslm_a_composition_matches_axle_gaps() -> None:
    # An independent construction of Figure E.2 from axle-to-axle gaps (the form TrainLoad,
    # github.com/michalzeg/TrainLoad, HSLMABuilder.ts, uses for the front half): power car
    # 3, 11, 3; 3.525 to the end coach; its outer bogie d; D - 1.5 d - 3.525 / 2 to the first
    # shared bogie; then (d, D - d) per intermediate coach; the rear the mirror image.
    for name, (n, coach, d, _) in HSLM_A.items():
        front = [3.0, 11.0, 3.0, 3.525, d, coach - 1.5 * d - 3.525 / 2]
        gaps = front + [d, coach - d] * n + [d] + front[::-1]
        expected = np.concatenate(([0.0], np.cumsum(gaps)))
        np.testing.assert_allclose(hslm_a(name).offsets, expected, atol=1e-9, err_msg=name)


def test_hslm_b_is_n_forces_of_170_kn_at_d() -> None:
    # EN 1991-2:2003, E.1(2): N point forces of 170 kN at uniform spacing d.
    train = hslm_b(12, 3.25)
    assert train.offsets.size == 12 and np.all(train.loads == 170.0e3)
    np.testing.assert_allclose(np.diff(train.offsets), 3.25)
    assert train.offsets[0] == 0.0 and HSLM_B_FORCE == 170.0e3


def test_single_axle_matches_fryba(tmp_path: Path) -> None:
    (tmp_path / "axle.csv").write_text("position,load\n0.0,1.0e5\n")
    speed = 50.0
    data = _scenario(
        tmp_path,
        {"kind": "moving-load", "train": "csv", "path": "axle.csv"},
        speed,
        **{"bridge.damping_ratio": 0.0, "bridge.modes": {"cutoff_hz": 200.0},
           "integrator.dt": 1e-3},
    )  # fmt: skip
    with _run(tmp_path, data) as f:
        t = f["time"][()]
        on = t <= L / speed
        for name, x in (("mid", L / 2), ("quarter", L / 4)):
            w = f[f"observation/{name}/displacement"][()][on]
            # +z up, the load pushes down
            exact = -fryba_deflection(x, t[on], 1.0e5, speed, L, EI, MU)
            # the bridge_solver tests bound the same stepper by 1 % of the peak (dt = 1 ms)
            assert np.abs(w - exact).max() < 0.01 * np.abs(exact).max(), name


def modal_train_response(
    offsets: np.ndarray,
    loads: np.ndarray,
    speed: float,
    t: np.ndarray,
    n_modes: int,
    *,
    span: float = L,
    ei: float = EI,
    mu: float = MU,
) -> dict[str, np.ndarray]:
    """Acceleration at midspan and quarter span of the analytic modal model (see the module
    docstring) of a beam of ``span``, ``ei``, ``mu``, the front axle at x = 0 at t = 0, loads
    downwards."""
    j = np.arange(1, n_modes + 1)
    omega = (j * math.pi / span) ** 2 * math.sqrt(ei / mu)

    def modal_load(time: float) -> np.ndarray:
        x = speed * time - offsets
        on = (x >= 0.0) & (x <= span)
        return (2.0 / (mu * span)) * (-loads[on]) @ np.sin(np.outer(x[on], j) * math.pi / span)

    def rhs(time: float, y: np.ndarray) -> np.ndarray:
        q, v = y[:n_modes], y[n_modes:]
        return np.concatenate((v, modal_load(time) - 2 * ZETA * omega * v - omega**2 * q))

    sol = solve_ivp(
        rhs, (0.0, t[-1]), np.zeros(2 * n_modes), method="DOP853", t_eval=t,
        rtol=1e-10, atol=1e-14, max_step=2e-3,
    )  # fmt: skip
    q, v = sol.y[:n_modes], sol.y[n_modes:]
    acc = np.array([modal_load(s) for s in t]).T - 2 * ZETA * omega[:, None] * v
    acc -= omega[:, None] ** 2 * q
    return {
        name: np.sin(j * math.pi * x / span) @ acc
        for name, x in (("mid", span / 2), ("quarter", span / 4))
    }


@pytest.mark.parametrize("ratio", [1.0, 0.8])  # at the first resonance v = f0 D, and away
def test_hslm_a1_matches_independent_modal_solution(tmp_path: Path, ratio: float) -> None:
    coach = HSLM_A["HSLM-A1"][1]
    speed = ratio * F0 * coach
    data = _scenario(
        tmp_path, {"kind": "moving-load", "train": "HSLM-A1"}, speed, **{"integrator.dt": 1e-3}
    )
    train = hslm_a("HSLM-A1")
    with _run(tmp_path, data) as f:
        t = f["time"][()]
        # modes to the 30 Hz cut-off: f_j = j^2 f0 = 4 and 16 Hz (beam theory)
        ref = modal_train_response(train.offsets, train.loads, speed, t, n_modes=2)
        # Midspan, where the second mode has its node: the first mode's response alone. (At
        # the quarter point the 16 Hz mode runs ~130 cycles, where the stepper's period error
        # (w dt)^2 / 12 = 8e-4 drifts it by 0.7 rad: a pointwise comparison says nothing.)
        for name in ("mid",):
            a = f[f"observation/{name}/acceleration"][()]
            peak = np.abs(ref[name]).max()
            # Error budget: HHT (alpha = 0) at dt = 1/300 s has the period error
            # (w dt)^2 / 12 = 4e-4 on the first mode, 5e-3 on the second, and samples the
            # loads at the step ends; FE modes of 40 Hermite elements are exact to 1e-6.
            assert np.abs(a - ref[name]).max() < 0.02 * peak, name
            assert np.abs(a).max() == pytest.approx(peak, rel=0.01), name


def test_resonance_peak_is_at_f0_d(tmp_path: Path) -> None:
    coach = HSLM_A["HSLM-A1"][1]
    v_res = F0 * coach  # i = 1
    peaks = {}
    for ratio in (0.9, 0.95, 1.0, 1.05, 1.1):
        data = _scenario(tmp_path, {"kind": "moving-load", "train": "HSLM-A1"}, ratio * v_res)
        with _run(tmp_path, data) as f:
            peaks[ratio] = np.abs(f["observation/mid/acceleration"][()]).max()
    assert max(peaks, key=peaks.get) == 1.0, peaks


# A short simply supported span, the case of HSLM-B (L < 7 m, EN 1991-2 Table 6.4): L = 5 m,
# f1 = 15 Hz; its second mode (f2 = 4 f1 = 60 Hz) has a node at midspan, the third (135 Hz)
# is above the 100 Hz cut-off of the runs.
L_B, MU_B, F0_B = 5.0, 1.0e4, 15.0
EI_B = (2 * F0_B * L_B**2 / math.pi) ** 2 * MU_B  # f1 = (pi / (2 L^2)) sqrt(EI / mu)
HSLM_B_CASE = {"span": L_B, "forces": 10, "spacing": 3.0}  # N and d: the test's choice


def _hslm_b_scenario(tmp: Path, speed: float, **extra: object) -> dict:
    settings: dict = {
        "bridge.span": L_B, "bridge.EI": EI_B, "bridge.mass_per_length": MU_B,
        "bridge.modes": {"cutoff_hz": 100.0}, "integrator.dt": 2e-4,
        "observation": [{"name": "mid", "x": L_B / 2}, {"name": "quarter", "x": L_B / 4}],
    }  # fmt: skip
    settings.update(extra)
    vehicle = {"kind": "moving-load", "train": "HSLM-B", "hslm_b": HSLM_B_CASE}
    return _scenario(tmp, vehicle, speed, **settings)


@pytest.mark.parametrize("ratio", [1.0, 0.8])  # at the resonance v = f0 d, and away from it
def test_hslm_b_matches_independent_modal_solution(tmp_path: Path, ratio: float) -> None:
    speed = ratio * F0_B * HSLM_B_CASE["spacing"]  # a force every period of f0 at ratio 1
    train = hslm_b(HSLM_B_CASE["forces"], HSLM_B_CASE["spacing"])
    with _run(tmp_path, _hslm_b_scenario(tmp_path, speed)) as f:
        t = f["time"][()]
        ref = modal_train_response(
            train.offsets, train.loads, speed, t, n_modes=2, span=L_B, ei=EI_B, mu=MU_B
        )
        a = f["observation/mid/acceleration"][()]
    peak = np.abs(ref["mid"]).max()
    # Error budget: HHT (alpha = 0) at dt = 0.2 ms has the period error (w dt)^2 / 12 = 3e-5
    # on the 15 Hz mode: a phase drift of 0.005 rad over the ~25 cycles of the record; the
    # loads move 9 mm per step; 40 Hermite elements give f1 to 1e-6.
    assert np.abs(a - ref["mid"]).max() < 0.02 * peak
    assert np.abs(a).max() == pytest.approx(peak, rel=0.01)


def test_hslm_b_span_must_be_the_bridge_span(tmp_path: Path) -> None:
    data = _hslm_b_scenario(tmp_path, 40.0, **{"bridge.span": 6.0})
    with pytest.raises(ScenarioError, match=r"vehicle\.hslm_b\.span"):
        parse_scenario(data, "s.toml", base_dir=tmp_path)


@pytest.mark.parametrize(
    ("hslm_b_value", "needle"),
    [
        (None, "hslm_b"),  # train = "HSLM-B" without its N and d
        ({"span": 7.0, "forces": 10, "spacing": 3.0}, "vehicle.hslm_b.span"),  # L < 7 m only
        ({"span": 5.0, "forces": 0, "spacing": 3.0}, "vehicle.hslm_b.forces"),
        ({"span": 5.0, "forces": 10, "spacing": -1.0}, "vehicle.hslm_b.spacing"),
    ],
)
def test_bad_hslm_b_names_the_field(tmp_path: Path, hslm_b_value: object, needle: str) -> None:
    data = _hslm_b_scenario(tmp_path, 40.0)
    data["vehicle"]["hslm_b"] = hslm_b_value
    if hslm_b_value is None:
        del data["vehicle"]["hslm_b"]
    with pytest.raises(ScenarioError) as info:
        parse_scenario(data, "s.toml", base_dir=tmp_path)
    assert needle in str(info.value)


def test_hslm_b_settings_only_with_hslm_b(tmp_path: Path) -> None:
    vehicle = {"kind": "moving-load", "train": "HSLM-A1", "hslm_b": HSLM_B_CASE}
    with pytest.raises(ScenarioError, match="hslm_b"):
        parse_scenario(_scenario(tmp_path, vehicle, 50.0), "s.toml", base_dir=tmp_path)


def test_static_reference_is_the_beam_formula(tmp_path: Path) -> None:
    # One axle of P at midspan: P L^3 / (48 EI) (beam theory), the static reference the
    # dynamic factor divides by.
    (tmp_path / "axle.csv").write_text("position,load\n0.0,2.0e5\n")
    data = _scenario(tmp_path, {"kind": "moving-load", "train": "csv", "path": "axle.csv"}, 40.0)
    with _run(tmp_path, data) as f:
        static = f["observation/mid/static_displacement"][()]
    assert -static.min() == pytest.approx(2.0e5 * L**3 / (48 * EI), rel=1e-3)


def test_default_time_step_comes_from_the_cutoff(tmp_path: Path) -> None:
    data = _scenario(tmp_path, {"kind": "moving-load", "train": "HSLM-A5"}, 60.0)
    with _run(tmp_path, data) as f:
        assert float(f.attrs["dt"]) == pytest.approx(1.0 / (10 * 30.0))


@pytest.mark.parametrize(
    ("csv_text", "needle"),
    [
        ("x,load\n0,1\n", "position,load"),
        ("position,load\n0,1e5\n-1,1e5\n", "row 3"),
        ("position,load\n0,-5\n", "must be > 0"),
        ("position,load\n0,abc\n", "not two numbers"),
    ],
)
def test_bad_train_csv_names_file_and_row(tmp_path: Path, csv_text: str, needle: str) -> None:
    (tmp_path / "t.csv").write_text(csv_text)
    data = _scenario(tmp_path, {"kind": "moving-load", "train": "csv", "path": "t.csv"}, 50.0)
    with pytest.raises(ScenarioError) as info:
        parse_scenario(data, "s.toml", base_dir=tmp_path)
    assert "vehicle.path" in str(info.value) and needle in str(info.value)


def test_csv_train_needs_path(tmp_path: Path) -> None:
    data = _scenario(tmp_path, {"kind": "moving-load", "train": "csv"}, 50.0)
    with pytest.raises(ScenarioError, match="vehicle"):
        parse_scenario(data, "s.toml", base_dir=tmp_path)
