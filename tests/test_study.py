"""Study files (imubio.study): what a lab writes, and the errors it gets when it is wrong."""

import subprocess
import sys
from pathlib import Path

import pytest

import imubio.study as study_package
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
    (lambda t: t.replace('source = "c3d"', 'source = "xlsx"'), "imu.source is 'xlsx'"),
    (lambda t: t.replace('units = "V"', 'units = "mV"'), "imu.units is 'mV'"),
    (lambda t: t.replace('["IMU_AX", "IMU_AY", "IMU_AZ"]', '["IMU_AX", "IMU_AY"]'),
     "imu.accel_channels"),
    (lambda t: t.replace("[poses]", "[poses]\nlab_vertical = \"tilted\""), "poses.lab_vertical is 'tilted'"),
    (lambda t: t.replace("[segment]", "[segmentz]"), "unknown key 'segmentz'; did you mean 'segment'"),
    (lambda t: t.replace("[segment]", "[imu_old]"), "the top level has an unknown key 'imu_old'"),
    (lambda t: t.replace("max_gap_s = 0.1", "marker_cutoff_hz = -6\nmax_gap_s = 0.1"),
     "filters.marker_cutoff_hz is -6"),
    (lambda t: t.replace('com_fraction = 0.4095', 'com_fraction = 4.095'), "com_fraction is 4.095"),
    (lambda t: t.replace('com_fraction = 0.4095', 'com_fraction = 0.4095\nexact_axis = "lateral"'),
     "segment.exact_axis is 'lateral'; it must be one of 'long', 'mediolateral'"),
    (lambda t: t.replace('lever_arm_B = [', 'lever_arm_B = [1.0, '), "imu.lever_arm_B"),
    (lambda t: t + "\n[broken", "is not valid TOML"),
])
def test_load_study_bad_value_is_named(tmp_path, edit, message):
    path = _write(tmp_path, edit(DEFAULT_TEXT))
    with pytest.raises(StudyError, match=message.replace("[", r"\[").replace("]", r"\]")):
        load_study(path)


def test_exact_axis_defaults_to_wu_and_is_a_thigh_or_shank_key(tmp_path):
    assert load_study().segment.exact_axis == "long"                    # the thigh keeps its long axis
    chosen = _write(tmp_path, DEFAULT_TEXT.replace('com_fraction = 0.4095', 'com_fraction = 0.4095\n'
                                                   'exact_axis = "mediolateral"'))
    assert load_study(chosen).segment.exact_axis == "mediolateral"
    foot = Path(__file__).resolve().parents[1] / "data" / "real" / "gaitmap" / "study_left_foot.toml"
    assert load_study(foot).segment.exact_axis is None
    text = foot.read_text().replace("[segment]", '[segment]\nexact_axis = "long"', 1)
    folder = tmp_path / "foot"
    folder.mkdir()
    for item in foot.parent.iterdir():
        (folder / item.name).symlink_to(item)
    (folder / "study.toml").write_text(text)
    with pytest.raises(StudyError, match=r"segment.exact_axis is given, but a 'foot' frame has one definition"):
        load_study(folder / "study.toml")


def test_load_study_too_few_poses(tmp_path):
    text = DEFAULT_TEXT.replace('"pose_3.c3d", "pose_4.c3d", "pose_5.c3d"', "")
    text = text.replace('"pose_2.c3d", ]', '"pose_2.c3d"]')
    path = _write(tmp_path, text)
    with pytest.raises(StudyError, match="at least 3 static poses"):
        load_study(path)


def test_load_study_missing_file(tmp_path):
    with pytest.raises(StudyError, match="does not exist"):
        load_study(tmp_path / "nope.toml")


