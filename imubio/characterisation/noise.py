"""Sensor noise by the Allan deviation (IEEE Std 952 / 1293): white noise, bias instability,
rate random walk, from a long still recording.

Every array is time-first; a channel is a rate signal in SI (rad/s for a gyro, m/s² for an
accelerometer). The overlapping Allan deviation and its equivalent degrees of freedom (EDF,
Greenhall) are allantools'; this module only chooses the averaging times, identifies the
noise type at each one, reads the three coefficients off the curve and carries the
confidence intervals into them.

Conventions (stated once, used everywhere):

* **White noise (angle / velocity random walk).** ``N`` is the Allan deviation of the
  −½ line at τ = 1 s, σ(τ) = N/√τ, in [unit·√s] = [unit/√Hz]. It equals the *two-sided*
  white-noise density (IEEE 952's N, kalibr's "noise density"). A datasheet's density
  is one-sided (rms noise = density · √bandwidth), so ``density_one_sided = √2 · N``.
  The −½ law holds only for τ well above the sensor's output filter: the fit starts at
  τ ≥ 25 / f₋₃dB (a single pole of time constant T = 1/(2πf₋₃dB) lowers the Allan variance
  by about 3T/(2τ): 1 % there, 0.5 % in σ).
* **Bias instability.** ``B`` = the flat part of the curve ÷ 0.664 (σ = B·√(2 ln2/π) for
  flicker noise of two-sided PSD B²/(2πf)), read at the curve's minimum after removing the
  white and random-walk parts there; the plain reading σ_min/0.664 is biased high by
  them and is reported beside it.
* **Rate random walk.** ``K`` from the +½ line σ(τ) = K·√(τ/3) [unit/√s], reported only
  where the +½ slope shows (the random-walk term exceeds the flat one within the record);
  NaN otherwise.

The three terms are fitted together, σ²(τ) = N²/τ + (0.664 B)² + K²τ/3, by non-negative
least squares weighted by each point's EDF; the noise type at each τ (allantools' α: 0
white, −1 flicker, −2 random walk of the rate) is the fitted model's dominant slope there.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import allantools
import numpy as np
import pandas as pd
from scipy.optimize import nnls
from scipy.special import erf

from imubio.errors import ImubioError
from imubio.units import STANDARD_GRAVITY

__all__ = ["AllanDeviation", "NoiseParameters", "ChannelNoise", "allan_deviation", "noise_parameters",
           "characterise_channels", "noise_table", "FLICKER_FACTOR", "CI_3SIGMA"]

#: σ_flat / B for flicker noise: √(2 ln 2 / π) = 0.6643 (IEEE Std 952, Annex C).
FLICKER_FACTOR = float(np.sqrt(2 * np.log(2) / np.pi))
#: The white-noise fit starts at τ = BANDWIDTH_LIMIT / f₋₃dB (module docstring).
BANDWIDTH_LIMIT = 25.0
#: The 1σ confidence level (68.27 %).
ONE_SIGMA = float(erf(1 / np.sqrt(2)))


@dataclass(frozen=True)
class AllanDeviation:
    """The overlapping Allan deviation of one channel, with confidence intervals.

    Attributes
    ----------
    tau : ndarray, shape (M,) — averaging times [s]
    adev : ndarray, shape (M,) — overlapping Allan deviation [unit of the signal]
    low, high : ndarray, shape (M,) — confidence interval of ``adev`` at level ``ci``
    edf : ndarray, shape (M,) — equivalent degrees of freedom (allantools, Greenhall)
    alpha : ndarray, shape (M,) — noise type used for the EDF (0 white, −1 flicker, −2 RRW)
    fs : float — sample rate [Hz]; n : int — samples; ci : float — confidence level
    """

    tau: np.ndarray
    adev: np.ndarray
    low: np.ndarray
    high: np.ndarray
    edf: np.ndarray
    alpha: np.ndarray
    fs: float
    n: int
    ci: float


@dataclass(frozen=True)
class NoiseParameters:
    """Noise coefficients of one channel read off its Allan deviation (module conventions).

    Attributes
    ----------
    white : float — N, σ of the −½ line at τ = 1 s [unit·√s]; ``white_ci`` (low, high)
    bias_instability : float — B [unit]; ``bias_instability_ci`` (low, high)
    bias_instability_plain : float — σ_min / 0.664 [unit], the uncorrected reading
    tau_min : float — where the curve is lowest [s]
    rate_random_walk : float — K [unit/√s], NaN where the +½ slope does not show;
        ``rate_random_walk_ci`` (low, high)
    fit_range_s : (float, float) — the averaging times fitted
    """

    white: float
    white_ci: tuple[float, float]
    bias_instability: float
    bias_instability_ci: tuple[float, float]
    bias_instability_plain: float
    tau_min: float
    rate_random_walk: float
    rate_random_walk_ci: tuple[float, float]
    fit_range_s: tuple[float, float]

    @property
    def density_one_sided(self) -> float:
        """√2 · N: the datasheet's (one-sided) white-noise density [unit/√Hz]."""
        return float(np.sqrt(2.0) * self.white)


