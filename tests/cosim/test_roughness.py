"""Short-wave rail roughness (cosim.track.roughness) and its place in the scenario.

References: the band levels of CNOSSOS-EU Table G-1b as replaced by Commission Delegated
Directive (EU) 2021/1226, Annex point (20)(a) (the "EN ISO 3095:2013" column is the limit of
ISO 3095:2013, Figure 2); the closed-form integral of a band spectrum, which is the sum of its
bands' mean squares r0^2 10^(L/10) (EN 15610:2009, 3.x: level in dB re 1 um).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from cosim.errors import ScenarioError
from cosim.scenario import load_scenario, summary
from cosim.track.irregularity import random_profile
from cosim.track.roughness import (
    CENTRE_WAVELENGTHS,
    RoughnessSpectrum,
    band_edges_omega,
    third_octave_levels,
)
from cosim.track_factory import build_irregularity, build_roughness

ROOT = Path(__file__).resolve().parents[2]
QUICK = ROOT / "scenarios" / "quick.toml"

#: A few printed values: ISO 3095:2013 Figure 2 (also EN 15610:2009 Annex B, "2007 TSI
#: limit"), and the "average network" column of CNOSSOS-EU Table G-1b ((EU) 2021/1226), dB
#: re 1 um, by nominal band-centre wavelength in m.
PRINTED = {
    "iso-3095": {0.4: 17.1, 0.25: 13.0, 0.1: 4.9, 0.04: -3.2, 0.0125: -7.4, 0.00315: -11.0},
    "average-network": {2.0: 35.0, 1.0: 25.0, 0.4: 13.5, 0.1: 3.5, 0.01: -9.0},
}

# Band-aligned limits: the lower edge of the 0.1 m band and the upper edge of the 1 m band
# (exact base-10 band edges 10^(k/10 +- 1/20)), so the band 0.1 ... 1 m holds 11 whole bands.
LAMBDA_MIN, LAMBDA_MAX = 10 ** (-1.0 - 0.05), 10 ** (0.0 + 0.05)


def _sample(spectrum: RoughnessSpectrum, length: float, seed: int):
    """A two-rail sample of ``spectrum`` over [0, length] m in those band-aligned limits."""
    return random_profile(spectrum, x_start=0.0, x_end=length, lambda_min=LAMBDA_MIN,
                          lambda_max=LAMBDA_MAX, seed=seed, stream=1)  # fmt: skip


@pytest.mark.parametrize("name", sorted(PRINTED))
def test_band_levels_of_the_psd_are_the_printed_ones(name: str) -> None:
    """The integral of S over a band, in dB re 1 um, is the table's level for that band."""
    spectrum = RoughnessSpectrum(name)
    for wavelength, level in PRINTED[name].items():
        assert spectrum.band_level(wavelength) == pytest.approx(level, abs=1e-9)


def test_bands_tile_the_wavenumber_axis() -> None:
    """Adjacent 1/3-octave bands share their edges; each is 10^(1/10) wide (base-10 bands)."""
    lo, hi = band_edges_omega()
    np.testing.assert_allclose(lo[1:], hi[:-1], rtol=1e-12)
    np.testing.assert_allclose(hi / lo, 10 ** 0.1, rtol=1e-12)
    np.testing.assert_allclose(CENTRE_WAVELENGTHS[[0, 33, 34]], [1.99526, 1e-3, 0.794328e-3],
                               rtol=1e-5)  # fmt: skip


@pytest.mark.parametrize("name", sorted(PRINTED))
def test_profile_variance_is_the_closed_form_integral(name: str) -> None:
    """Mean square of a sample over its grid = sum over the whole bands in 0.1-1 m of
    r0^2 10^(L_b/10), with L_b the printed levels (the 11 bands 1 m ... 0.1 m)."""
    levels = {  # 1000, 800, 630, 500, 400, 315, 250, 200, 160, 125, 100 mm
        "iso-3095": [17.1, 17.1, 17.1, 17.1, 17.1, 15.0, 13.0, 11.0, 9.0, 7.0, 4.9],
        "average-network": [25.0, 23.0, 20.0, 17.0, 13.5, 10.5, 9.0, 6.5, 5.5, 5.0, 3.5],
    }[name]
    expected = sum(1e-12 * 10 ** (level / 10) for level in levels)
    for seed in (0, 7):
        p = _sample(RoughnessSpectrum(name), 50.0, seed)
        for rail in (0, 1):
            assert np.mean(p.values[rail, :-1] ** 2) == pytest.approx(expected, rel=1e-9)


def test_partial_band_integral_is_its_share_of_the_band() -> None:
    """S is constant in Omega within a band: half the band's width holds half its power."""
    spectrum = RoughnessSpectrum("iso-3095")
    lo, hi = band_edges_omega()
    k = 13  # the 0.1 m band, 4.9 dB
    half = spectrum.integral(lo[k], 0.5 * (lo[k] + hi[k]))
    assert half == pytest.approx(0.5 * 1e-12 * 10 ** 0.49, rel=1e-12)


