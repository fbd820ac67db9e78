"""imubio.timeseries: the tables a run writes per trial, against the chain's own arrays."""

import numpy as np
import pandas as pd
import pytest

from imubio import timeseries
from imubio.chain_cache import chain_result
from imubio.study import load_study


@pytest.fixture(scope="module")
def twin_result():
    return chain_result(load_study())


def test_the_imu_table_is_the_calibrated_imu_rotated_into_b(twin_result, tmp_path):
    name = twin_result.trial_names[0]
    table = timeseries.imu_table(twin_result, name)
    time, fs, omega_S, f_S = twin_result.imu_in_si(name)
    R = twin_result.R_B_S_of(name)
    # independent: scipy's rotation applied to each sample
    from scipy.spatial.transform import Rotation

    np.testing.assert_allclose(table[["gyr_x [rad/s]", "gyr_y [rad/s]", "gyr_z [rad/s]"]].to_numpy(),
                               Rotation.from_matrix(R).apply(omega_S), atol=1e-12)
    np.testing.assert_allclose(table["time_s"], time)
    np.testing.assert_allclose(np.diff(table["time_s"]), 1 / fs, rtol=1e-6)


def test_the_compared_table_holds_what_the_metrics_compare(twin_result, tmp_path):
    written = timeseries.write_timeseries(twin_result, tmp_path / "ts")
    assert len(written) == 2 * len(twin_result.trial_names)
    name = twin_result.trial_names[-1]
    table = pd.read_csv(tmp_path / "ts" / f"{name}_compared.csv")
    used = table["used"].to_numpy().astype(bool)
    imu = np.degrees(table[[f"omega_B_imu_{a} [rad/s]" for a in "xyz"]].to_numpy()[used])
    mk = np.degrees(table[[f"omega_B_markers_{a} [rad/s]" for a in "xyz"]].to_numpy()[used])
    # the RMSE from the file equals the chain's (9 digits written: far below its 3 shown)
    rmse = np.sqrt(np.mean((imu - mk) ** 2))
    metrics = twin_result.metrics()
    row = metrics[(metrics["trial"] == name) & (metrics["quantity"] == "omega_B")]
    pooled = np.sqrt(np.mean(row["rmse"].to_numpy() ** 2))
    assert rmse == pytest.approx(pooled, rel=1e-6)


def test_the_motion_chain_gives_its_headline_stage(tmp_path):
    from imubio import motion

    result = motion.run(load_study("data/real/broad/study_24.toml"))
    name = result.trial_names[0]
    table = timeseries.compared_table(result, name)
    c = result.comparisons[name]
    np.testing.assert_allclose(table[[f"omega_B_optical_{a} [rad/s]" for a in "xyz"]].to_numpy(),
                               c.omega_ref_B["low-pass"])
    assert set(table["used"]) <= {0, 1}
