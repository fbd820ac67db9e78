"""Study files (imubio.study): what a lab writes, and the errors it gets when it is wrong."""

from pathlib import Path

import pytest

from imubio.errors import StudyError
from imubio.study import DEFAULT_STUDY, load_study, study_path

DEFAULT_TEXT = DEFAULT_STUDY.read_text()


def _write(tmp_path: Path, text: str) -> Path:
    # Copy the default study beside its data by rewriting paths as absolute ones.
    data = DEFAULT_STUDY.parent
    text = text.replace('"truth/', f'"{data}/truth/')
    for name in sorted(p.name for p in data.glob("*.c3d")):
        text = text.replace(f'"{name}"', f'"{data / name}"')
    path = tmp_path / "study.toml"
    path.write_text(text)
    return path


def test_load_study_default_has_every_set():
    study = load_study()
    assert study.segment.cluster and len(study.poses) >= 3 and study.sit_to_stand
    assert study.imu.lever_arm_B.shape == (3,)
    assert study.lab_vertical == "auto" and study.ground_truth is not None


def test_study_path_from_environment(monkeypatch, tmp_path):
    path = _write(tmp_path, DEFAULT_TEXT)
    monkeypatch.setenv("IMUBIO_STUDY", str(path))
    assert study_path() == path.resolve()
    monkeypatch.setenv("IMUBIO_STUDY", "data/study.toml")  # relative: from the project root
    assert study_path() == DEFAULT_STUDY.resolve()


@pytest.mark.parametrize("edit, message", [
    (lambda t: t.replace('side = "right"', 'side = "up"'), "segment.side is 'up'"),
    (lambda t: t.replace('source = "c3d"', 'source = "hdf5"'), "imu.source is 'hdf5'"),
    (lambda t: t.replace('units = "V"', 'units = "mV"'), "imu.units is 'mV'"),
    (lambda t: t.replace('["IMU_AX", "IMU_AY", "IMU_AZ"]', '["IMU_AX", "IMU_AY"]'),
     "imu.accel_channels"),
    (lambda t: t.replace("[poses]", "[poses]\nlab_vertical = \"tilted\""), "poses.lab_vertical is 'tilted'"),
    (lambda t: t.replace("[segment]", "[segmentz]"), "the [segment] table is missing"),
    (lambda t: t.replace("max_gap_s = 0.1", "marker_cutoff_hz = -6\nmax_gap_s = 0.1"),
     "filters.marker_cutoff_hz is -6"),
    (lambda t: t.replace('com_fraction = 0.4095', 'com_fraction = 4.095'), "com_fraction is 4.095"),
    (lambda t: t.replace('lever_arm_B = [', 'lever_arm_B = [1.0, '), "imu.lever_arm_B"),
    (lambda t: t + "\n[broken", "is not valid TOML"),
])
def test_load_study_bad_value_is_named(tmp_path, edit, message):
    path = _write(tmp_path, edit(DEFAULT_TEXT))
    with pytest.raises(StudyError, match=message.replace("[", r"\[").replace("]", r"\]")):
        load_study(path)


def test_load_study_too_few_poses(tmp_path):
    text = DEFAULT_TEXT.replace('"pose_3.c3d", "pose_4.c3d", "pose_5.c3d"', "")
    text = text.replace('"pose_2.c3d", ]', '"pose_2.c3d"]')
    path = _write(tmp_path, text)
    with pytest.raises(StudyError, match="at least 3 static poses"):
        load_study(path)


def test_load_study_missing_file(tmp_path):
    with pytest.raises(StudyError, match="does not exist"):
        load_study(tmp_path / "nope.toml")
