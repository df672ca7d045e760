"""IQN-ILS on a contact step like the slab-track reference's at dt = 2 ms (issue 13).

The step's interface problem is the fixed point ``F = max(0, k (d_free - G F))`` (linear
sides, linearised-Hertz law, a contact cannot pull): ``G`` is each wheel's step compliance
plus, for the lead bogie on the flexible rail of the track, the rail's flexibility. The
numbers are those of the slab-track reference at t = 0.816 s with dt = 2 ms, rounded: unsprung
compliance 1.12e-9 m/N over one step, rail flexibility 1.77e-9 / 1.05e-9 m/N under the two
lead axles, contact stiffness 1.1e9 N/m (loop gain rho(dh/dF) = 3.2), the forces the step
converges to, and the loop's linear predictor, which put the fourth wheel's force at 0. The
answer is known by construction (``d_free`` is made from it); its linear algebra is checked
independently below.

Real evaluations carry round-off: in the 16-car run the converged wheels' residuals scatter
by 1e-10 N on 6e4 N forces (2e-15 relative, about 8 ulps); the model adds that much noise.
The earlier filter (QR1, 1e-10) let the least squares fit that noise with nearly cancelling
combinations of the first iterations' columns, so that the update carried 1e-3-1e-2 N of noise
and the step stalled above the 1e-3 N tolerance for 50 iterations in the 16-car run.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cosim.coupling.accel import IQNILSAcceleration
from cosim.coupling.accel.iqn_ils import filtered_least_squares, qr2_columns

QUICK = Path(__file__).resolve().parents[2] / "scenarios" / "quick.toml"
K = 1.1e9  # N/m, linearised Hertz at the static wheel load
ABS_TOL, REL_TOL = 1e-3, 1e-9  # the scenario's default force tolerance (N, -)
MAX_ITERATIONS = 50  # the scenario's default
ROUND_OFF = 2e-15  # relative scatter of the 16-car run's evaluations (1e-10 N on 6e4 N)

# forces the step converges to (N) and the predictor's guess for them: the lead bogie's
# fourth wheel predicted at 0 (a contact that opens in the predictor and in iteration 2)
ANSWER = np.array([62088, 51600, 40442, 27309, 53346, 53262, 53403, 44236,
                   56329, 51261, 57718, 44330, 63235, 51319, 45488, 54355.0])  # fmt: skip
GUESS = np.array([72877, 53892, 25390, 0, 52252, 60097, 55734, 42941,
                  52497, 52231, 59700, 42931, 63402, 48661, 44181, 58543.0])  # fmt: skip


# one car's step compliance on rigid track (two axles, left/right wheels), m/N
CAR = np.array(
    [[1.121, 0.01449, 3.6e-4, -3.7e-4],
     [0.01449, 1.121, -3.7e-4, 3.6e-4],
     [3.6e-4, -3.7e-4, 1.121, 0.01449],
     [-3.7e-4, 3.6e-4, 0.01449, 1.121]]
) * 1e-9  # fmt: skip


def _flexibility() -> np.ndarray:
    """Step flexibility of 4 cars x 4 wheels, the lead bogie on the flexible rail, m/N."""
    G = np.kron(np.eye(4), CAR)
    # the lead bogie on the flexible rail: its axles' rail flexibility, and between them
    G[[0, 1, 2, 3], [0, 1, 2, 3]] += np.array([1.773, 1.773, 1.045, 1.045]) * 1e-9
    G[0, 2] += 2.9e-12
    G[2, 0] += 2.9e-12
    G[1, 3] += 2.9e-12
    G[3, 1] += 2.9e-12
    return G


def _step(accel, noise: float, seed: int) -> int | None:
    """The implicit scheme's iteration of one step (projection onto F >= 0 included);
    the number of evaluations to convergence, None if not within MAX_ITERATIONS."""
    G = _flexibility()
    d_free = ANSWER / K + G @ ANSWER
    rng = np.random.default_rng(seed)
    x = GUESS.copy()
    for iteration in range(1, MAX_ITERATIONS + 1):
        h = np.maximum(K * (d_free - G @ x), 0.0) * (1.0 + noise * rng.standard_normal(x.size))
        if np.all(np.abs(h - x) <= ABS_TOL + REL_TOL * np.abs(h)):
            np.testing.assert_allclose(x, ANSWER, rtol=0, atol=10 * ABS_TOL)
            return iteration
        x = np.maximum(accel.update(x, h), 0.0)
    return None


def test_the_model_is_the_reference_step() -> None:
    # its loop gain is the one measured in the 16-car run (3.21 at t = 0.816 s), and its answer
    # solves the complementarity problem (all contacts closed: F = k (d_free - G F) > 0)
    G = _flexibility()
    assert np.max(np.abs(np.linalg.eigvals(K * G))) == pytest.approx(3.2, abs=0.05)
    d_free = ANSWER / K + G @ ANSWER
    F = np.linalg.solve(np.eye(16) + K * G, K * d_free)  # independent: a dense solve
    np.testing.assert_allclose(F, ANSWER, rtol=1e-12)
    assert np.all(F > 0)


def test_iqn_ils_converges_on_exact_evaluations() -> None:
    iterations = _step(IQNILSAcceleration(), noise=0.0, seed=0)
    assert iterations is not None


@pytest.mark.parametrize("seed", range(12))
def test_round_off_in_the_evaluations_does_not_stall_iqn_ils(seed: int) -> None:
    # Round-off must not change the iteration count by more than one: the filtered least
    # squares is well conditioned, so the update's error stays at the evaluations' own.
    exact = _step(IQNILSAcceleration(), noise=0.0, seed=0)
    noisy = _step(IQNILSAcceleration(), noise=ROUND_OFF, seed=seed)
    assert exact is not None and noisy is not None
    assert abs(noisy - exact) <= 1


def test_qr2_keeps_what_is_new_and_drops_what_is_not() -> None:
    # newest first: [e1, e1 + 1e-3 e2, e2, 1e-6 e1]: the second is 0.1 % new (dropped at
    # 1e-2, kept at 1e-4), the third is new unless the second was kept, the fourth is e1
    V = np.array([[1.0, 1.0, 0.0, 1e-6], [0.0, 1e-3, 1.0, 0.0], [0.0, 0.0, 0.0, 0.0]])
    assert list(qr2_columns(V, 1e-2)) == [0, 2]
    assert list(qr2_columns(V, 1e-4)) == [0, 1]  # then e2 is in the span of the two
    r = np.array([2.0, 3.0, 0.0])
    c, keep = filtered_least_squares(V, r, 1e-2)
    np.testing.assert_allclose(V[:, keep] @ c, -r, atol=1e-12)


def test_the_failure_names_what_to_use() -> None:
    from cosim.coupling.errors import ConvergenceError

    for accel in (IQNILSAcceleration(), IQNILSAcceleration(reuse=5)):
        text = str(ConvergenceError(408, 0.816, 50, 3, 2.6e-3, accel.failure_hint))
        assert "\n" not in text
        assert "coupling.acceleration = 'newton'" in text and "integrator.dt" in text
    assert "coupling.iqn_reuse = 5" in text


# The same reference at t = 1.26 s: three cars' twelve wheels on the flexible rail (rail plus
# wheel flexibility 4.95e-9 m/N: loop gain 5.5), one bogie on rigid track; the forces the
# step converges to (the eighth wheel's 23.9 kN is 4.4 kN below where its contact would open)
# and the predictor's errors.
ANSWER_GAIN = np.array([66431, 70143, 37405, 57716, 60108, 51212, 43464, 23881,
                        49085, 68925, 45332, 43884, 60768, 57727, 73737, 50286.0])  # fmt: skip
GUESS_GAIN = ANSWER_GAIN + np.array([
    -3810, 17, -10747, -4901, -4239, -6747, -7984, -13586,
    -4119, 2183, -6800, -10150, 2212, 447, 6225, -5199.0])  # fmt: skip


def _flexibility_gain() -> np.ndarray:
    on_rail = np.array(
        [[4.95, 0.016, -0.07, 0.0],
         [0.016, 4.95, 0.0, -0.07],
         [-0.07, 0.0, 4.95, 0.016],
         [0.0, -0.07, 0.016, 4.95]]
    ) * 1e-9  # fmt: skip
    G = np.kron(np.eye(4), on_rail)
    G[12:, 12:] = CAR
    return G


def _iterates(accel, G, answer, guess, max_iterations=MAX_ITERATIONS):
    """(iterations to convergence or None, whether a contact opened on the way)."""
    d_free = answer / K + G @ answer
    x, opened = guess.copy(), False
    for iteration in range(1, max_iterations + 1):
        h = np.maximum(K * (d_free - G @ x), 0.0)
        opened |= bool(np.any(h == 0.0))
        if np.all(np.abs(h - x) <= ABS_TOL + REL_TOL * np.abs(h)):
            np.testing.assert_allclose(x, answer, rtol=0, atol=10 * ABS_TOL)
            return iteration, opened
        x = np.maximum(accel.update(x, h), 0.0)
    return None, opened


def test_the_first_iteration_contracts_at_the_slab_tracks_loop_gain() -> None:
    G = _flexibility_gain()
    gain = float(np.max(np.abs(np.linalg.eigvals(K * G))))
    assert gain == pytest.approx(5.5, abs=0.1)  # measured 5.60 in the 16-car run
    # the relaxed first step multiplies the error along the stiffest mode by 1 - w (1 + gain):
    # -2.3 at w = 0.5, where a wheel lifts off the rail in iteration 2 and the secants then
    # mix two branches of the contact law (the 16-car runs at w = 0.5 stop at such steps:
    # slab t = 4.178 s, ballasted 1.466 s), +0.35 at the default 0.1: no contact opens
    assert abs(1 - 0.5 * (1 + gain)) > 1 > abs(1 - IQNILSAcceleration().omega * (1 + gain))
    iterations, opened = _iterates(IQNILSAcceleration(), G, ANSWER_GAIN, GUESS_GAIN)
    assert iterations is not None and not opened
    _, opened = _iterates(IQNILSAcceleration(omega=0.5), G, ANSWER_GAIN, GUESS_GAIN)
    assert opened


def test_a_run_stopped_by_iqn_ils_says_what_to_use(tmp_path) -> None:
    # the quick case with too few iterations for IQN-ILS once a wheel is on the span: the run
    # stops (never "completed", results kept) and its one-line error names the way out
    import cosim

    run = cosim.run(
        QUICK,
        set={
            "integrator.end_time": 0.4,
            "coupling.acceleration": "iqn-ils",
            "coupling.max_iterations": 3,
            "output.mcap": False,
        },
        out=tmp_path / "run",
        report=False,
    )
    assert run.error is not None and run.status.startswith("failed at step")
    text = str(run.error)
    assert "\n" not in text and "did not converge" in text
    assert "coupling.acceleration = 'newton'" in text and "smaller integrator.dt" in text
