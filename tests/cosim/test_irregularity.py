"""Tests of cosim.track irregularity profiles, spectra and measured-profile files."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy import integrate

from cosim.track import (
    CosineWave,
    FraPSD,
    GermanPSD,
    GriddedProfile,
    IrregularityError,
    NoIrregularity,
    bump,
    estimate_psd,
    psd_by_name,
    random_profile,
    read_profile_csv,
)

BAND = {"lambda_min": 1.0, "lambda_max": 100.0}


def _sample(psd, seed: int, **kw) -> GriddedProfile:
    args = {"x_start": -100.0, "x_end": 924.0, **BAND, "seed": seed, **kw}
    return random_profile(psd, **args)


# ---- analytic profiles ------------------------------------------------------------------


def test_no_irregularity_is_zero() -> None:
    r = NoIrregularity()(np.linspace(-10, 10, 7), 1)
    np.testing.assert_array_equal(r, 0.0)


def test_bump_shape() -> None:
    # r = h/2 (1 - cos(2 pi (x - x0)/L)): h at the centre, h/2 at quarter points, 0 outside.
    b = bump(length=2.0, height=1e-3, start=10.0, rails=(1,))
    x = np.array([9.0, 10.0, 10.5, 11.0, 11.5, 12.0, 13.0])
    np.testing.assert_allclose(b(x, 1), [0, 0, 0.5e-3, 1e-3, 0.5e-3, 0, 0], atol=1e-15)
    np.testing.assert_array_equal(b(x, 0), 0.0)  # only the right rail


def test_cosine_wave_mean_and_peak() -> None:
    w = CosineWave(wavelength=4.0, amplitude=2e-4, start=0.0, end=12.0)
    x = np.linspace(0.0, 12.0, 12001)
    r = w(x, np.zeros_like(x, dtype=int))
    assert r.max() == pytest.approx(4e-4)  # peak 2a
    # mean over whole wavelengths of a(1 - cos) is a (trapezoid is exact for periodic data)
    assert integrate.trapezoid(r, x) / 12.0 == pytest.approx(2e-4, rel=1e-9)
    assert w(np.array([-1.0, 13.0]), 0).tolist() == [0.0, 0.0]


def test_cosine_wave_needs_whole_wavelengths() -> None:
    with pytest.raises(IrregularityError, match=r"whole number .* of wavelengths \(4.0 m\)"):
        CosineWave(wavelength=4.0, amplitude=1e-4, start=0.0, end=10.0)


def test_bad_rail_index() -> None:
    with pytest.raises(IrregularityError, match=r"rail index \[2\]: must be 0 or 1"):
        NoIrregularity()(np.zeros(3), np.array([0, 1, 2]))


def test_gridded_interpolation_and_outside() -> None:
    x = np.array([0.0, 1.0, 3.0])
    v = np.array([[0.0, 2.0, 4.0], [1.0, 1.0, -1.0]])
    zero = GriddedProfile(x, v)
    hold = GriddedProfile(x, v, outside="hold")
    q = np.array([-1.0, 0.5, 2.0, 4.0])
    np.testing.assert_allclose(zero(q, 0), [0.0, 1.0, 3.0, 0.0])
    np.testing.assert_allclose(zero(q, 1), [0.0, 1.0, 0.0, 0.0])
    np.testing.assert_allclose(hold(q, 0), [0.0, 1.0, 3.0, 4.0])
    # rails vary per query point (broadcast)
    np.testing.assert_allclose(zero(np.array([0.5, 0.5]), np.array([0, 1])), [1.0, 1.0])


# ---- spectra ----------------------------------------------------------------------------


@pytest.mark.parametrize(
    "psd", [FraPSD(4), FraPSD(6), GermanPSD("low"), GermanPSD("high")], ids=lambda p: p.name
)
def test_closed_form_band_integral_matches_quadrature(psd) -> None:
    lo, hi = 2 * np.pi / 100.0, 2 * np.pi / 1.0
    ref, _ = integrate.quad(psd, lo, hi, limit=200, epsrel=1e-12)
    assert psd.integral(lo, hi) == pytest.approx(ref, rel=1e-9)


def test_fra_formula_units() -> None:
    # At Omega = Omega_c: S = k A_v / (2 Omega_c^2); class 4: 0.25 * 0.5376 cm^2 rad/m
    # = 1.344e-5 m^2 rad/m, / (2 * 0.8245^2) = 9.8853e-6 m^2/(rad/m).
    assert FraPSD(4)(0.8245) == pytest.approx(9.8853e-6, rel=1e-4)


def test_german_formula_units() -> None:
    # At Omega = Omega_c = 0.8246 (>> Omega_r): S = A_v Wc^2 / ((Wc^2 + Wr^2) 2 Wc^2)
    # = 4.032e-7 / (2 * (0.67997 + 0.00042)) = 2.9630e-7 m^2/(rad/m).
    assert GermanPSD("low")(0.8246) == pytest.approx(2.9630e-7, rel=1e-4)


def test_psd_registry() -> None:
    assert psd_by_name("fra-6") == FraPSD(6)
    assert psd_by_name("german-high", scale=0.5) == GermanPSD("high", 0.5)
    with pytest.raises(IrregularityError, match=r"spectrum = 'fra-7': must be one of"):
        psd_by_name("fra-7")
    with pytest.raises(IrregularityError, match=r"FRA track class = 0"):
        FraPSD(0)


# ---- random profiles --------------------------------------------------------------------


def test_same_seed_same_profile_different_seed_different() -> None:
    psd = GermanPSD("low")
    a, b, c = _sample(psd, 7), _sample(psd, 7), _sample(psd, 8)
    np.testing.assert_array_equal(a.values, b.values)
    assert not np.allclose(a.values, c.values)
    # the two rails are independent samples, or the same one on request
    assert not np.allclose(a.values[0], a.values[1])
    same = _sample(psd, 7, rails="identical")
    np.testing.assert_array_equal(same.values[0], same.values[1])
    np.testing.assert_array_equal(same.values[0], a.values[0])


@pytest.mark.parametrize("psd", [FraPSD(4), GermanPSD("high")], ids=lambda p: p.name)
@pytest.mark.parametrize("seed", [0, 1])
def test_variance_equals_band_integral(psd, seed) -> None:
    # Spectral representation with deterministic amplitudes A_k^2/2 = integral of S over cell
    # k and harmonics of the grid period: discrete orthogonality makes the mean square over
    # one period sum_k A_k^2/2 = integral of S over the band for every seed (round-off only).
    p = _sample(psd, seed)
    ref, _ = integrate.quad(psd, 2 * np.pi / 100.0, 2 * np.pi / 1.0, limit=200, epsrel=1e-12)
    v = p.values[:, :-1]  # one period (the last point repeats the first)
    np.testing.assert_allclose(np.mean(v, axis=1), 0.0, atol=1e-12 * np.sqrt(ref))
    np.testing.assert_allclose(np.mean(v**2, axis=1), ref, rtol=1e-9)


def test_fra_class6_smoother_than_class4() -> None:
    # Same seed and band: the profiles differ only by sqrt(A_v6/A_v4), so the variance
    # ratio is exactly the table ratio 0.0339 / 0.5376 = 0.063058.
    v4 = _sample(FraPSD(4), 3).values[:, :-1]
    v6 = _sample(FraPSD(6), 3).values[:, :-1]
    ratio = np.var(v6) / np.var(v4)
    assert ratio == pytest.approx(0.0339 / 0.5376, rel=1e-10)
    assert ratio == pytest.approx(0.063058, rel=1e-4)


@pytest.mark.parametrize("psd", [GermanPSD("low"), FraPSD(4)], ids=lambda p: p.name)
def test_welch_estimate_recovers_psd(psd) -> None:
    """Averaged Welch periodograms over many seeds match S(Omega) at several wavelengths.

    Tolerance: 4 standard errors of the mean (estimated from the samples themselves) plus
    the Hann-window smoothing bias. The expected Welch estimate is S convolved with the
    window's spectral kernel, whose second moment for a Hann window of length T is
    (4/3)(pi/T)^2 (from int w'^2 / int w^2 with w = sin^2(pi t/T)); the relative bias is
    then about S''/(2S) times that. Here T = 256 m: 2.0e-4 (rad/m)^2.
    """
    dx, nperseg, n_seeds = 0.125, 2048, 60
    seg = dx * nperseg
    ests = []
    for seed in range(n_seeds):
        p = random_profile(
            psd, x_start=0.0, x_end=2048.0, lambda_min=1.0, lambda_max=200.0, seed=seed, dx=dx
        )
        omega, s = estimate_psd(p.values[:, :-1], dx, nperseg=nperseg)
        ests.append(s)
    ests = np.concatenate(ests)  # (2 n_seeds, n_omega): both rails are samples
    m2 = 4.0 / 3.0 * (np.pi / seg) ** 2
    for lam in (2.0, 5.0, 10.0):
        i = int(np.argmin(np.abs(omega - 2 * np.pi / lam)))
        w, h = omega[i], 1e-3 * omega[i]
        s_ref = psd(w)
        curvature = (psd(w + h) - 2 * s_ref + psd(w - h)) / h**2
        bias = abs(0.5 * curvature / s_ref * m2)
        mean = ests[:, i].mean()
        se = ests[:, i].std(ddof=1) / np.sqrt(ests.shape[0])
        assert abs(mean - s_ref) <= 4 * se + bias * s_ref, (lam, mean / s_ref, se / s_ref)


def test_random_profile_band_errors() -> None:
    psd = FraPSD(5)
    with pytest.raises(IrregularityError, match=r"lambda_max = 2000.0 m: must not exceed"):
        random_profile(psd, x_start=0.0, x_end=1000.0, lambda_min=1.0, lambda_max=2000.0, seed=0)
    with pytest.raises(IrregularityError, match=r"dx = 0.5 m: must be <= lambda_min / 4"):
        random_profile(
            psd, x_start=0.0, x_end=100.0, lambda_min=1.0, lambda_max=50.0, seed=0, dx=0.5
        )
    with pytest.raises(IrregularityError, match=r"lambda_min = 60.0 m: must be < lambda_max"):
        random_profile(psd, x_start=0.0, x_end=100.0, lambda_min=60.0, lambda_max=50.0, seed=0)
    with pytest.raises(IrregularityError, match=r"rails = 'mirrored'"):
        random_profile(
            psd, x_start=0.0, x_end=100.0, lambda_min=1.0, lambda_max=50.0, seed=0, rails="mirrored"
        )


def test_random_profile_covers_range_and_interpolates() -> None:
    p = _sample(FraPSD(5), 11)
    assert p.x[0] == -100.0 and p.x[-1] == 924.0
    # grid values are reproduced exactly at grid points; zero outside the range
    np.testing.assert_allclose(p(p.x[:50], 1), p.values[1, :50], rtol=0, atol=0)
    assert p(np.array([-101.0, 925.0]), 0).tolist() == [0.0, 0.0]


# ---- measured profiles (CSV) -------------------------------------------------------------


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "profile.csv"
    path.write_text(text)
    return path


def test_csv_round_trip(tmp_path: Path) -> None:
    path = _write(tmp_path, "# measured\nright,position,left\n0.001,0,0\n-0.001,2,0.002\n")
    p = read_profile_csv(path)
    np.testing.assert_allclose(p(np.array([1.0]), 0), [0.001])
    np.testing.assert_allclose(p(np.array([1.0]), 1), [0.0])
    np.testing.assert_allclose(p(np.array([3.0]), 1), [0.0])
    assert p.meta["file"] == str(path)


def test_csv_non_increasing_position(tmp_path: Path) -> None:
    path = _write(tmp_path, "position,left,right\n0,0,0\n1,0,0\n1,0,0\n")
    with pytest.raises(IrregularityError, match=r"profile.csv, line 4: position 1.0 does not"):
        read_profile_csv(path)


def test_csv_missing_column(tmp_path: Path) -> None:
    path = _write(tmp_path, "position,left\n0,0\n1,0\n")
    with pytest.raises(
        IrregularityError, match=r"profile.csv, line 1: missing column\(s\) \['right'\]"
    ):
        read_profile_csv(path)


def test_csv_nan_and_text(tmp_path: Path) -> None:
    path = _write(tmp_path, "position,left,right\n0,0,0\n1,nan,0\n")
    with pytest.raises(
        IrregularityError, match=r"profile.csv, line 3: column 'left' = 'nan' is not finite"
    ):
        read_profile_csv(path)
    path = _write(tmp_path, "position,left,right\n0,0,0\n1,0,x\n")
    with pytest.raises(IrregularityError, match=r"line 3: column 'right' = 'x' is not a number"):
        read_profile_csv(path)
    path = _write(tmp_path, "position,left,right\n0,0\n")
    with pytest.raises(IrregularityError, match=r"line 2: column 'right' = '' is not a number"):
        read_profile_csv(path)


def test_csv_missing_file(tmp_path: Path) -> None:
    with pytest.raises(IrregularityError, match=r"nope.csv: cannot read"):
        read_profile_csv(tmp_path / "nope.csv")


def test_fade_in_ramps_a_profile_from_zero_to_full() -> None:
    from cosim.track.irregularity import CosineWave, FadeIn

    wave = CosineWave(2.0, 1e-3, 0.0, 100.0)
    faded = FadeIn(wave, start=10.0, length=20.0)
    x = np.array([5.0, 10.0, 20.0, 30.0, 41.0])
    rail = np.zeros(5, dtype=int)
    # cosine ramp 0.5 (1 - cos(pi s)): 0 before and at the start, 1/2 halfway, 1 after the end
    expected = np.array([0.0, 0.0, 0.5, 1.0, 1.0]) * wave(x, rail)
    np.testing.assert_allclose(faded(x, rail), expected, atol=1e-18)
