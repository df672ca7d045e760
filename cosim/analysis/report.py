"""The run report (Markdown + PNG figures) and its JSON summary, from a results file.

Like the reference study: acceleration time history and FFT spectrum per observation point,
max and RMS vertical acceleration in Gal (unfiltered and low-passed), dominant frequencies
with the axle-passing frequency and the first vertical bending mode named, contact forces,
wheel-load reduction and car-body acceleration.

RMS windows: the whole record (``rms_gal``: what ``cosim analyze`` computes from the MCAP
recording of the same run) and the passage of the train over the bridge, from the first axle
entering (x = 0) to the last axle leaving (x = bridge length) (``rms_gal_passage``); the
maximum is over the whole record.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

import h5py
import numpy as np

from cosim.analysis.signals import dominant_frequencies, lowpass, peak_and_rms

AXLE_SPACING = 2.5
"""m: the reference train's equal axle spacing (wheelbase and bogie-to-bogie across cars)."""


@dataclass
class PointSummary:
    name: str
    max_abs_gal: float
    rms_gal: float
    rms_gal_passage: float
    max_abs_gal_filtered: float | None
    rms_gal_filtered: float | None
    rms_gal_passage_filtered: float | None
    dominant_frequencies_hz: list[float]


def summarise(results: Path, lowpass_hz: float | None = 40.0) -> dict:
    """Per observation point max/RMS (Gal) and dominant frequencies; run statistics."""
    with h5py.File(results, "r") as f:
        t = f["time"][()]
        dt = float(f.attrs["dt"])
        fs = 1.0 / dt
        # Statistics over the computed steps 1..N (the initial state at t = 0 is not a
        # sample the sensors publish), so they equal what cosim analyze finds in the MCAP.
        mask = _passage_mask(f)[1:]
        points = []
        for name in f.get("observation", {}):
            a = f[f"observation/{name}/acceleration"][1:]
            raw, raw_passage = peak_and_rms(a), peak_and_rms(a, mask)
            filt = filt_passage = None
            if lowpass_hz is not None and lowpass_hz < fs / 2 and a.size > 30:
                low = lowpass(a, fs, lowpass_hz)
                filt, filt_passage = peak_and_rms(low), peak_and_rms(low, mask)
            points.append(
                PointSummary(
                    name,
                    raw.max_abs_gal,
                    raw.rms_gal,
                    raw_passage.rms_gal,
                    None if filt is None else filt.max_abs_gal,
                    None if filt is None else filt.rms_gal,
                    None if filt_passage is None else filt_passage.rms_gal,
                    dominant_frequencies(a, fs) if a.size > 8 else [],
                )
            )
        iterations = f["coupling/iterations"][1:]
        events = f["contact/loss_events"][()]
        summary = {
            "scenario": str(f.attrs.get("scenario_name", "")),
            "status": str(f.attrs.get("status", "")),
            "steps": int(f.attrs["steps_completed"]),
            "simulated_time_s": float(t[-1]) if t.size else 0.0,
            "dt_s": dt,
            "mean_iterations": float(iterations.mean()) if iterations.size else 0.0,
            "max_iterations": int(iterations.max(initial=0)),
            "wall_time_s": float(f.attrs.get("wall_time_s", float("nan"))),
            "contact_loss_count": int(events.shape[0]),
            "max_load_reduction": float(f["contact/load_reduction_max"][()].max(initial=0.0)),
            "speed_m_s": float(f.attrs.get("speed", float("nan"))),
            "axle_passing_frequency_hz": float(f.attrs.get("speed", float("nan"))) / AXLE_SPACING,
            "first_vertical_bending_hz": (
                float(f.attrs["first_vertical_bending_hz"])
                if "first_vertical_bending_hz" in f.attrs
                else None
            ),
            "rms_window": "rms_gal: whole record; rms_gal_passage: train on the bridge "
            "(first axle enters to last axle leaves)",
            "lowpass_hz": lowpass_hz,
            "points": {p.name: asdict(p) for p in points},
        }
    return summary


def _passage_mask(f: h5py.File) -> np.ndarray:
    """Steps during which at least one axle is on the bridge."""
    x = f["contact/position"][()]
    length = float(f.attrs["bridge_length"])
    on = np.any((x >= 0.0) & (x <= length), axis=1)
    if not np.any(on):
        return np.ones(x.shape[0], dtype=bool)
    first, last = np.flatnonzero(on)[[0, -1]]
    mask = np.zeros(x.shape[0], dtype=bool)
    mask[first : last + 1] = True
    return mask


