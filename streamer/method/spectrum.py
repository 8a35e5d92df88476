"""Speed signal -> one-sided PSD -> intensity q_I and complexity q_C (METHOD.md). Pure numpy.

Shapes: speed ``(..., n_samples)`` in body heights per second (one signal, or a stack of sliding
windows); psd ``(..., n_fft // 2 + 1)`` in (body heights / s)^2 per Hz; freqs ``(n_fft // 2 + 1,)``
in Hz. The window ends at the newest sample: on a live
stream the spectrum is causal.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from mocap_stream.errors import FeatureError

N_FFT_MIN = 2048
K1 = 2.0  # q_I's frequency weight, the paper's "proposed" setting
K2 = 1.0  # q_C's


def fft_length(n_samples: int, *, n_fft_min: int = N_FFT_MIN) -> int:
    """Smallest power of two that is >= ``n_samples`` and >= ``n_fft_min``."""
    if n_samples < 1:
        raise ValueError(f"{n_samples=} must be >= 1")
    return 1 << (max(n_samples, n_fft_min) - 1).bit_length()


class SpeedSpectrum:
    """Hann-windowed, zero-padded periodogram of a fixed-length speed signal.

    Parameters
    ----------
    n_samples : int
        Length N of the speed signals, >= 3 (a Hann window of 2 samples is all zeros).
    dt_s : float
        Sample interval in seconds.
    n_fft_min : int
        Padding floor; the FFT length is :func:`fft_length` of ``n_samples``.
    """

    def __init__(self, n_samples: int, dt_s: float, *, n_fft_min: int = N_FFT_MIN) -> None:
        if n_samples < 3:
            raise FeatureError(f"{n_samples=} speed samples; the spectrum needs at least 3")
        if not (np.isfinite(dt_s) and dt_s > 0):
            raise ValueError(f"{dt_s=} must be a finite number of seconds > 0")
        self.n_samples = n_samples
        self.dt_s = float(dt_s)
        self.n_fft = fft_length(n_samples, n_fft_min=n_fft_min)
        self.window = np.hanning(n_samples)
        self._scale = np.full(self.n_fft // 2 + 1, 2.0 * self.dt_s / np.sum(self.window**2))
        self._scale[[0, -1]] /= 2.0  # DC and Nyquist appear once in a one-sided spectrum
        self._freqs_hz = np.arange(self.n_fft // 2 + 1) * self.df_hz
        self._freqs_hz.flags.writeable = False

    @property
    def df_hz(self) -> float:
        """Frequency resolution 1 / (n_fft dt), Hz."""
        return 1.0 / (self.n_fft * self.dt_s)

    @property
    def freqs_hz(self) -> np.ndarray:
        """Bin frequencies f_m = (m - 1) df, Hz, shape (n_fft // 2 + 1,) (read-only)."""
        return self._freqs_hz

    def psd(self, speed: np.ndarray) -> np.ndarray:
        """One-sided PSD P(m) of ``speed`` (..., n_samples), shape (..., n_fft // 2 + 1)."""
        if speed.shape[-1:] != (self.n_samples,):
            raise ValueError(f"speed has shape {speed.shape}, expected (..., {self.n_samples})")
        spectrum = np.fft.rfft(speed * self.window, n=self.n_fft, axis=-1)
        return self._scale * (spectrum.real**2 + spectrum.imag**2)


def intensity(psd: np.ndarray, freqs_hz: np.ndarray, *, k1: float = K1) -> Any:
    """q_I = ln(sum_m P(m) f_m^k1 df), with 0^0 = 1.

    ``psd`` (..., n_bins) and ``freqs_hz`` (n_bins,); a float for one spectrum, else an array (...).
    """
    df_hz = freqs_hz[1] - freqs_hz[0]
    with np.errstate(over="ignore", invalid="ignore"):  # a huge k1 overflows: said below
        total = np.sum(psd * freqs_hz**k1, axis=-1) * df_hz
    return _log_positive(total, "intensity")


def complexity(psd: np.ndarray, freqs_hz: np.ndarray, *, k2: float = K2) -> Any:
    """q_C = ln(sum_{m=2}^{n_bins-1} |c2| / (1 + c1^2)^(3/2) f_m^k2 df), 1-based m.

    c1 and c2 are the central first and second differences of P over frequency: the curvature
    of the spectrum's graph, weighted by frequency. Shapes as in :func:`intensity`.
    """
    df_hz = freqs_hz[1] - freqs_hz[0]
    # c1 = (P[m+1] - P[m-1]) / (2 df), c2 = (P[m+1] - 2 P[m] + P[m-1]) / df^2 and the curvature
    # |c2| / (bend sqrt(bend)), bend = 1 + c1^2 (no power), each in place: the same sums
    upper, lower = psd[..., 2:], psd[..., :-2]
    c1 = upper - lower
    c1 /= 2.0 * df_hz
    c2 = upper - 2.0 * psd[..., 1:-1]
    c2 += lower
    c2 /= df_hz**2
    bend = np.square(c1, out=c1)
    bend += 1.0
    root = np.sqrt(bend)
    root *= bend
    curvature = np.abs(c2, out=c2)
    curvature /= root
    with np.errstate(over="ignore", invalid="ignore"):  # a huge k2 overflows: said below
        curvature *= freqs_hz[1:-1] ** k2
        total = np.sum(curvature, axis=-1) * df_hz
    return _log_positive(total, "complexity")


def _log_positive(total: np.ndarray, what: str) -> Any:
    if not np.all(np.isfinite(total)):
        raise FeatureError(f"{what} sum overflows: the frequency weight is too large")
    if not np.all(total > 0):
        raise FeatureError(f"{what} sum is {np.min(total)}: the speed has no power (nothing moves)")
    return float(np.log(total)) if total.ndim == 0 else np.log(total)