def _taus_m(n: int, fs: float, per_decade: int, max_fraction: float) -> np.ndarray:
    """Averaging factors m, log-spaced, with τ = 1 s among them when fs is a whole number."""
    m_max = max(1, int(n * max_fraction))
    m = np.round(np.logspace(0, np.log10(m_max), int(per_decade * np.log10(max(m_max, 10))) + 1))
    one = round(fs)
    if abs(fs - one) < 1e-9 and 1 <= one <= m_max:
        m = np.append(m, one)
    return np.unique(m.astype(int))


def _alpha_from_model(tau: np.ndarray, coef: np.ndarray) -> np.ndarray:
    """allantools' α at each τ: the dominant term of σ² = a/τ + c + dτ (0, −1 or −2)."""
    a, c, d = coef
    terms = np.column_stack([a / tau, np.full_like(tau, c), d * tau])
    return np.array([0, -1, -2])[np.argmax(terms, axis=1)]


def _edf(alpha: np.ndarray, m: np.ndarray, n: int) -> np.ndarray:
    return np.array([_edf_greenhall(int(al), int(mm), n) for al, mm in zip(alpha, m, strict=True)])


@lru_cache(maxsize=4096)
def _edf_greenhall(alpha: int, m: int, n: int) -> float:
    """allantools' Greenhall EDF (pure Python, ~1 ms a call): a function of (α, m, N) alone, the same
    for the six channels of one recording at most τ, so computed once for each."""
    return allantools.edf_greenhall(alpha=alpha, d=2, m=m, N=n, overlapping=True, modified=False)


def allan_deviation(rate, fs: float, *, per_decade: int = 8, max_fraction: float = 0.2,
                    ci: float = ONE_SIGMA, bandwidth_hz: float | None = None) -> AllanDeviation:
    """Overlapping Allan deviation of one rate channel, with EDF-based confidence intervals.

    Parameters
    ----------
    rate : array_like, shape (N,)
        A still sensor's output (gyro rate [rad/s] or specific force [m/s²]), uniformly sampled.
    fs : float
        Sample rate [Hz].
    per_decade : int
        Averaging times per decade (log-spaced; τ = 1 s is always among them when fs is whole).
    max_fraction : float
        Longest averaging time as a fraction of the record (the EDF falls to a few beyond T/5).
    ci : float
        Confidence level of ``low`` / ``high`` (default 1σ, 68.27 %).
    bandwidth_hz : float, optional
        The sensor's −3 dB bandwidth, passed on to the model fit that sets the noise types.

    Returns
    -------
    AllanDeviation

    Raises
    ------
    ImubioError
        Fewer than 100 samples, a non-finite sample, or a non-positive rate.

    Examples
    --------
    White noise of two-sided density 0.01 unit·√s at 100 Hz: σ(1 s) ≈ 0.01.

    >>> rng = np.random.default_rng(7)
    >>> x = rng.normal(size=60_000) * 0.01 * np.sqrt(100.0)
    >>> ad = allan_deviation(x, 100.0)
    >>> k = int(np.flatnonzero(ad.tau == 1.0)[0])
    >>> round(float(ad.adev[k]), 3), bool(ad.low[k] < 0.01 < ad.high[k])
    (0.01, True)
    """
    x = np.asarray(rate, float)
    if x.ndim != 1:
        raise ImubioError(f"allan_deviation: expected one channel, shape (N,); got shape {x.shape}")
    if not fs > 0:
        raise ImubioError(f"allan_deviation: sample rate {fs!r} Hz; expected a positive number")
    if x.size < 100:
        raise ImubioError(f"allan_deviation: {x.size} samples ({x.size / fs:.3g} s at {fs:g} Hz); the Allan "
                          "deviation needs a long still recording of the sensor alone (at least 100 samples), "
                          "10 minutes or more (better an hour or two): in a study, give it as [noise] files = [...] "
                          "(docs/noise.md)")
    if not np.isfinite(x).all():
        k = int(np.flatnonzero(~np.isfinite(x))[0])
        raise ImubioError(f"allan_deviation: sample {k} is not finite; cut or fill the gap first")
    m = _taus_m(x.size, fs, per_decade, max_fraction)
    tau, dev, _, _ = allantools.oadev(x, rate=fs, data_type="freq", taus=m / fs)
    m = np.round(tau * fs).astype(int)
    # noise type at each τ: white first, then the fitted model's dominant term (two passes)
    alpha = np.zeros(m.size, int)
    for _ in range(2):
        edf = _edf(alpha, m, x.size)
        coef, _ = _fit(tau, dev, edf, bandwidth_hz)
        alpha = _alpha_from_model(tau, coef)
    edf = _edf(alpha, m, x.size)
    lo, hi = np.array([allantools.confidence_interval(d, e, ci) for d, e in zip(dev, edf, strict=True)]).T
    return AllanDeviation(tau=tau, adev=dev, low=lo, high=hi, edf=edf, alpha=alpha, fs=float(fs),
                          n=int(x.size), ci=float(ci))