# ----------------------------------------------------------------------------- issue 13, item 6
@pytest.mark.parametrize("edit, message", [
    # misspelled or misplaced keys: each names the table, the key and what was meant
    (lambda t: t.replace("lever_arm_B =", "lever_arm ="),
     r"\[imu\] has an unknown key 'lever_arm'; did you mean 'lever_arm_B'"),
    (lambda t: t.replace("max_gap_s = 0.1", "marker_cuttoff_hz = 6.0\nmax_gap_s = 0.1"),
     r"\[filters\] has an unknown key 'marker_cuttoff_hz'; did you mean 'marker_cutoff_hz'"),
    (lambda t: t.replace("max_gap_s = 0.1", "lab_up = [0, 1, 0]\nmax_gap_s = 0.1"),
     r"\[filters\] has an unknown key 'lab_up'; 'lab_up' belongs in \[poses\]"),
    (lambda t: t.replace("ground_truth =", "ground_truht ="),
     "unknown key 'ground_truht'; did you mean 'ground_truth'"),
    (lambda t: t.replace('gyro_model = "ADXRS150"', 'gyro_model = "ADXRS150"\ngyro_rail = [0.3, 4.7]'),
     "unknown key 'gyro_rail'; did you mean 'gyro_rails'"),
    (lambda t: t.replace('side = "right"', 'sides = "right"'), "unknown key 'sides'; did you mean 'side'"),
    (lambda t: t.replace('files = ["sts_natural_1.c3d"', 'file = ["sts_natural_1.c3d"'), "unknown key 'file'"),
    (lambda t: t + "\n[other]\nx = 1\n", "the top level has an unknown key 'other'"),
    (lambda t: t.replace("[filters]\n", "").replace("max_gap_s = 0.1", "").replace(
        "ground_truth =", 'filters = "none"\nground_truth ='), r"the \[filters\] table is 'none', not a table"),
    (lambda t: t.replace('side = "right"', 'side = "rigth"'),
     "segment.side is 'rigth'; it must be one of 'right', 'left'; did you mean 'right'"),
    (lambda t: t.replace('units = "V"', 'units = "V"\naccel_units = "g"'), "imu.units .* not both"),
    (lambda t: t.replace('cluster = ["RTC1", "RTC2", "RTC3", "RTC4"]', 'cluster = ["RTC1", "RTC2", "RTC3", "RTC3"]'),
     r"segment.cluster names \['RTC3'\] more than once"),
    (lambda t: t.replace('gyro_channels = ["IMU_GX", "IMU_GY", "IMU_GZ"]',
                         'gyro_channels = ["IMU_GX", "IMU_GX", "IMU_GZ"]'),
     "names a channel twice"),
    (lambda t: t.replace("max_gap_s = 0.1", "max_gap_s = 0.1\nmax_delay_s = 10"), "max_delay_s is 10.0 s"),
    (lambda t: t.replace("[segment]", '[segment]\nkind = "shank"'), "segment.proximal is a thigh landmark"),
    (lambda t: t.replace("[segment]", '[segment]\nkind = "shank"\nlandmarks = { toe = "X" }'),
     r"segment.landmarks has \['toe'\], which a 'shank' frame does not use"),
    # the static poses build B for a thigh or a shank (pipeline.anatomical_frame), not a foot
    (lambda t: t.replace('proximal = "RGT"\nlateral_distal = "RLFE"\nmedial_distal = "RMFE"',
                         'kind = "foot"\nlandmarks = { toe = "A", heel = "B", fifth_metatarsal = "C" }'),
     r"built for segment.kind = \"thigh\" or \"shank\"; for a 'foot' set \[alignment\]"),
])
def test_load_study_unknown_or_misplaced_key_is_named(tmp_path, edit, message):
    path = _write(tmp_path, edit(DEFAULT_TEXT))
    with pytest.raises(StudyError, match=message) as err:
        load_study(path)
    assert str(path) in str(err.value)  # and which file says so


def test_load_study_byte_order_mark_is_read(tmp_path):
    path = _write(tmp_path, DEFAULT_TEXT)
    path.write_bytes(b"\xef\xbb\xbf" + path.read_bytes())  # what some editors write
    assert load_study(path).name == load_study().name


def test_study_path_empty_or_folder_is_refused(monkeypatch, tmp_path):
    monkeypatch.setenv("IMUBIO_STUDY", "")
    with pytest.raises(StudyError, match="IMUBIO_STUDY is set but empty"):
        load_study()
    (tmp_path / "a.toml").write_text("")
    monkeypatch.setenv("IMUBIO_STUDY", str(tmp_path))
    with pytest.raises(StudyError, match=r"is a folder, not a study file \(it holds a.toml\)"):
        load_study()


def _study_with_trials(tmp_path, entries):
    data = DEFAULT_STUDY.parent
    text = DEFAULT_TEXT.replace(
        'files = ["sts_natural_1.c3d", "sts_natural_2.c3d", "sts_natural_3.c3d", "sts_fast_1.c3d"]',
        "files = [" + ", ".join(f'"{e}"' for e in entries) + "]")
    path = _write(tmp_path, text)
    return path, data


