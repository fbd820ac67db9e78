"""imubio.characterisation.noise against analytic cases: white noise of known density, a random
walk of known rate, a first-order Gauss–Markov process and flicker noise of known level.

Tolerances are the Allan deviation's own confidence intervals at 3σ (99.73 %), from
allantools' equivalent degrees of freedom: a seed fails them about once in 370.
"""

from pathlib import Path

import numpy as np
import pytest

from imubio.characterisation import noise
from imubio.errors import ImubioError
from imubio.study import load_study

CI3 = 0.9973


def _flicker(rng, n, fs, B):
    """Flicker noise of two-sided PSD B²/(2πf) (one-sided B²/(πf)), by shaping white noise in
    frequency over 16× the record and keeping the first n samples: an independent
    construction of the bias-instability term."""
    m = 16 * n
    f = np.fft.rfftfreq(m, 1 / fs)
    amp = np.zeros_like(f)
    amp[1:] = np.sqrt(B ** 2 / (np.pi * f[1:]) * m * fs / 4)
    spec = amp * (rng.normal(size=f.size) + 1j * rng.normal(size=f.size))
    return np.fft.irfft(spec, m)[:n]


def test_oadev_matches_the_definition_at_one_tau():
    rng = np.random.default_rng(11)
    x = rng.normal(size=5000)
    ad = noise.allan_deviation(x, 1.0)
    m = int(ad.tau[5])
    y = np.convolve(x, np.ones(m) / m, mode="valid")       # averages over every window of m
    direct = np.sqrt(0.5 * np.mean((y[m:] - y[:-m]) ** 2))
    np.testing.assert_allclose(ad.adev[5], direct, rtol=1e-10)


def test_white_noise_density_read_at_one_second():
    rng = np.random.default_rng(1)
    fs, N = 100.0, 0.004                                     # two-sided density [unit·√s]
    x = rng.normal(size=360_000) * N * np.sqrt(fs)
    ad = noise.allan_deviation(x, fs, ci=CI3)
    p = noise.noise_parameters(ad)
    assert p.white_ci[0] <= N <= p.white_ci[1]
    assert p.white_ci[1] / p.white_ci[0] < 1.07              # an hour: EDF ≈ 5000 at 1 s, ±3σ ≈ ±3 %
    assert p.density_one_sided == pytest.approx(np.sqrt(2) * p.white)
    assert np.isnan(p.rate_random_walk)                      # no +½ slope in white noise
    # every point on the −½ line within its interval
    truth = N / np.sqrt(ad.tau)
    assert np.all((ad.low <= truth) & (truth <= ad.high))
    assert np.all(ad.alpha == 0)


def test_rate_random_walk_of_known_rate():
    rng = np.random.default_rng(2)
    fs, K = 10.0, 2e-4
    x = np.cumsum(rng.normal(size=72_000)) * K / np.sqrt(fs) + rng.normal(size=72_000) * 1e-3
    ad = noise.allan_deviation(x, fs, ci=CI3)
    p = noise.noise_parameters(ad)
    assert p.rate_random_walk_ci[0] <= K <= p.rate_random_walk_ci[1]
    assert ad.alpha[-1] == -2


def test_gauss_markov_matches_its_analytic_allan_deviation():
    rng = np.random.default_rng(3)
    fs, sigma_b, T = 10.0, 0.01, 50.0
    n = 72_000
    phi = np.exp(-1 / (fs * T))
    e = rng.normal(size=n) * sigma_b * np.sqrt(1 - phi ** 2)
    x = np.empty(n)
    x[0] = rng.normal() * sigma_b
    for k in range(1, n):                                    # exact discrete first-order GM
        x[k] = phi * x[k - 1] + e[k]
    ad = noise.allan_deviation(x, fs, ci=CI3)
    u = ad.tau / T
    truth = np.sqrt(sigma_b ** 2 / u ** 2 * (2 * u - 3 + 4 * np.exp(-u) - np.exp(-2 * u)))
    inside = (ad.low <= truth) & (truth <= ad.high)
    assert inside.mean() >= 0.9, np.column_stack([ad.tau, ad.adev / truth])[~inside]


def test_flicker_level_read_from_the_flat_minimum():
    rng = np.random.default_rng(4)
    fs, n, N, B = 10.0, 72_000, 0.01, 0.003
    x = rng.normal(size=n) * N * np.sqrt(fs) + _flicker(rng, n, fs, B)
    p = noise.noise_parameters(noise.allan_deviation(x, fs, ci=CI3))
    assert p.bias_instability_ci[0] <= B <= p.bias_instability_ci[1]
    assert p.white_ci[0] <= N <= p.white_ci[1]
    assert p.bias_instability_plain >= p.bias_instability  # the plain reading carries the white part
    assert 0.66 < noise.FLICKER_FACTOR < 0.67


