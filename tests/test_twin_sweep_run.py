"""The twin sweep through ``imubio run`` as a user runs it (issue 28, item 2's slow half): small knee
twins of other labs (left and right, other IMU and marker rates, other marker and channel labels,
other seeds) written by ``generate``, each session run by the command line into a tmp folder, and what
the run wrote checked against each twin's own truth: every sensor's goals in ``results.json`` and the
knee's angles frame by frame in ``joints/``. Slow: two runs of every notebook the session supports."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from imubio.chains import validation
from imubio.twin import TwinConfig, generate

ROOT = Path(__file__).resolve().parents[1]

#: Two labs that are not the default twin's: a left leg at 100/50 Hz and a right one at 1000/200 Hz,
#: each with its own labels (a lab's naming, not the twin's) and seed.
LABS = {
    "left_100_50": dict(seed=2801, side="left", imu_rate=100.0, point_rate=50.0,
                        cluster_labels=("LTH1", "LTH2", "LTH3", "LTH4"), proximal_label="LTROC",
                        lateral_distal_label="LKNE", medial_distal_label="LKNM",
                        accel_labels=("TH_ACC_X", "TH_ACC_Y", "TH_ACC_Z"),
                        gyro_labels=("TH_GYR_X", "TH_GYR_Y", "TH_GYR_Z"),
                        shank_cluster_labels=("LSH1", "LSH2", "LSH3", "LSH4"),
                        shank_landmark_labels=("LANK", "LMED", "LTIB", "LTIBM"),
                        shank_accel_labels=("SH_ACC_X", "SH_ACC_Y", "SH_ACC_Z"),
                        shank_gyro_labels=("SH_GYR_X", "SH_GYR_Y", "SH_GYR_Z")),
    "right_1000_200": dict(seed=2802, side="right", imu_rate=1000.0, point_rate=200.0,
                           cluster_labels=("T1", "T2", "T3", "T4"), proximal_label="GTR",
                           lateral_distal_label="KLAT", medial_distal_label="KMED",
                           accel_labels=("A1", "A2", "A3"), gyro_labels=("G1", "G2", "G3"),
                           shank_cluster_labels=("S1", "S2", "S3", "S4"),
                           shank_landmark_labels=("ALAT", "AMED", "TLAT", "TMED"),
                           shank_accel_labels=("SA1", "SA2", "SA3"), shank_gyro_labels=("SG1", "SG2", "SG3")),
}
#: Each sensor's goals on its own (docs/goals.md) that a small twin meets: R_B_S is left out, as a
#: small twin's short calibration recordings leave it 0.2-0.3° off (issue 28 item 5 is about that).
SENSOR_KEYS = ("com_force_rmse_mps2", "com_force_r")
#: The gyro's own error in the gyro-against-markers RMSE [°/s]: the ADXRS150's 0.05 (°/s)/√Hz white
#: noise over its 40 Hz single-pole band (0.05·√(π/2·40) = 0.40 °/s, no low-pass counted). At 50 Hz
#: markers the markers' own ω error reaches the 0.75 °/s goal (0.76-0.78 °/s against the truth), so the
#: RMSE is held to both errors together, √(markers² + gyro²), where that is above the goal.
GYRO_OWN_DPS = 0.40
#: The delay is found against the markers, between their samples: held to a tenth of a marker sample
#: (the default twin's 0.2 ms goal is a fiftieth of its 10 ms sample; 0.18-0.55 ms measured here).
DELAY_MARKER_SAMPLES = 0.1
#: The knee's goals on every natural rise [° RMSE], headings from the markers (docs/joint_angles.md).
KNEE_GOALS_DEG = validation.KNEE_GOALS_DEG
#: The markers' knee angles against the noise-free truth [° RMSE]: 0.1 mm marker noise on 7-10 cm
#: landmark spans is a few hundredths of a degree, filtered; 0.2° leaves room for 50 Hz markers.
MARKERS_TRUTH_DEG = 0.2


@pytest.fixture(scope="module", params=list(LABS))
def lab_run(request, tmp_path_factory):
    """One lab's twin generated and run through ``python -m imubio run`` (goals recorded, not
    enforced: they are set on the default twin)."""
    folder = tmp_path_factory.mktemp(request.param)
    generate(folder / "data", TwinConfig.small(shank=True, **LABS[request.param]), progress=False)
    out = folder / "run"
    proc = subprocess.run([sys.executable, "-m", "imubio", "run", str(folder / "data" / "study_knee.toml"),
                           "--out", str(out), "--no-html", "--record-goals", "--quiet", "--jobs", "2"],
                          capture_output=True, text=True, timeout=900, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "Traceback" not in proc.stderr
    return request.param, folder / "data", out


@pytest.mark.slow
def test_each_sensor_of_a_lab_meets_its_goals_against_its_truth(lab_run):
    name, _, out = lab_run
    doc = json.loads((out / "results.json").read_text(encoding="utf-8"))
    assert list(doc["sensors"]) == ["thigh", "shank"]
    for sensor, sdoc in doc["sensors"].items():
        measured = {k: v for k, v in sdoc["truth_errors"].items() if k in SENSOR_KEYS}
        assert set(measured) == set(SENSOR_KEYS), (name, sensor, sorted(sdoc["truth_errors"]))
        table = validation.check_goals(measured, segment_kind="shank" if sensor == "shank" else "thigh")
        applies = table["applies"] if "applies" in table else pd.Series(True, index=table.index)
        assert (table["pass"] | ~applies.astype(bool)).all(), (name, sensor, table)   # the thigh's own goals aside
        errors = sdoc["truth_errors"]
        both = np.hypot(errors["marker_omega_rmse_dps"], GYRO_OWN_DPS)
        gyro_bound = max(validation.GOALS["gyro_omega_rmse_dps"], both)
        assert errors["gyro_omega_rmse_dps"] <= gyro_bound, (name, sensor, errors)
        assert errors["delay_error_ms"] <= DELAY_MARKER_SAMPLES * 1e3 / LABS[name]["point_rate"], (name, sensor, errors)


@pytest.mark.slow
def test_a_labs_knee_angles_written_frame_by_frame_match_its_truth(lab_run):
    name, data, out = lab_run
    side = LABS[name]["side"]
    doc = json.loads((out / "results.json").read_text(encoding="utf-8"))
    joint = f"{side} knee"
    assert list(doc["joints"]) == [joint] and doc["joints"][joint]["side"] == side
    truth = json.loads((data / "truth" / "truth.json").read_text(encoding="utf-8"))
    natural = [n for n in doc["joints"][joint]["trials"] if validation.is_natural_trial(truth, n)]
    assert natural, doc["joints"][joint]["trials"]
    angles = ("flexion", "adduction", "internal_rotation")
    for trial in natural:
        written = pd.read_csv(out / "joints" / f"{side}_knee_{trial}.csv")
        true = pd.read_csv(data / "truth" / "shank" / f"{trial}_knee.csv")
        np.testing.assert_allclose(written["time_s"], true["time_s"], atol=5e-7)
        used = written["compared"].to_numpy(bool)
        assert used.sum() > 50, (name, trial)
        ref = true[[f"{a}_deg" for a in angles]].to_numpy()[used]
        markers = written[[f"{a}_markers_deg" for a in angles]].to_numpy()[used]
        imu = written[[f"{a}_imu_deg" for a in angles]].to_numpy()[used]
        markers_rmse = np.sqrt(np.mean((markers - ref) ** 2, axis=0))
        imu_rmse = np.sqrt(np.mean((imu - ref) ** 2, axis=0))
        assert (markers_rmse < MARKERS_TRUTH_DEG).all(), (name, trial, markers_rmse)
        for k, angle in enumerate(angles):
            assert imu_rmse[k] <= KNEE_GOALS_DEG[angle], (name, trial, angle, imu_rmse)
        # the sit-to-stand's knee, as the truth has it: seated near 90°, standing near straight
        assert true["flexion_deg"].max() > 80 and true["flexion_deg"].min() < 15
