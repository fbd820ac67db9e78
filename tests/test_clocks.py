"""imubio.chains.clocks: the IMU clock's offset found from |ω| over a sweep of rates, offsets and noise."""

import numpy as np
import pytest

from imubio.chains.clocks import find_offset
from imubio.errors import DegenerateInputError


def _rises(t: np.ndarray, start: float = 3.0) -> np.ndarray:
    """|ω| [rad/s] of two sit-to-stand-like rises and a sit back: smooth bumps of 1–2.5 rad/s."""
    bump = lambda c, w, a: a * np.exp(-((t - c) / w) ** 2)  # noqa: E731
    return bump(start, 0.35, 2.0) + bump(start + 2.6, 0.5, 1.1) + bump(start + 5.1, 0.3, 2.5)


@pytest.mark.parametrize("fs_imu, fs_opt", [(50.0, 50.0), (100.0, 200.0), (256.0, 120.0), (1000.0, 200.0),
                                            (2000.0, 250.0), (148.148, 100.0)])
@pytest.mark.parametrize("offset", [0.0123, -37.25, 1_764_000_123.4567])
def test_the_offset_is_found_at_any_rates_and_clocks(fs_imu, fs_opt, offset):
    rng = np.random.default_rng(int(fs_imu) + int(fs_opt))
    sigma_opt, sigma_imu = 0.05, 0.005  # white noise [rad/s]: the markers' (differentiated), the gyro's
    t_opt = np.arange(0, 10, 1 / fs_opt)
    w_opt = _rises(t_opt) + sigma_opt * rng.standard_normal(t_opt.size)
    w_opt[int(2 * fs_opt):int(2.2 * fs_opt)] = np.nan  # a gap in the markers
    t_imu = np.arange(-4, 14, 1 / fs_imu)  # the IMU logs longer than the markers, on its own clock
    w_imu = _rises(t_imu) + sigma_imu * rng.standard_normal(t_imu.size)
    found = find_offset(t_imu + offset, w_imu, fs_imu, t_opt, w_opt, fs_opt)
    # the Cramér–Rao bound of a delay in white noise: σ_τ² = (σ²/fs) / ∫ ω̇² dt, both systems' noise;
    # 4σ, plus the 0.24 µs a clock since the epoch keeps in float64
    t = np.arange(0, 10, 1e-4)
    energy = np.sum(np.gradient(_rises(t), t) ** 2) * 1e-4
    sigma_tau = np.sqrt((sigma_opt ** 2 / fs_opt + sigma_imu ** 2 / fs_imu) / energy)
    assert abs(found.offset_s - offset) < 4 * sigma_tau + 1e-6, (found, sigma_tau)


def test_an_unrelated_recording_is_refused():
    t = np.arange(0, 10, 0.01)
    w = _rises(t)
    other = np.abs(np.sin(2 * np.pi * 0.9 * t)) * np.exp(-((t - 7) / 2) ** 2)
    with pytest.raises(DegenerateInputError, match="not of one recording|of two recordings"):
        find_offset(t + 50.0, other, 100.0, t, w, 100.0)