def _fit_range(tau: np.ndarray, bandwidth_hz: float | None) -> np.ndarray:
    lo = BANDWIDTH_LIMIT / bandwidth_hz if bandwidth_hz else 0.0
    keep = tau >= lo
    if keep.sum() < 3:
        raise ImubioError(f"noise fit: only {int(keep.sum())} averaging time(s) at or above 25/f₋₃dB "
                          f"= {lo:.3g} s; record longer, or check the bandwidth")
    return keep


def _fit(tau, dev, edf, bandwidth_hz):
    """Non-negative weighted least squares of σ² = a/τ + c + dτ; returns (a, c, d) and the mask."""
    keep = _fit_range(tau, bandwidth_hz)
    t, y = tau[keep], dev[keep] ** 2
    w = np.sqrt(edf[keep] / 2.0) / y                  # 1 / sd(σ²) with sd ≈ σ²·√(2/edf)
    A = np.column_stack([1.0 / t, np.ones_like(t), t]) * w[:, None]
    coef, _ = nnls(A, y * w)
    return coef, keep


def noise_parameters(ad: AllanDeviation, bandwidth_hz: float | None = None) -> NoiseParameters:
    """White noise N, bias instability B and rate random walk K of one channel.

    Parameters
    ----------
    ad : AllanDeviation
        From :func:`allan_deviation`.
    bandwidth_hz : float, optional
        The sensor's −3 dB bandwidth [Hz]: the fit uses τ ≥ 25 / bandwidth only, where the
        −½ law holds. Leave out for data with no output filter below Nyquist.

    Returns
    -------
    NoiseParameters
        N [unit·√s] at τ = 1 s, B [unit], K [unit/√s], each with the confidence interval of
        the Allan deviation point it is read from (the other fitted terms removed there).

    Examples
    --------
    >>> rng = np.random.default_rng(3)
    >>> fs, n = 10.0, 36_000
    >>> white = rng.normal(size=n) * 0.02 * np.sqrt(fs)        # N = 0.02
    >>> rrw = np.cumsum(rng.normal(size=n)) * 1e-3 / np.sqrt(fs)  # K = 1e-3
    >>> p = noise_parameters(allan_deviation(white + rrw, fs))
    >>> round(p.white, 3), p.rate_random_walk_ci[0] < 1e-3 < p.rate_random_walk_ci[1]
    (0.02, True)
    """
    coef, keep = _fit(ad.tau, ad.adev, ad.edf, bandwidth_hz)
    a, c, d = coef
    t = ad.tau[keep]

    def strip(k, values, remove):
        """Values at point k minus the fitted terms ``remove`` there (floored at 0)."""
        rest = sum((a / ad.tau[k], c, d * ad.tau[k])[i] for i in remove)
        return [float(np.sqrt(max(v ** 2 - rest, 0.0))) for v in values]

    k1 = int(np.flatnonzero(keep)[np.argmin(np.abs(np.log(t)))])        # nearest to τ = 1 s
    n_lo, n_hi = (v * np.sqrt(ad.tau[k1]) for v in strip(k1, (ad.low[k1], ad.high[k1]), (1, 2)))
    kmin = int(np.flatnonzero(keep)[np.argmin(ad.adev[keep])])
    b_mid, b_lo, b_hi = (v / FLICKER_FACTOR for v in
                         strip(kmin, (ad.adev[kmin], ad.low[kmin], ad.high[kmin]), (0, 2)))
    kmax = int(np.flatnonzero(keep)[-1])
    shows = d * ad.tau[kmax] > c and d > 0
    if shows:
        k_lo, k_hi = (v * np.sqrt(3.0 / ad.tau[kmax]) for v in
                      strip(kmax, (ad.low[kmax], ad.high[kmax]), (0, 1)))
        K = float(np.sqrt(3.0 * d))
    else:
        K, k_lo, k_hi = float("nan"), float("nan"), float("nan")
    return NoiseParameters(
        white=float(np.sqrt(a)), white_ci=(float(n_lo), float(n_hi)),
        bias_instability=float(b_mid), bias_instability_ci=(float(b_lo), float(b_hi)),
        bias_instability_plain=float(ad.adev[kmin] / FLICKER_FACTOR), tau_min=float(ad.tau[kmin]),
        rate_random_walk=K, rate_random_walk_ci=(float(k_lo), float(k_hi)),
        fit_range_s=(float(t[0]), float(t[-1])))


