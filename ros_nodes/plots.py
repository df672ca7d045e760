"""PNG figures of one sensor: time history, Welch PSD and spectrogram of z (matplotlib Agg)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure
from scipy import signal

from ros_nodes.analysis import GAL, SensorStats


def sensor_figure(stats: SensorStats, arrays: dict[str, Any], path: Path) -> Path:
    """Write ``path`` (PNG) with three panels for the vertical axis; return it."""
    t, dyn, fs = arrays["t"], arrays["dyn"], arrays["fs"]
    fig = Figure(figsize=(9, 9), layout="constrained")  # no pyplot: Agg canvas, no global state
    axes = fig.subplots(3, 1)
    ax = axes[0]
    ax.plot(t - t[0], dyn[:, 2] / GAL, lw=0.6, label="unfiltered")
    if "filtered" in arrays:
        ax.plot(t - t[0], arrays["filtered"][:, 2] / GAL, lw=0.8,
                label=f"low-pass {stats.lowpass_hz:g} Hz")
    ax.set(xlabel="time [s]", ylabel="a_z [Gal]",
           title=f"{stats.topic}: max {stats.max_abs_gal[2]:.3g} Gal, "
                 f"RMS {stats.rms_gal[2]:.3g} Gal ({stats.rms_window})")
    ax.legend(loc="upper right")
    f, p = arrays["psd"]
    ax = axes[1]
    ax.semilogy(f, p / GAL**2, lw=0.8)
    for peak in stats.psd_peaks_z:
        ax.axvline(peak["frequency_hz"], color="r", lw=0.5, alpha=0.5)
    ax.set(xlabel="frequency [Hz]", ylabel="PSD a_z [Gal^2/Hz]", title="Welch PSD")
    ax = axes[2]
    nper = int(min(len(dyn), max(16, 2 ** int(np.ceil(np.log2(0.25 * fs))))))
    fs_, ts_, sxx = signal.spectrogram(dyn[:, 2] / GAL, fs=fs, nperseg=nper,
                                       noverlap=nper // 2)
    ax.pcolormesh(ts_, fs_, 10 * np.log10(sxx + 1e-30), shading="auto")
    ax.set(xlabel="time [s]", ylabel="frequency [Hz]", title="spectrogram a_z [dB Gal^2/Hz]")
    fig.savefig(path, dpi=110)
    return path
