"""results.json and the per-trial table against the library's own result, recomputed independently."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from imubio.run import reproducibility, results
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
    assert doc["marker_cutoff_hz"] == pytest.approx(result.marker_cutoff_hz, rel=WRITTEN)
    assert "z = x × y" in doc["frames"]["S"]


def test_results_truth_errors_against_the_twins_truth(result, doc):
    truth = load_study().truth()
    err_ms = abs(doc["delay_gyro_s"] - truth["delay_gyro_s"]) * 1e3
    # the error comes from the unrounded delay; the delay is written at 6 significant digits
    # (7.62346 ms: to 1e-5 ms, off by up to half of that), the error too (to 1e-7 ms), the
    # truth at 12
    unit_ms = 10.0 ** (np.floor(np.log10(doc["delay_gyro_s"])) + 1 - reproducibility.DIGITS) * 1e3
    assert doc["truth_errors"]["delay_error_ms"] == pytest.approx(err_ms, abs=0.5 * unit_ms + 1e-7)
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
    from imubio.report import headline

    committed = results.load(headline.RESULTS)
    beyond = [d for d in reproducibility.compare(committed, doc) if not d.within]
    assert not beyond, "\n".join(reproducibility.summary(beyond))


def test_committed_results_compare_fails_on_a_physical_change(doc):
    # the comparison that passes above must see a change a lab would care about, in each kind
    # of quantity: 0.01 °/s of ω RMSE, 0.01° of R_B_S, 0.01 ms of delay, a flagged sample
    from imubio.report import headline

    committed = results.load(headline.RESULTS)
    for key, by in (("gyro_omega_rmse_dps", 0.01), ("R_B_S_error_deg", 0.01), ("delay_error_ms", 0.01)):
        moved = json.loads(json.dumps(doc))
        moved["truth_errors"][key] += by
        beyond = [d for d in reproducibility.compare(committed, moved) if not d.within]
        assert [d.path for d in beyond] == [f"/truth_errors/{key}"], key
    moved = json.loads(json.dumps(doc))
    moved["truth_errors"]["saturated_missed_samples"] += 1
    assert not all(d.within for d in reproducibility.compare(committed, moved))


def _comparison(name, excluded_moving: float):
    """A trial of 1000 samples moving at 30 °/s over samples 400–599, the gyro's metrics losing
    the first ``excluded_moving`` of that movement to a rail and its guard band."""
    from imubio.comparison import TrialComparison

    n = 1000
    omega = np.zeros((n, 3))
    omega[400:600, 2] = np.radians(30.0)
    excluded = np.zeros(n, bool)
    excluded[400:400 + int(200 * excluded_moving)] = True
    used = ~excluded
    noisy = omega + np.radians(0.5) * np.random.default_rng(len(name)).standard_normal((n, 3))
    f = np.tile([0.0, 9.81, 0.0], (n, 1))
    return TrialComparison(name, np.arange(n) / 100.0, noisy, omega, f, f, used, excluded, excluded)


def test_movement_coverage_says_what_the_metrics_cover_and_leaves_the_rest_out_of_the_pool():
    from imubio.comparison import covering, pooled_metrics
    from imubio.errors import DegenerateInputError

    full, clipped = _comparison("rise", 0.0), _comparison("fast", 0.8)
    assert full.movement_coverage == 1.0 and clipped.movement_coverage == pytest.approx(0.2)
    assert full.coverage_warning() is None
    assert clipped.coverage_warning() == (
        "trial 'fast': its metrics cover 20% of the movement (40 of 200 samples above 10 °/s; 160 saturated or "
        "in a guard band, 0 at an edge or in a marker gap): they describe the still parts, not the movement, and "
        "the trial is left out of the pooled numbers. Record it with a gyro of a wider range (and give "
        "imu.gyro_rails), or leave it out of sit_to_stand.files")
    both = {"rise": full, "fast": clipped}
    assert list(covering(both)) == ["rise"]
    # by default every trial is pooled (today's numbers); asked, the uncovered one is left out
    assert pooled_metrics(both).loc["omega_B", "n"] == 3 * int(full.used.sum() + clipped.used.sum())
    assert pooled_metrics(both, min_coverage=0.5).equals(pooled_metrics({"rise": full}))
    with pytest.raises(DegenerateInputError, match="no trial's metrics cover 50% of its movement"):
        pooled_metrics({"fast": clipped}, min_coverage=0.5)


def test_the_twins_clipped_fast_rise_covers_a_tenth_of_its_movement(result, doc):
    coverage = result.movement_coverage()
    assert coverage["sts_fast_1"] < 0.2 and all(v == 1.0 for n, v in coverage.items() if n != "sts_fast_1")
    # asked not to, results.json pools every trial and says nothing of coverage (the documents before issue 28)
    every = json.loads(results.dumps(results.study_results(result, movement_coverage=False)))
    assert "movement_coverage" not in every["trials"]["sts_fast_1"] and "trials" not in every["pooled"]
    assert every["pooled"]["omega_B_rmse_deg_s"] == pytest.approx(result.pooled_metrics().loc["omega_B", "rmse"],
                                                                  rel=1e-5)
    # by default (what imubio run and make reproduce write), the fast rise carries its coverage, is
    # warned about and left out of the pool, and the goals' figures pool the same trials
    covered = doc
    committed = json.loads((Path(__file__).resolve().parents[1] / "notebooks" / "results.json").read_text("utf-8"))
    assert committed["trials"]["sts_fast_1"]["movement_coverage"] == pytest.approx(coverage["sts_fast_1"], rel=1e-5)
    assert committed["pooled"]["trials"] == [n for n in doc["trials"] if n != "sts_fast_1"]
    truth = covered["truth_errors"]
    assert truth["gyro_omega_rmse_dps"] == pytest.approx(covered["pooled"]["omega_B_rmse_deg_s"], rel=1e-5)
    assert truth["com_force_r"] == pytest.approx(covered["pooled"]["f_com_B_r"], rel=1e-5)
    assert covered["trials"]["sts_fast_1"]["movement_coverage"] == pytest.approx(coverage["sts_fast_1"], rel=1e-5)
    assert covered["pooled"]["trials"] == [n for n in doc["trials"] if n != "sts_fast_1"]
    natural = result.pooled_metrics(min_coverage=0.5)
    assert covered["pooled"]["omega_B_rmse_deg_s"] == pytest.approx(natural.loc["omega_B", "rmse"], rel=1e-5)
    assert any(w.startswith("trial 'sts_fast_1': its metrics cover 10% of the movement") for w in covered["warnings"])
    assert "movement_coverage" in results.trials_table(covered)
    assert {k: v for k, v in covered.items() if k not in ("trials", "pooled", "warnings")} == {
        k: v for k, v in every.items() if k not in ("trials", "pooled", "warnings")}
