"""imubio export --to bids: the twin's trials as a BIDS motion dataset, read back and validated."""

import json
import shutil
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from imubio.__main__ import main as cli_main
from imubio.chains import pipeline
from imubio.exports.bids_export import export_bids
from imubio.files.run_folders import RunError
from imubio.run.timeseries import imu_table
from imubio.study import load_study
from imubio.study.session import load_session


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    out = tmp_path_factory.mktemp("bids") / "dataset"
    study = load_study()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = pipeline.run(study)
    session = load_session(study.path)
    export_bids(session, out, chains={session.sensors[0]: result})  # a study of one: its segment names it
    return out, result


def test_each_trial_has_both_tracking_systems_with_their_sidecars(exported):
    out, result = exported
    desc = json.loads((out / "dataset_description.json").read_text())
    assert desc["BIDSVersion"].startswith("1.") and desc["DatasetType"] == "raw"
    scans = pd.read_csv(out / "sub-01" / "sub-01_scans.tsv", sep="\t")
    assert list(scans["trial"].unique()) == result.trial_names
    for run, name in enumerate(result.trial_names, 1):
        base = out / "sub-01" / "motion" / f"sub-01_task-sitToStand_tracksys-imu_run-{run}"
        channels = pd.read_csv(f"{base}_channels.tsv", sep="\t")
        samples = pd.read_csv(f"{base}_motion.tsv", sep="\t", header=None, names=list(channels["name"]))
        sidecar = json.loads(open(f"{base}_motion.json").read())
        assert sidecar["MotionChannelCount"] == len(channels) == samples.shape[1]
        assert set(channels["type"]) == {"LATENCY", "ACCEL", "GYRO"}
        # the numbers are the calibrated IMU in B that the run's time series holds (9 digits written)
        expected = imu_table(result, name)
        np.testing.assert_allclose(samples["rightThigh_gyr_z"], expected["gyr_z [rad/s]"], rtol=1e-8, atol=1e-12)
        np.testing.assert_allclose(samples["latency"], expected["time_s"], rtol=1e-8)
        assert sidecar["SamplingFrequency"] == pytest.approx(result.imu[name].fs)
        lag = scans.loc[(scans["trial"] == name) & scans["lag_rightThigh"].notna(), "lag_rightThigh"]
        assert float(lag.iloc[0]) == pytest.approx(result.delay_gyro_s, rel=1e-6)
        omc = out / "sub-01" / "motion" / f"sub-01_task-sitToStand_tracksys-omc_run-{run}"
        ch = pd.read_csv(f"{omc}_channels.tsv", sep="\t")
        q = pd.read_csv(f"{omc}_motion.tsv", sep="\t", header=None, names=list(ch["name"]), na_values="n/a")
        quat = q[[f"rightThigh_quat_{c}" for c in "xyzw"]].to_numpy()
        ok = np.isfinite(quat).all(axis=1)
        np.testing.assert_allclose(np.linalg.norm(quat[ok], axis=1), 1.0, atol=1e-8)


def test_an_earlier_export_is_replaced_whole_and_a_changed_file_refused(exported, tmp_path):
    out, result = exported
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    (copy / "README").write_text("edited\n")
    with pytest.raises(RunError, match="README"):
        session = load_session(load_study().path)
        export_bids(session, copy, chains={session.sensors[0]: result})


def test_the_cli_refuses_opensim_options_with_bids(tmp_path):
    with pytest.raises(SystemExit):
        cli_main(["export", "data/study.toml", "--out", str(tmp_path / "x"), "--to", "bids", "--sensor", "thigh"])


@pytest.mark.slow
def test_the_bids_validator_finds_no_error(exported):
    # the BIDS project's own validator (bids-validator-deno, run by deno), offline
    out, _ = exported
    exe = Path(sys.executable).with_name("bids-validator-deno")  # the environment's own (environment.txt)
    if not exe.exists():
        pytest.skip("bids-validator-deno is not installed")
    run = subprocess.run([exe, str(out), "--json"], capture_output=True, text=True, timeout=300)
    report = json.loads(run.stdout)
    errors = [i for i in report["issues"]["issues"] if i["severity"] == "error"]
    assert not errors, errors


@pytest.mark.slow
def test_the_knee_sessions_export_validates_with_every_sensor(tmp_path):
    exe = Path(sys.executable).with_name("bids-validator-deno")
    if not exe.exists():
        pytest.skip("bids-validator-deno is not installed")
    session = load_session(Path(__file__).resolve().parents[1] / "data" / "knee" / "study_knee.toml")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        export_bids(session, tmp_path / "knee")
    channels = pd.read_csv(next((tmp_path / "knee" / "sub-01" / "motion").glob("*tracksys-imu_run-1_channels.tsv")),
                           sep="\t", keep_default_na=False)
    assert set(channels["tracked_point"]) - {"n/a"} == {s.segment.name for s in session.studies.values()}
    report = json.loads(subprocess.run([exe, str(tmp_path / "knee"), "--json"], capture_output=True, text=True,
                                       timeout=300).stdout)
    assert not [i for i in report["issues"]["issues"] if i["severity"] == "error"]
