"""Studies of several sensors (``[[sensors]]``, imubio.study.session): the study file, each sensor's
study and chain, ``results.json`` and ``trials.csv`` keyed by sensor, the joints, a run, and
the errors a user meets writing one."""

import json
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from imubio.chains import joint_imu, pipeline
from imubio.errors import StudyError
from imubio.run import results
from imubio.run.runner import RunError, run_study
from imubio.study import SENSOR_ENV, load_study
from imubio.study.session import load_session

DATA = Path(__file__).resolve().parents[1] / "data"
KNEE = DATA / "knee"
GAITMAP = DATA / "real" / "gaitmap"
#: The keys docs/results.md documents for a one-sensor study's results.json (format version 2),
#: which a one-sensor document keeps (earlier analyses read them).
ONE_SENSOR_KEYS = {"format", "format_version", "alignment", "study", "study_file", "frames", "imu_units",
                   "trials", "warnings", "sensor", "R_B_S", "R_B_S_predicted_error_deg", "lab_up_G",
                   "lab_vertical", "delay_gyro_s", "delay_accel_s", "lever_arm_B_m", "lever_arm_source",
                   "marker_cutoff_hz", "pooled", "truth_errors", "goals"}


def _quiet(fn, *args, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return fn(*args, **kw)


def _same_study(a, b):
    """Two studies that read the same recordings the same way (names and paths of the file aside)."""
    for field in ("segment", "imu", "characterisation", "poses", "sit_to_stand", "optical", "alignment",
                  "ground_truth", "max_gap_s", "max_delay_s", "marker_cutoff_hz", "noise"):
        assert repr(getattr(a, field)) == repr(getattr(b, field)), field


# ----------------------------------------------------------------------------- the study file

def test_one_sensor_study_is_a_session_of_one_sensor_read_as_before():
    session = load_session(DATA / "study.toml")
    assert not session.listed and session.joints == ()
    (study,) = session.studies.values()
    assert repr(study) == repr(load_study(DATA / "study.toml")) and study.sensor is None


@pytest.mark.parametrize("sensor, alone", [("thigh", "study.toml"), ("shank", "study_shank.toml")])
def test_each_sensor_of_the_knee_session_is_its_one_sensor_study(sensor, alone):
    """The twin writes the session and the one-sensor files apart; they name the same things."""
    session = load_session(KNEE / "study_knee.toml")
    assert session.sensors == ("thigh", "shank")
    assert session.study(sensor).sensor == sensor
    _same_study(session.study(sensor), load_study(KNEE / alone))


def test_load_study_picks_one_sensor_by_argument_or_environment(monkeypatch):
    path = KNEE / "study_knee.toml"
    with pytest.raises(StudyError, match="lists the sensors thigh, shank; say whose"):
        load_study(path)
    monkeypatch.setenv(SENSOR_ENV, "shank")
    assert load_study(path).segment.kind == "shank"
    assert load_study(path, sensor="thigh").segment.kind == "thigh"
    with pytest.raises(StudyError, match="no sensor 'shnak'.*did you mean 'shank'"):
        load_study(path, sensor="shnak")
    monkeypatch.setenv(SENSOR_ENV, "shnak")  # a wrong name in the environment is named as coming from it
    with pytest.raises(StudyError, match=rf"no sensor 'shnak' \({SENSOR_ENV}=shnak\); it lists thigh, shank; "
                                         rf"set {SENSOR_ENV} to one of them; did you mean 'shank'"):
        load_study(path)


def _session_file(tmp_path) -> Path:
    """A copy of the knee session's study file in ``tmp_path``, naming the recordings where they are."""
    body = (KNEE / "study_knee.toml").read_text()
    for name in {p.name for p in KNEE.glob("*.c3d")}:
        body = body.replace(f'"{name}"', json.dumps(str(KNEE / name)))
    out = tmp_path / "knee.toml"
    out.write_text(body.replace('"truth/', f'"{KNEE}/truth/'))
    return out


@pytest.mark.parametrize("edit, message", [
    (lambda b: b.replace('accel_model = "ADXL203"', 'accel_modle = "ADXL203"', 1),
     r"sensor 'thigh': \[sensors.imu\] has an unknown key 'accel_modle'; did you mean 'accel_model'"),
    (lambda b: b.replace('cluster = ["RSC1", "RSC2", "RSC3", "RSC4"]', 'cluster = ["RSC1", "RSC2"]'),
     r"sensor 'shank': segment.cluster names 2 marker"),
    (lambda b: b.replace('name = "shank"', 'name = "thigh"'), r"two sensors of \[\[sensors\]\] are named 'thigh'"),
    # a table of the session's, not a sensor's: no sensor is blamed
    (lambda b: b.replace("max_gap_s = 0.1", "max_gap_s = -1"), r"knee.toml: filters.max_gap_s is -1"),
    (lambda b: b.replace('name = "shank"', 'name = "left shank"'),
     r"sensor 2 of \[\[sensors\]\] has name = 'left shank'"),
    (lambda b: b.replace('name = "shank"', 'name = "figures"'), r"sensor 2 .*so not 'figures'"),
    (lambda b: b[:b.index("[poses]")] + b[b.index("[[joints]]"):].replace("[[joints]]", "# no joints").replace(
        "joint = ", "# ").replace("proximal = ", "# ").replace("distal = ", "# "),
     r"lists \[\[sensors\]\] but no trials or static poses"),
    (lambda b: b.replace('[[sensors]]\nname = "thigh"', '[imu]\nsource = "c3d"\n\n[[sensors]]\nname = "thigh"', 1),
     r"\[imu\] belongs to a sensor: move it"),
    (lambda b: b.replace('\n[sensors.imu]\nsource = "c3d"\nunits = "V"\naccel_channels = ["SHK_AX"', '\n[sensors.imx]\n'
                         'source = "c3d"\nunits = "V"\naccel_channels = ["SHK_AX"'),
     r"sensor 'shank'.*unknown key 'imx'.*did you mean 'imu'"),
    (lambda b: b.replace('proximal = "thigh"\ndistal = "shank"', 'proximal = "shank"\ndistal = "thigh"'),
     r"the knee joins a thigh \(proximal\) and a shank \(distal\), but sensor 'shank' is on a 'shank'"),
    (lambda b: b.replace('distal = "shank"', 'distal = "shin"'), r"distal = 'shin', which is not one of the sensors"),
    (lambda b: b.replace('joint = "knee"', 'joint = "elbow"'), r"joint = 'elbow'; it must be one of 'hip', 'knee'"),
    (lambda b: b.replace('side = "right"\nkind', 'side = "left"\nkind').replace(
        'kind = "shank"\nside = "right"', 'kind = "shank"\nside = "left"'),
     r"joins a right and a left segment \(sensor 'thigh': right thigh, right; sensor 'shank': right shank, left\); "
     r"a joint joins two segments of one side: correct \[sensors.segment\] side of the wrong one"),
])
def test_a_wrong_session_file_says_what_and_whose(tmp_path, edit, message):
    path = _session_file(tmp_path)
    before = path.read_text()
    path.write_text(edit(before))
    assert path.read_text() != before, "the edit did not apply"
    with pytest.raises(StudyError, match=message):
        load_session(path)


def test_joints_without_sensors_are_refused(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text((DATA / "study.toml").read_text().replace('"truth/', f'"{DATA}/truth/').replace(
        'files = ["', f'files = ["{DATA}/').replace('", "', f'", "{DATA}/')
        + '\n[[joints]]\njoint = "knee"\nproximal = "a"\ndistal = "b"\n')
    with pytest.raises(StudyError, match=r"\[\[joints\]\] join the segments of two sensors"):
        load_session(path)


# ----------------------------------------------------------------------------- results

@pytest.fixture(scope="module")
def knee_run(tmp_path_factory):
    """``imubio run`` on the knee session without notebooks: the results a run writes."""
    out = _quiet(run_study, KNEE / "study_knee.toml", tmp_path_factory.mktemp("knee") / "run", progress=False,
                 notebooks=False)
    return out, results.load(out / "results.json")


def test_one_sensor_results_keep_the_documented_keys():
    doc = results.study_results(_quiet(pipeline.run, load_study(DATA / "study.toml")))
    assert doc["format_version"] == results.FORMAT_VERSION == 3
    assert ONE_SENSOR_KEYS <= set(doc) and "sensors" not in doc and "joints" not in doc


def test_session_results_are_each_sensors_one_sensor_results(knee_run):
    """Keyed by sensor: each entry is what the sensor's own one-sensor study gives (its name aside)."""
    out, doc = knee_run
    assert list(doc["sensors"]) == ["thigh", "shank"] and doc["format_version"] == 3
    for sensor, alone in (("thigh", "study.toml"), ("shank", "study_shank.toml")):
        own = json.loads(results.dumps(results.study_results(_quiet(pipeline.run, load_study(KNEE / alone)))))
        mine = doc["sensors"][sensor]
        assert mine["trials"] == own["trials"] and mine["R_B_S"] == own["R_B_S"]
        assert mine["sensor"] == own["sensor"] and mine["truth_errors"] == own["truth_errors"]
        assert results.load(out / sensor / "results.json") == mine  # each sensor's folder: a one-sensor run
    table = pd.read_csv(out / "trials.csv")
    assert list(table.columns[:3]) == ["study", "sensor", "alignment"]
    assert list(zip(table["sensor"], table["trial"], strict=True)) == [
        (s, t) for s in ("thigh", "shank") for t in ("sts_natural_1", "sts_natural_2", "sts_natural_3", "sts_fast_1")]


def test_session_run_writes_each_joints_angles_frame_by_frame(knee_run):
    # joints/<joint>_<trial>.csv: time [s] and each angle from the IMUs and the markers [°], the
    # curves results.json summarises; they are JointTrial's, to the digits written
    out, doc = knee_run
    apart = joint_imu.compare_joint(_quiet(pipeline.run, load_study(KNEE / "study.toml")),
                                    _quiet(pipeline.run, load_study(KNEE / "study_shank.toml")))
    files = sorted(p.name for p in (out / "joints").glob("*.csv"))
    assert files == sorted(f"right_knee_{n}.csv" for n in apart)
    for name, trial in apart.items():
        table = pd.read_csv(out / "joints" / f"right_knee_{name}.csv")
        assert list(table.columns) == ["time_s"] + [f"{a}_{s}_deg" for s in ("imu", "markers") for a in (
            "flexion", "adduction", "internal_rotation")] + ["compared", "gyro_saturated"]
        np.testing.assert_allclose(table["time_s"], trial.time, atol=5e-7)
        np.testing.assert_allclose(table[["flexion_imu_deg", "adduction_imu_deg", "internal_rotation_imu_deg"]],
                                   trial.angles_imu, atol=5e-4)
        assert table["compared"].sum() == trial.used.sum()
    # a sit-to-stand: the knee flexes tens of degrees in the seated start
    assert table["flexion_markers_deg"].max() > 60


def test_session_joint_results_equal_the_two_studies_compared_apart(knee_run):
    _, doc = knee_run
    joint = doc["joints"]["right knee"]
    assert (joint["joint"], joint["proximal_sensor"], joint["distal_sensor"]) == ("knee", "thigh", "shank")
    apart = joint_imu.compare_joint(_quiet(pipeline.run, load_study(KNEE / "study.toml")),
                                    _quiet(pipeline.run, load_study(KNEE / "study_shank.toml")))
    for name, trial in apart.items():          # results.json holds 6 significant digits
        for key, value in trial.metrics().items():
            assert joint["trials"][name][key] == pytest.approx(value, rel=5e-6, abs=1e-12), (name, key)
    # the Bland–Altman of the peak flexion leaves out the trial whose thigh gyro clips
    clipped = [n for n, t in joint["trials"].items() if t["saturated_samples"] > 0]
    assert clipped and set(joint["peak_flexion_trials"]).isdisjoint(clipped)
    assert joint["peak_flexion_agreement"]["n_trials"] == len(apart) - len(clipped)


def test_gaitmap_both_feet_in_one_study_and_one_run(tmp_path):
    out = _quiet(run_study, GAITMAP / "study_feet.toml", tmp_path / "feet", progress=False, notebooks=False)
    doc = results.load(out / "results.json")
    assert list(doc["sensors"]) == ["left_foot", "right_foot"] and doc["joints"] == {}
    for sensor, alone in (("left_foot", "study_left_foot.toml"), ("right_foot", "study_right_foot.toml")):
        own = json.loads(results.dumps(results.study_results(_quiet(pipeline.run, load_study(GAITMAP / alone)))))
        assert doc["sensors"][sensor]["trials"] == own["trials"], sensor
        assert doc["sensors"][sensor]["alignment"] == "motion"
    lag = [doc["sensors"][s]["trials"]["walking"]["lag_s"] for s in doc["sensors"]]
    assert np.isfinite(lag).all()


def test_a_sensor_whose_markers_are_missing_is_named_in_the_run_error(tmp_path):
    path = _session_file(tmp_path)
    path.write_text(path.read_text().replace('"RSC4"', '"RSC9"'))
    with pytest.raises(RunError, match=r"sensor 'shank'.*RSC9.*correct sensor 'shank''s labels, or leave the trial"):
        _quiet(run_study, path, tmp_path / "run", progress=False, notebooks=False)
    assert not (tmp_path / "run").exists()


@pytest.mark.slow
def test_run_on_the_knee_session_writes_each_sensor_and_the_joint_report(tmp_path):
    out = _quiet(run_study, KNEE / "study_knee.toml", tmp_path / "run", progress=False, html=True)
    for sensor in ("thigh", "shank"):
        notebooks = sorted(p.name for p in (out / sensor).glob("*.ipynb"))
        assert notebooks == ["01_sensor_characterisation.ipynb", "02_five_pose_calibration.ipynb",
                             "03_reference_angular_velocity.ipynb", "04_sit_to_stand_comparison.ipynb",
                             "07_outlook_imu_only.ipynb"], notebooks
        assert any((out / sensor / "figures").glob("*.png"))
    assert (out / "09_knee_angles.ipynb").is_file() and (out / "09_knee_angles.html").is_file()
    figs = sorted(p.name for p in (out / "figures").glob("*.png"))
    assert "knee_peak_flexion_bland_altman.png" in figs and any(f.startswith("knee_angles_") for f in figs)
    doc = results.load(out / "results.json")
    assert set(doc["notebook_warnings"]) == {"09_knee_angles.ipynb"}
    assert "notebook_warnings" in doc["sensors"]["shank"]


def test_export_takes_one_sensor_of_a_session_or_the_whole_session(tmp_path):
    import subprocess
    import sys

    cmd = [sys.executable, "-m", "imubio", "export", str(KNEE / "study_knee.toml"), "--quiet"]
    proc = subprocess.run(cmd + ["--out", str(tmp_path / "shank"), "--sensor", "shank"], capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    manifest = json.loads((tmp_path / "shank" / "opensim_export.json").read_text())
    assert manifest["columns"] == ["tibia_r_imu"]
    assert (tmp_path / "shank" / "sts_natural_1_orientations.sto").is_file()
    # without --sensor: the whole session in one OpenSense folder
    proc = subprocess.run(cmd + ["--out", str(tmp_path / "session")], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    manifest = json.loads((tmp_path / "session" / "opensim_export.json").read_text())
    assert manifest["columns"] == {"thigh": "femur_r_imu", "shank": "tibia_r_imu"}
    assert (tmp_path / "session" / "imuPlacer_setup.xml").is_file()


def test_joint_report_refuses_a_session_without_joints(tmp_path):
    """Notebook 09 on sensors without [[joints]], or on a one-sensor study, says what is missing
    (before it would concatenate no joints into a bare pandas error)."""
    from imubio.chains.joint_imu import compare_session

    path = _session_file(tmp_path)
    body = path.read_text()
    path.write_text(body[:body.index("[[joints]]")])
    with pytest.raises(StudyError, match=r"knee.toml: lists the sensors thigh, shank but no \[\[joints\]\]; "
                                         r"add a \[\[joints\]\] table"):
        compare_session(load_session(path), {})
    with pytest.raises(StudyError, match=r"study.toml: is a study of one sensor; joint angles need two "
                                         r"sensors listed as \[\[sensors\]\]"):
        compare_session(load_session(KNEE / "study.toml"), {})


def test_export_of_a_session_writes_the_session_or_takes_one_sensor(tmp_path, monkeypatch, capsys):
    """``imubio export`` on a session of several sensors: the whole session without --sensor (its
    heading options passed on); with --sensor, that sensor's study alone."""
    from imubio.__main__ import main
    from imubio.exports import opensense_session, opensim_export

    path = _session_file(tmp_path)
    monkeypatch.delenv(SENSOR_ENV, raising=False)
    sessions = []
    monkeypatch.setattr(opensense_session, "export_session", lambda session, out, **kw: sessions.append(kw) or [])
    assert main(["export", str(path), "--out", str(tmp_path / "exp"), "--quiet", "--heading", "base",
                 "--heading-base", "shank"]) == 0
    assert sessions == [{"heading": "base", "base": "shank", "progress": False}]
    seen = []
    monkeypatch.setattr(opensim_export, "export_opensim", lambda study, out, **kw: seen.append(study) or [])
    assert main(["export", str(path), "--out", str(tmp_path / "exp"), "--quiet", "--sensor", "shank"]) == 0
    assert seen[0].segment.kind == "shank"
    assert main(["export", str(path), "--out", str(tmp_path / "exp"), "--quiet", "--sensor", "shnak"]) == 2
    assert "no sensor 'shnak'; it lists thigh, shank; did you mean 'shank'" in capsys.readouterr().err
    with pytest.raises(SystemExit):        # a heading belongs to a session's export, not one sensor's
        main(["export", str(path), "--out", str(tmp_path / "exp"), "--quiet", "--sensor", "shank", "--heading", "base"])


def test_session_run_without_joints_still_writes_each_sensors_report(tmp_path, monkeypatch):
    # the joints cannot be compared (here: no still start, as a session recorded without one):
    # each sensor's results are written all the same, and results.json says why the joints are not
    from imubio.errors import DegenerateInputError

    def no_still_start(session, chains, **kw):
        raise DegenerateInputError("trial 'sts_natural_1': the segments are still for only 0.00 s at the start")

    monkeypatch.setattr(joint_imu, "compare_session", no_still_start)
    out = _quiet(run_study, KNEE / "study_knee.toml", tmp_path / "run", progress=False, notebooks=False)
    doc = results.load(out / "results.json")
    assert list(doc["sensors"]) == ["thigh", "shank"] and doc["joints"] == {}
    assert any(w.startswith("joints: not compared: trial 'sts_natural_1'") for w in doc["warnings"])
    for sensor in ("thigh", "shank"):
        assert results.load(out / sensor / "results.json")["trials"]
    assert not list((out / "joints").glob("*.csv"))
