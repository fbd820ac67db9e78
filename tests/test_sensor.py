"""Tests of imubio.sensor: datasheet constants in SI, volts ⇄ physical, rails, filter lag."""

import numpy as np
import pytest
from scipy import signal

from imubio.errors import DegenerateInputError, ImubioError, StudyError
from imubio.sensor import (
    ADXL203,
    ADXRS150,
    STANDARD_GRAVITY,
    filter_lag_s,
    saturation_mask,
    spec_by_name,
    volts_to_physical,
)


def test_constants_adxl203_datasheet_in_si():
    # datasheet: ±1.7 g, 1000 mV/g, 2.5 V, 110 µg/√Hz, 50 Hz (as the study fits it)
    assert ADXL203.full_scale == pytest.approx(1.7 * 9.80665)
    # 1 V per 9.80665 m/s²: a 1 g input moves the output by exactly 1 V
    assert ADXL203.nominal_sensitivity * 9.80665 == pytest.approx(1.0)
    assert ADXL203.nominal_zero == 2.5
    assert ADXL203.noise_density == pytest.approx(110e-6 * 9.80665)
    assert ADXL203.bandwidth_hz == 50.0
    low, high = ADXL203.rails
    # the rails lie outside the specified range (full scale stays linear) and inside 0–5 V
    assert 0.0 < low < 2.5 - 1.7 < 2.5 + 1.7 < high < 5.0
    assert STANDARD_GRAVITY == 9.80665


def test_constants_adxrs150_datasheet_in_si():
    deg = np.pi / 180
    assert ADXRS150.full_scale == pytest.approx(150 * deg)
    # 12.5 mV per °/s → volts for 1 rad/s = 12.5e-3 * 57.2958
    assert ADXRS150.nominal_sensitivity == pytest.approx(12.5e-3 * 180 / np.pi)
    assert ADXRS150.noise_density == pytest.approx(0.05 * deg)
    assert ADXRS150.bandwidth_hz == 40.0
    # rails at ±180 °/s: 2.5 ∓ 180·12.5 mV
    assert ADXRS150.rails == pytest.approx((2.5 - 2.25, 2.5 + 2.25))


def test_spec_by_name_case_insensitive():
    assert spec_by_name(" adxl203 ") is ADXL203
    assert spec_by_name("ADXRS150") is ADXRS150


def test_spec_by_name_unknown_lists_known():
    with pytest.raises(StudyError, match="ADXL203, ADXRS150"):
        spec_by_name("MPU6050")
    assert issubclass(StudyError, ValueError) and issubclass(StudyError, ImubioError)


def test_volts_to_physical_per_axis():
    rng = np.random.default_rng(10)
    x = rng.normal(size=(50, 3))
    zero = np.array([2.4, 2.5, 2.6])
    sens = np.array([0.1, 0.11, 0.09])
    v = zero + x * sens
    np.testing.assert_allclose(volts_to_physical(v, zero, sens), x, atol=1e-12)
    # a scalar sensitivity and a 1-D sample
    np.testing.assert_allclose(volts_to_physical(v[0], zero, 0.1), (v[0] - zero) / 0.1)


def test_volts_to_physical_matrix_roundtrip():
    rng = np.random.default_rng(11)
    K = np.diag([0.1, 0.102, 0.098]) + 0.0015 * rng.normal(size=(3, 3))
    x = rng.normal(size=(40, 3))
    v = 2.5 + x @ K.T
    np.testing.assert_allclose(volts_to_physical(v, np.full(3, 2.5), K), x, atol=1e-12)


def test_volts_to_physical_bad_input_raises():
    v = np.zeros((5, 3))
    with pytest.raises(DegenerateInputError, match="zero_V"):
        volts_to_physical(v, np.zeros(2), 1.0)
    with pytest.raises(DegenerateInputError, match="sensitivity"):
        volts_to_physical(v, 0.0, np.zeros((2, 2)))
    with pytest.raises(DegenerateInputError, match="singular"):
        volts_to_physical(v, 0.0, np.ones((3, 3)))
    with pytest.raises(DegenerateInputError, match="non-zero"):
        volts_to_physical(v, 0.0, np.array([1.0, 0.0, 1.0]))


def test_saturation_mask_margin_and_nan():
    v = np.array([[0.25, 2.5, 4.75], [0.31, 4.69, np.nan], [0.29, 4.71, 2.5]])
    m = saturation_mask(v, ADXRS150.rails, margin_V=0.05)
    expected = np.array([[True, False, True], [False, False, False], [True, True, False]])
    np.testing.assert_array_equal(m, expected)
    assert m.dtype == bool


def test_saturation_mask_per_channel_rails():
    v = np.array([[1.0, 1.0]])
    rails = np.array([[0.0, 1.02], [0.0, 5.0]])
    np.testing.assert_array_equal(saturation_mask(v, rails, margin_V=0.05), [[True, False]])
    with pytest.raises(DegenerateInputError, match="rails"):
        saturation_mask(v, np.zeros((3, 2)))
    with pytest.raises(DegenerateInputError, match="low_V < high_V"):
        saturation_mask(v, (5.0, 0.0))


def test_filter_lag_matches_analog_group_delay():
    # independent: group delay −dφ/dω of H(s) = 1/(1 + sτ) at 0.1 Hz from scipy.signal.freqs
    for spec in (ADXL203, ADXRS150):
        tau = 1.0 / (2 * np.pi * spec.bandwidth_hz)
        w = 2 * np.pi * np.array([0.1, 0.1001])
        _, h = signal.freqs([1.0], [tau, 1.0], worN=w)
        gd = -np.diff(np.unwrap(np.angle(h)))[0] / np.diff(w)[0]
        assert filter_lag_s(spec) == pytest.approx(gd, rel=1e-4)
    assert filter_lag_s(ADXRS150) == pytest.approx(3.979e-3, abs=1e-6)


def test_flat_top_mask_finds_clipping_below_the_datasheet_rails():
    # A unit that clamps at 4.6 V (datasheet rail 4.75 V): a 12-bit quantised gyro output of
    # a fast movement. saturation_mask with the datasheet rails misses it; flat_top_mask finds
    # every clipped sample, and flags nothing in the quiet parts, whose noise (≈ 4 ADC steps)
    # repeats codes but never for long at full scale.
    from imubio.sensor import ADXRS150, flat_top_mask, saturation_mask

    rng = np.random.default_rng(90)
    fs, lsb = 500.0, 5.0 / 4096
    t = np.arange(0, 4, 1 / fs)
    true = 2.5 + 2.4 * np.exp(-((t - 2.0) / 0.15) ** 2)  # peaks at 4.9 V
    noisy = true + rng.normal(scale=0.005, size=t.size)
    clipped = np.minimum(noisy, 4.6)
    volts = (np.round(clipped / lsb) * lsb)[:, None]
    assert not saturation_mask(volts, ADXRS150.rails, margin_V=0.05).any()
    swing = 0.8 * ADXRS150.full_scale * ADXRS150.nominal_sensitivity
    mask = flat_top_mask(volts, min_run=5, centre=2.5, floor=swing)[:, 0]
    expected = noisy >= 4.6
    assert mask[expected].all()
    assert not mask[np.abs(t - 2.0) > 0.5].any()
