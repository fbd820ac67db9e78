"""imubio.run.timeseries: the tables a run writes per trial, against the chain's own arrays."""

import numpy as np
import pandas as pd
import pytest

from imubio.chains.chain_cache import chain_result
from imubio.run import timeseries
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
    from imubio.chains import motion

    result = motion.run(load_study("data/real/broad/study_24.toml"))
    name = result.trial_names[0]
    table = timeseries.compared_table(result, name)
    c = result.comparisons[name]
    np.testing.assert_allclose(table[[f"omega_B_optical_{a} [rad/s]" for a in "xyz"]].to_numpy(),
                               c.omega_ref_B["low-pass"])
    assert set(table["used"]) <= {0, 1}


@pytest.mark.parametrize("extra", [{}, {"flag": [True, False, True, True]}, {"big": [10**12, 0, 1, 2]},
                                   {"a,b": [1.0, 2.0, 3.0, 4.0]}])
def test_write_csv_writes_the_bytes_pandas_writes(tmp_path, extra):
    # the reference is pandas' own writer with the same format; the fast path must not differ
    # by a byte (NaN empty, inf, -0, tiny and huge values, integers), and what it cannot write
    # alike (bools, integers of 10 digits, a name to quote) goes to pandas
    rng = np.random.default_rng(3)
    table = pd.DataFrame({"time_s": [0.0, 0.002, 0.004, 0.006],
                          "x [m/s^2]": [np.nan, -0.0, np.inf, -np.inf],
                          "y [rad/s]": rng.normal(size=4) * [1e-300, 1e-5, 1e5, 1e300],
                          "used": np.array([1, 0, 1, 1])} | extra)
    timeseries.write_csv(table, tmp_path / "fast.csv")
    table.to_csv(tmp_path / "pandas.csv", index=False, float_format="%.9g", lineterminator="\n")
    assert (tmp_path / "fast.csv").read_bytes() == (tmp_path / "pandas.csv").read_bytes()


def test_write_csv_of_a_twin_trial_is_pandas(twin_result, tmp_path):
    name = twin_result.trial_names[-1]  # the fast trial: saturated samples, NaN in the IMU's line
    for table in (timeseries.imu_table(twin_result, name), timeseries.compared_table(twin_result, name)):
        timeseries.write_csv(table, tmp_path / "fast.csv")
        table.to_csv(tmp_path / "pandas.csv", index=False, float_format="%.9g", lineterminator="\n")
        assert (tmp_path / "fast.csv").read_bytes() == (tmp_path / "pandas.csv").read_bytes()