def write_report(results: Path, out_dir: Path, lowpass_hz: float | None = 40.0) -> Path:
    """Write ``report.md``, ``summary.json`` and the figures into ``out_dir``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from cosim.analysis.signals import amplitude_spectrum

    summary = summarise(results, lowpass_hz)
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=2))
    fig_dir = out_dir / "figures"
    fig_dir.mkdir(parents=True, exist_ok=True)
    lines = [
        f"# Run report: {summary['scenario']}",
        "",
        f"Status: {summary['status']}. {summary['steps']} steps of {summary['dt_s']:g} s "
        f"({summary['simulated_time_s']:.3f} s simulated) in {summary['wall_time_s']:.1f} s; "
        f"mean coupling iterations {summary['mean_iterations']:.2f} "
        f"(max {summary['max_iterations']}).",
        "",
        f"Axle-passing frequency v / {AXLE_SPACING:g} m = "
        f"{summary['axle_passing_frequency_hz']:.1f} Hz (red in the spectra)"
        + (
            f"; first vertical bending mode of the bridge model "
            f"{summary['first_vertical_bending_hz']:.2f} Hz (green)."
            if summary["first_vertical_bending_hz"] is not None
            else "."
        ),
        "",
        "## Vertical acceleration at the observation points",
        "",
        "Maximum and RMS over the whole record; RMS passage: while the train is on the "
        "bridge (first axle enters to last axle leaves). Filtered: zero-phase 4th-order "
        f"Butterworth low-pass at {lowpass_hz} Hz.",
        "",
        "| point | max (Gal) | RMS (Gal) | RMS passage (Gal) | max filtered (Gal) | "
        "RMS filtered (Gal) | RMS passage filtered (Gal) | dominant frequencies (Hz) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    figures: list[str] = []
    with h5py.File(results, "r") as f:
        t = f["time"][()]
        fs = 1.0 / float(f.attrs["dt"])
        for name, p in summary["points"].items():
            fmt = lambda v: "-" if v is None else f"{v:.2f}"  # noqa: E731
            freqs = ", ".join(f"{x:.1f}" for x in p["dominant_frequencies_hz"])
            lines.append(
                f"| {name} | {p['max_abs_gal']:.2f} | {p['rms_gal']:.2f} | "
                f"{p['rms_gal_passage']:.2f} | {fmt(p['max_abs_gal_filtered'])} | "
                f"{fmt(p['rms_gal_filtered'])} | {fmt(p['rms_gal_passage_filtered'])} | {freqs} |"
            )
            a = f[f"observation/{name}/acceleration"][()]
            fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(8, 6))
            ax1.plot(t, a / 0.01, lw=0.6, label="unfiltered")
            if lowpass_hz is not None and lowpass_hz < fs / 2 and a.size > 30:
                ax1.plot(t, lowpass(a, fs, lowpass_hz) / 0.01, lw=0.8, label=f"{lowpass_hz} Hz")
            ax1.set(xlabel="time (s)", ylabel="acceleration (Gal)", title=name)
            ax1.legend(loc="upper right")
            freq, amp = amplitude_spectrum(a, fs)
            ax2.plot(freq, amp / 0.01, lw=0.7)
            ax2.axvline(summary["axle_passing_frequency_hz"], color="r", ls="--", lw=0.7)
            if summary["first_vertical_bending_hz"] is not None:
                ax2.axvline(summary["first_vertical_bending_hz"], color="g", ls="--", lw=0.7)
            ax2.set(xlim=(0, min(100, fs / 2)), xlabel="frequency (Hz)", ylabel="Gal")
            fig.tight_layout()
            fig.savefig(fig_dir / f"{name}.png", dpi=110)
            plt.close(fig)
            figures += ["", f"![{name}](figures/{name}.png)"]
        force = f["contact/force"][()]
        car = f["vehicle/car_acceleration"][()]
        reduction = f["contact/load_reduction_max"][()]
        fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(8, 6))
        ax1.plot(t, force[:, 0] / 1e3, lw=0.6, label="wheel 1")
        ax1.plot(t, force.min(axis=1) / 1e3, lw=0.5, label="min over wheels")
        ax1.plot(t, force.max(axis=1) / 1e3, lw=0.5, label="max over wheels")
        ax1.set(xlabel="time (s)", ylabel="contact force (kN)")
        ax1.legend(loc="upper right")
        ax2.plot(t, car[:, 0, 0], lw=0.6, label="car 1 centre")
        ax2.set(xlabel="time (s)", ylabel="car-body acceleration (m/s^2)")
        fig.tight_layout()
        fig.savefig(fig_dir / "contact_and_car.png", dpi=110)
        plt.close(fig)
    lines += figures
    lines += [
        "",
        "## Contact and vehicle",
        "",
        f"Contact-loss events: {summary['contact_loss_count']}. Largest wheel-load reduction "
        f"(P0 - P)/P0: {reduction.max(initial=0.0):.3f}. Largest car-body acceleration: "
        f"{np.abs(car).max(initial=0.0):.3f} m/s^2.",
        "",
        "![contact forces and car body](figures/contact_and_car.png)",
        "",
    ]
    path = out_dir / "report.md"
    path.write_text("\n".join(lines))
    return path