#: Confidence level of the intervals the notebook shows and asserts: 3σ (99.73 %). Twelve
#: intervals (white noise and bias instability of six channels) are checked at once; at 95 %
#: about every second twin would miss one by chance.
CI_3SIGMA = float(erf(3 / np.sqrt(2)))


@dataclass(frozen=True)
class ChannelNoise:
    """One channel's Allan deviation and noise coefficients, in SI.

    Attributes
    ----------
    channel : str — e.g. ``"gyro x"``; kind : str — ``"accel"`` or ``"gyro"``
    curve : AllanDeviation; params : NoiseParameters
    bandwidth_hz : float — the sensor's −3 dB bandwidth used for the fit range
    datasheet_density : float — the datasheet's (one-sided) white-noise density [SI/√Hz]
    """

    channel: str
    kind: str
    curve: AllanDeviation
    params: NoiseParameters
    bandwidth_hz: float
    datasheet_density: float


def characterise_channels(accel_S: np.ndarray, gyro_S: np.ndarray, fs: float, *, accel_bandwidth_hz: float,
                          gyro_bandwidth_hz: float, accel_density: float, gyro_density: float,
                          ci: float = CI_3SIGMA) -> list[ChannelNoise]:
    """Allan deviation and noise coefficients of the six channels of a still recording.

    Parameters
    ----------
    accel_S : ndarray, shape (N, 3) — calibrated specific force in S [m/s²]
    gyro_S : ndarray, shape (N, 3) — calibrated angular rate in S [rad/s]
    fs : float — sample rate [Hz]
    accel_bandwidth_hz, gyro_bandwidth_hz : float — −3 dB bandwidths [Hz] (fit range)
    accel_density, gyro_density : float — datasheet white-noise densities, one-sided [SI/√Hz]
    ci : float — confidence level of the intervals

    Returns
    -------
    list of ChannelNoise — accel x, y, z, then gyro x, y, z
    """
    out = []
    for kind, data, bw, dens in (("accel", accel_S, accel_bandwidth_hz, accel_density),
                                 ("gyro", gyro_S, gyro_bandwidth_hz, gyro_density)):
        data = np.asarray(data, float)
        if data.ndim != 2 or data.shape[1] != 3:
            raise ImubioError(f"characterise_channels: {kind} has shape {data.shape}; expected (N, 3)")
        for k, axis in enumerate("xyz"):
            curve = allan_deviation(data[:, k], fs, ci=ci, bandwidth_hz=bw)
            out.append(ChannelNoise(f"{kind} {axis}", kind, curve, noise_parameters(curve, bw), bw, dens))
    return out


#: Display units: (factor from SI, unit) for densities, bias instability and rate random walk.
_UG = 1e6 / STANDARD_GRAVITY  # m/s² → µg
_DISPLAY = {"accel": ((_UG, "µg/√Hz"), (_UG, "µg"), (_UG, "µg/√s")),
            "gyro": ((np.degrees(1.0), "(°/s)/√Hz"), (np.degrees(1.0) * 3600, "°/h"),
                     (np.degrees(1.0), "(°/s)/√s"))}


def noise_table(channels: list[ChannelNoise]) -> pd.DataFrame:
    """The noise coefficients of each channel in the units sensor datasheets use.

    White noise as the one-sided density (√2 · N, what a datasheet states) beside the
    datasheet's, bias instability B, the τ of the minimum, and the rate random walk K (NaN
    where the +½ slope does not show), each with its confidence interval.
    """
    rows = []
    for c in channels:
        (fd, ud), (fb, ub), (fk, uk) = _DISPLAY[c.kind]
        p, r2 = c.params, np.sqrt(2.0)
        rows.append({
            "channel": c.channel,
            "white density": p.density_one_sided * fd, "white low": p.white_ci[0] * r2 * fd,
            "white high": p.white_ci[1] * r2 * fd, "datasheet": c.datasheet_density * fd, "density unit": ud,
            "bias instability": p.bias_instability * fb, "BI low": p.bias_instability_ci[0] * fb,
            "BI high": p.bias_instability_ci[1] * fb, "BI unit": ub, "τ_min [s]": p.tau_min,
            "rate random walk": p.rate_random_walk * fk, "RRW unit": uk})
    return pd.DataFrame(rows).set_index("channel")
