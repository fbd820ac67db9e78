"""results.json and the per-trial table against the library's own result, recomputed independently."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from imubio import reproducibility, results
from imubio.study import load_study

#: results.json writes 6 significant digits: a value moves by at most half a unit of the last
WRITTEN = 0.5 * 10.0 ** (1 - reproducibility.DIGITS)


@pytest.fixture(scope="module")
def result():
    return results.run_pipeline(load_study())


@pytest.fixture(scope="module")
def doc(result):
    return json.loads(results.dumps(results.study_results(result)))


def test_results_metrics_equal_direct_numpy(result, doc):
    for name, c in result.comparisons.items():
        u = c.used
        d_omega = np.degrees(c.omega_imu_B[u] - c.omega_markers_B[u]).ravel()
        d_f = (c.f_imu_B[u] - c.f_markers_B[u]).ravel()
        trial = doc["trials"][name]
        assert trial["omega_B_rmse_deg_s"] == pytest.approx(np.sqrt(np.mean(d_omega ** 2)), rel=WRITTEN)
        assert trial["f_com_B_rmse_m_s2"] == pytest.approx(np.sqrt(np.mean(d_f ** 2)), rel=WRITTEN)
        r = np.corrcoef(c.omega_imu_B[u].ravel(), c.omega_markers_B[u].ravel())[0, 1]
        assert trial["omega_B_r"] == pytest.approx(r, rel=WRITTEN)
        assert trial["saturated_samples"] == int(np.count_nonzero(c.saturated))
    assert doc["trials"]["sts_fast_1"]["saturated_samples"] > 0  # the twin's fast rise clips


def test_results_calibration_equals_the_result(result, doc):
    s = doc["sensor"]
    np.testing.assert_allclose(s["accel_zero_V"], result.sensor_cal.accel.zero_V, rtol=WRITTEN)
    np.testing.assert_allclose(s["accel_K_V_per_mps2"], result.sensor_cal.accel.K, rtol=WRITTEN, atol=1e-15)
    np.testing.assert_allclose(s["gyro_zero_V"], result.sensor_cal.gyro.bias_V, rtol=WRITTEN)
    np.testing.assert_allclose(s["gyro_K_V_per_radps"], result.sensor_cal.gyro.K, rtol=WRITTEN, atol=1e-15)
    R = np.array(doc["R_B_S"])
    # each element written to ±5e-7: R Rᵀ − I within 2·3·5e-7 an entry
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=3e-6)
    assert np.linalg.det(R) == pytest.approx(1.0, abs=3e-6)
    assert doc["delay_gyro_s"] == pytest.approx(result.delay_gyro_s, rel=WRITTEN)
    np.testing.assert_allclose(doc["lever_arm_B_m"], result.lever_arm_B, rtol=WRITTEN)
    assert doc["marker_cutoff_hz"] == pytest.approx(result.cutoff_hz, rel=WRITTEN)
    assert "z = x × y" in doc["frames"]["S"]


def test_results_truth_errors_against_the_twins_truth(result, doc):
    truth = load_study().truth()
    err_ms = abs(doc["delay_gyro_s"] - truth["delay_gyro_s"]) * 1e3
    # both delays are written at 6 digits: 6.05 ms to 1e-6 ms each
    assert doc["truth_errors"]["delay_error_ms"] == pytest.approx(err_ms, abs=2e-6)
    assert doc["truth_errors"]["R_B_S_error_deg"] < doc["goals"]["R_B_S_error_deg"]


def test_results_dumps_is_byte_identical_and_relative():
    a = results.dumps(results.study_results(results.run_pipeline(load_study())))
    b = results.dumps(results.study_results(results.run_pipeline(load_study())))
    assert a == b
    assert str(load_study().path.parent) not in a
    assert "NaN" not in a and "Infinity" not in a


def test_results_agree_on_one_blas_thread(doc):
    # OpenBLAS shares large products among the cores (two here) and sums in another order on
    # one: every number agrees within its tolerance (docs/testing.md)
    code = ("import sys; from imubio import results as r; from imubio.study import load_study; "
            "sys.stdout.write(r.dumps(r.study_results(r.run_pipeline(load_study()))))")
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
    one = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    beyond = [d for d in reproducibility.compare(json.loads(one.stdout), doc) if not d.within]
    assert not beyond, "\n".join(reproducibility.summary(beyond))


def test_results_trials_table_one_row_a_trial(doc):
    table = results.trials_table(doc)
    assert list(table["trial"]) == list(doc["trials"])
    assert {"omega_B_rmse_x_deg_s", "f_com_B_rmse_z_m_s2", "delay_gyro_s", "R_B_S_error_deg"} <= set(table)
    assert table["omega_B_rmse_deg_s"].tolist() == [t["omega_B_rmse_deg_s"] for t in doc["trials"].values()]


def test_committed_results_are_the_default_studys_now(doc):
    # notebooks/results.json (make reproduce writes it; README's headline table is made
    # from it) must be what the library computes on data/study.toml today.
    from imubio import headline

    committed = results.load(headline.RESULTS)
    beyond = [d for d in reproducibility.compare(committed, doc) if not d.within]
    assert not beyond, "\n".join(reproducibility.summary(beyond))


def test_committed_results_compare_fails_on_a_physical_change(doc):
    # the comparison that passes above must see a change a lab would care about, in each kind
    # of quantity: 0.01 °/s of ω RMSE, 0.01° of R_B_S, 0.01 ms of delay, a flagged sample
    from imubio import headline

    committed = results.load(headline.RESULTS)
    for key, by in (("gyro_omega_rmse_dps", 0.01), ("R_B_S_error_deg", 0.01), ("delay_error_ms", 0.01)):
        moved = json.loads(json.dumps(doc))
        moved["truth_errors"][key] += by
        beyond = [d for d in reproducibility.compare(committed, moved) if not d.within]
        assert [d.path for d in beyond] == [f"/truth_errors/{key}"], key
    moved = json.loads(json.dumps(doc))
    moved["truth_errors"]["saturated_missed_samples"] += 1
    assert not all(d.within for d in reproducibility.compare(committed, moved))