@pytest.mark.parametrize("name", sorted(PRINTED))
def test_third_octave_levels_of_samples_match_the_spectrum(name: str) -> None:
    """Welch estimate over 20 seeds, summed per band (EN 15610 Method A), against the table.

    Tolerance 0.5 dB: the band power of 20 seeds x 2 rails x 9 half-overlapping 20 m
    segments with >= 14 bins per band scatters by about 0.1 dB (1 sigma), and the Hann
    window's leakage across band edges, where S steps by at most 3 dB, biases a band by
    less than 0.2 dB (its main lobe is 4 bins wide). The two bands at the generated band's
    ends lose power to leakage past the cut and are not compared.
    """
    spectrum = RoughnessSpectrum(name)
    samples = []
    for seed in range(20):
        p = _sample(spectrum, 100.0, seed)
        samples.append(p.values[:, :-1])
    dx = float(p.x[1] - p.x[0])
    wavelengths, levels = third_octave_levels(np.concatenate(samples), dx, 20.0)
    inner = (wavelengths < 0.9) & (wavelengths > 0.11)
    assert inner.sum() == 9
    for wavelength, level in zip(wavelengths[inner], levels[inner], strict=True):
        k = int(np.argmin(np.abs(CENTRE_WAVELENGTHS - wavelength)))
        printed = spectrum.band_variances[k]
        assert level == pytest.approx(10 * math.log10(printed / 1e-12), abs=0.5)
    # outside the generated band nothing but leakage: 20 dB below the table
    outside = wavelengths < 0.085
    assert np.all(levels[outside] < spectrum.band_level(0.08) - 20.0)


def _slab(rough: dict, **more: object) -> dict:
    return {"track.structure.kind": "slab", "track.roughness": rough, **more}


ROUGH = {"kind": "psd", "spectrum": "iso-3095", "wavelength_min": 0.3, "wavelength_max": 1.0}


@pytest.fixture(scope="module")
def slab_rough():
    """scenarios/quick.toml on the slab track with the ROUGH roughness."""
    return load_scenario(QUICK, _slab(ROUGH))


def test_refused_on_the_direct_rail_with_one_line_naming_the_field() -> None:
    with pytest.raises(ScenarioError) as info:
        load_scenario(QUICK, {"track.roughness": ROUGH})
    text = str(info.value)
    assert "track.roughness" in text and "'direct'" in text and "\n" not in text


def test_refused_when_the_time_step_does_not_resolve_the_shortest_wave() -> None:
    """4 x 75 m/s x 1 ms = 0.3 m: 0.25 m is refused, naming the field."""
    with pytest.raises(ScenarioError, match=r"track\.roughness\.wavelength_min.*0\.3 m"):
        load_scenario(QUICK, _slab({**ROUGH, "wavelength_min": 0.25}))
    with pytest.raises(ScenarioError, match=r"track\.roughness.*covers"):
        load_scenario(QUICK, _slab({**ROUGH, "wavelength_max": 3.0}))


def test_profile_is_irregularity_plus_roughness_and_follows_the_seed() -> None:
    irr = {"kind": "psd", "spectrum": "german-low", "seed": 4}
    with_rough = load_scenario(QUICK, _slab(ROUGH, **{"track.irregularity": irr}))
    alone = load_scenario(QUICK, {"track.structure.kind": "slab", "track.irregularity": irr})
    line = (0.0, 24.0)  # quick's rail line: its 24 m span, no transitions
    x = np.linspace(-5.0, 100.0, 4001)
    x = x[x > 10.0]  # past the fade-in ahead of the train (start -10 m, 20 m)
    for rail in (0, 1):
        total = build_irregularity(with_rough, line)(x, np.full(x.size, rail))
        long_wave = build_irregularity(alone)(x, np.full(x.size, rail))
        rough = build_roughness(with_rough, line)(x, np.full(x.size, rail))
        np.testing.assert_allclose(total, long_wave + rough, rtol=0, atol=1e-15)
    # the roughness follows the irregularity's seed, from its own stream: same seed, other
    # phases than the irregularity's; another seed, another sample
    r4 = build_roughness(with_rough, line).profile
    other = load_scenario(QUICK, _slab(ROUGH, **{"track.irregularity": {**irr, "seed": 5}}))
    assert not np.allclose(r4.values, build_roughness(other, line).profile.values)
    own = load_scenario(QUICK, _slab({**ROUGH, "seed": 4}))
    np.testing.assert_array_equal(r4.values, build_roughness(own, line).profile.values)
    assert "roughness iso-3095, 0.3-1 m, seed 4; slab track" in " ".join(summary(with_rough))


def test_roughness_acts_only_on_the_rail_on_pads(slab_rough) -> None:
    """Zero on the rigid ground beyond the rail line and on its graded ends (5 m,
    bridge_solver.models.track.END_LENGTH), ramped in over 5 m, the sample itself between."""
    window = build_roughness(slab_rough, (-20.0, 44.0))
    x = np.linspace(-60.0, 100.0, 16001)
    r = window(x, np.zeros(x.size, dtype=int))
    assert np.all(r[(x <= -15.0) | (x >= 39.0)] == 0.0)
    inside = (x >= -10.0) & (x <= 34.0)
    np.testing.assert_array_equal(r[inside], window.profile(x[inside], np.zeros(inside.sum(),
                                                                                 dtype=int)))
    assert np.abs(r[inside]).max() > 1e-6  # micrometres of roughness there


def test_rail_on_pads_too_short_for_the_roughness_is_refused(slab_rough) -> None:
    with pytest.raises(ScenarioError, match=r"track\.roughness: the rail on pads"):
        build_roughness(slab_rough, (0.0, 15.0))