def test_load_study_same_file_name_in_two_folders_gets_two_names(tmp_path):
    # day1/sts.c3d and day2/sts.c3d: two trials, two names from their paths (issue 13, item 3)
    for day in ("day1", "day2"):
        (tmp_path / day).mkdir()
        (tmp_path / day / "sts.c3d").write_bytes((DEFAULT_STUDY.parent / "sts_natural_1.c3d").read_bytes())
    path, _ = _study_with_trials(tmp_path, ["day1/sts.c3d", "day2/sts.c3d"])
    names = [r.name for r in load_study(path).sit_to_stand]
    assert names == ["day1_sts", "day2_sts"]


def test_load_study_same_file_listed_twice_is_refused(tmp_path):
    data = DEFAULT_STUDY.parent
    path, _ = _study_with_trials(tmp_path, [data / "sts_natural_1.c3d", data / "sts_natural_1.c3d"])
    with pytest.raises(StudyError, match="lists sts_natural_1.c3d twice"):
        load_study(path)


def test_load_study_without_static_sets_aligns_from_motion(tmp_path):
    # No characterisation and no poses: the study is still valid and says how R_B_S is found.
    text = DEFAULT_TEXT
    for table in ("[characterisation]", "[poses]"):
        start = text.index(table)
        text = text[:start] + text[text.index("\n\n", start) + 2:]
    study = load_study(_write(tmp_path, text))
    assert study.characterisation == () and study.poses == () and study.alignment == "motion"


def test_characterisation_only_study_needs_no_segment_or_trials(tmp_path):
    # A sensor alone: [imu] and [characterisation]; without [characterisation] either, the
    # message says which tables a study needs.
    imu = ('[imu]\nsource = "csv"\naccel_channels = ["ax", "ay", "az"]\n'
           'gyro_channels = ["gx", "gy", "gz"]\nunits = "SI"\n')
    (tmp_path / "set.csv").write_text("time_s,ax,ay,az,gx,gy,gz\n0,0,0,9.81,0,0,0\n")
    (tmp_path / "alone.toml").write_text(imu + '[characterisation]\nfiles = ["set.csv"]\n')
    study = load_study(tmp_path / "alone.toml")
    assert study.characterisation_only and study.sit_to_stand == () and study.poses == ()
    (tmp_path / "nothing.toml").write_text(imu)
    with pytest.raises(StudyError, match=r"no \[sit_to_stand\] \(or \[trials\]\) table and no \[characterisation\]"):
        load_study(tmp_path / "nothing.toml")
    poses = '[characterisation]\nfiles = ["set.csv"]\n[poses]\nfiles = ["set.csv"]\n'
    (tmp_path / "poses.toml").write_text(imu + poses)
    with pytest.raises(StudyError, match="segment"):  # poses need the segment (and trials)
        load_study(tmp_path / "poses.toml")


def test_the_key_reference_is_the_schemas():
    # docs/study_keys.md is written from the schema the reader checks keys against, so the
    # documented keys are the accepted ones: `python -m imubio.study.study_schema > docs/study_keys.md`
    from imubio.study import study_schema

    page = (Path(__file__).resolve().parents[1] / "docs" / "study_keys.md").read_text(encoding="utf-8")
    assert page == study_schema.reference(), \
        "docs/study_keys.md is stale: python -m imubio.study.study_schema > docs/study_keys.md"
    assert study_package.KEYS is study_schema.KEYS
    for table, keys in study_schema.SCHEMA.items():
        assert all(text.strip() for text in keys.values()), table


def test_importing_imubio_study_leaves_scipy_out_and_serves_the_session():
    # imubio.study serves load_session on first use because the joints import scipy; a fresh
    # interpreter shows what importing the package alone pulls in, then what the session brings
    code = ("import sys; import imubio.study as s; before = 'scipy' in sys.modules; "
            "from imubio.study import load_session; from imubio.study.session import load_session as own; "
            "print(before, 'scipy' in sys.modules, load_session is own, s.Session is sys.modules["
            "'imubio.study.session'].Session)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split() == ["False", "True", "True", "True"]
    with pytest.raises(AttributeError, match="no attribute 'load_sesion'"):
        study_package.load_sesion  # noqa: B018 (a typo is an AttributeError, not a silent None)
