"""A residual vibration's dominant frequency and damping ratio, from its samples: what
``flm compare`` measures of a recorded move and what ``flm shape`` checks its design against.
No rclpy."""

from __future__ import annotations

import math

import numpy as np

from flm_common.arrays import FloatArray

__all__ = ["residual_frequency_damping"]


def residual_frequency_damping(t: FloatArray, y: FloatArray) -> tuple[float, float]:
    """Dominant frequency [Hz] and damping ratio of a decaying oscillation (NaN if none)."""
    ok = np.isfinite(y)
    t, y = t[ok], y[ok]
    if len(t) < 50:
        return math.nan, math.nan
    y = y - np.mean(y[len(y) // 2:])  # the settled level
    dt = float(np.median(np.diff(t)))
    n = 1 << math.ceil(math.log2(len(y) * 8))
    spectrum = np.abs(np.fft.rfft(y * np.hanning(len(y)), n))
    freqs = np.fft.rfftfreq(n, dt)
    spectrum[freqs < 0.5] = 0.0
    f = float(freqs[int(np.argmax(spectrum))])
    if f <= 0:
        return math.nan, math.nan
    # extrema: one per half period
    half = max(1, round(0.5 / f / dt))
    peaks_t, peaks = [], []
    for start in range(0, len(y) - half, half):
        seg = np.abs(y[start:start + half])
        i = int(np.argmax(seg))
        peaks_t.append(t[start + i])
        peaks.append(seg[i])
    peaks_a = np.array(peaks)
    keep = peaks_a > 0.05 * peaks_a.max()
    if keep.sum() < 3:
        return f, math.nan
    slope = np.polyfit(np.array(peaks_t)[keep], np.log(peaks_a[keep]), 1)[0]
    return f, float(-slope / (2 * math.pi * f))