def test_fit_starts_above_the_bandwidth_limit():
    rng = np.random.default_rng(5)
    p = noise.noise_parameters(noise.allan_deviation(rng.normal(size=20_000), 100.0), bandwidth_hz=40.0)
    assert p.fit_range_s[0] >= noise.BANDWIDTH_LIMIT / 40.0


@pytest.mark.parametrize("bad, match", [(np.ones(50), "at least 100"), (np.ones((500, 2)), "one channel"),
                                        (np.r_[np.ones(300), np.nan], "not finite")])
def test_bad_input_is_refused_with_a_reason(bad, match):
    with pytest.raises(ImubioError, match=match):
        noise.allan_deviation(bad, 10.0)


def test_characterise_noise_needs_a_still_recording(tmp_path):
    from dataclasses import replace

    from imubio.chains import pipeline
    from imubio.errors import StudyError
    from imubio.study import load_study
    study = load_study()
    assert [r.name for r in study.noise] == ["still"]
    with pytest.raises(StudyError, match=r"no \[noise\] recording"):
        pipeline.characterise_noise(replace(study, noise=()), None)


def test_noise_table_units_and_rows():
    rng = np.random.default_rng(9)
    acc = rng.normal(size=(20_000, 3)) * 1e-3 * np.sqrt(10.0)
    gyr = rng.normal(size=(20_000, 3)) * 1e-3 * np.sqrt(10.0)
    chans = noise.characterise_channels(acc, gyr, 10.0, accel_bandwidth_hz=50.0, gyro_bandwidth_hz=40.0,
                                        accel_density=1e-3, gyro_density=1e-3)
    table = noise.noise_table(chans)
    assert list(table.index) == ["accel x", "accel y", "accel z", "gyro x", "gyro y", "gyro z"]
    assert set(table["density unit"]) == {"µg/√Hz", "(°/s)/√Hz"}
    # one-sided density √2·N of white noise of two-sided density 1e-3 m/s² = 144 µg/√Hz
    np.testing.assert_allclose(table.loc["accel x", "white density"], np.sqrt(2) * 1e-3 / 9.80665 * 1e6, rtol=0.05)


@pytest.mark.parametrize("record, says", [("sts_natural_1.c3d", r"is 7\.03 s long"),
                                          ("characterisation.c3d", "is not still: the gyro turns at")])
def test_a_noise_record_too_short_or_not_still_is_refused(tmp_path, record, says):
    # a sit-to-stand trial or the static set (it turns) listed as [noise]: no Allan deviation
    # is printed as measured from them
    from imubio.chains import unit
    from imubio.errors import StudyError

    data = Path(__file__).resolve().parents[1] / "data"
    for c3d in data.glob("*.c3d"):
        (tmp_path / c3d.name).symlink_to(c3d)
    text = (data / "study.toml").read_text().replace('files = ["still.c3d"]', f'files = ["{record}"]')
    (tmp_path / "study.toml").write_text(text.replace('ground_truth = "truth/truth.json"', ""))
    study = load_study(tmp_path / "study.toml")
    with pytest.raises(StudyError, match=says):
        unit.characterise_noise(study, unit.characterise_sensor(study))


def test_a_short_noise_record_warns_that_its_long_times_are_not_resolved(monkeypatch):
    # the twin's 2 h still cut to 5 min: the white noise is there, the bias instability is not
    from imubio.chains import checks
    from imubio.errors import DataQualityWarning

    rng = np.random.default_rng(5)
    omega = np.radians(rng.normal(0, 0.3, (300 * 100, 3)))
    with pytest.warns(DataQualityWarning, match="5 min long: its white noise is measured"):
        checks.noise_record("still", omega, 100.0)
    checks.noise_record("still", np.radians(rng.normal(0, 0.3, (700 * 10, 3))), 10.0)   # 11.7 min: fine


def test_allan_deviation_of_a_short_record_says_how_long_and_where_to_give_it():
    from imubio.characterisation.noise import allan_deviation
    from imubio.errors import ImubioError

    with pytest.raises(ImubioError, match=r"20 samples \(0.2 s at 100 Hz\).*10 minutes or more.*\[noise\] files"):
        allan_deviation(np.zeros(20), 100.0)
