"""TRC and marker-CSV files: read into the same Trial as C3D, written back equal, bad files refused."""

import shutil
from pathlib import Path

import numpy as np
import pytest

from imubio.chains import pipeline
from imubio.errors import CSVError, DataQualityWarning, TRCError
from imubio.files.c3d import Trial, read_c3d
from imubio.files.marker_files import TRC_KEYS, read_marker_csv, read_trc, write_trc
from imubio.files.tables import TableLayout
from imubio.study import load_study
from imubio.study.recordings import load_markers

DATA = Path(__file__).resolve().parents[1] / "data"
GAITMAP = DATA / "real" / "gaitmap"
#: OpenSim's ground from a z-up lab: x stays, z becomes y (−90° about x).
R_Y_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])


def _trc(tmp_path, body: str, n_markers: int = 1, units: str = "mm", labels: str = "RTH1") -> Path:
    p = tmp_path / "t.trc"
    coords = "\t".join(f"{a}{k + 1}" for k in range(n_markers) for a in "XYZ")
    n = sum(1 for line in body.splitlines() if line.strip())  # NumFrames: the rows the body has
    p.write_text("PathFileType\t4\t(X/Y/Z)\tt.trc\n" + "\t".join(TRC_KEYS) + "\n"
                 f"100\t100\t{n}\t{n_markers}\t{units}\t100\t1\t{n}\nFrame#\tTime\t{labels}\n\t\t{coords}\n\n"
                 + body)
    return p


def test_trc_write_read_twin_trial_equal(tmp_path):
    trial = read_c3d(DATA / "sts_natural_1.c3d")
    assert np.isnan(trial.points).any()  # the twin drops samples: gaps must survive
    path = write_trc(tmp_path / "sts.trc", trial, R_O_G=R_Y_UP, comment="lab z-up to y-up")
    back = read_trc(path)
    expected = np.einsum("ij,nmj->nmi", R_Y_UP, trial.points)
    assert back.point_labels == trial.point_labels
    assert (back.point_rate, back.first_frame, back.n_frames) == (trial.point_rate, 1, trial.n_frames)
    assert np.array_equal(np.isnan(back.points), np.isnan(trial.points))
    # written to 1e-6 mm: equal within the rounding (5e-10 m), far below 0.01 mm
    assert np.nanmax(np.abs(back.points - expected)) <= 5.01e-10
    np.testing.assert_allclose(back.point_time, trial.point_time, atol=1e-12)


def test_trc_refuses_to_overwrite(tmp_path):
    trial = Trial.from_points(np.zeros((2, 1, 3)), ["A"], 100.0)
    path = write_trc(tmp_path / "a.trc", trial)
    with pytest.raises(TRCError, match="refusing to overwrite"):
        write_trc(path, trial)


def test_trc_units_m_and_cm(tmp_path):
    body = "1\t0.00\t1\t2\t3\n2\t0.01\t1\t2\t3\n3\t0.02\t1\t2\t3\n"
    assert read_trc(_trc(tmp_path, body, units="m")).points[0, 0].tolist() == [1.0, 2.0, 3.0]
    np.testing.assert_allclose(read_trc(_trc(tmp_path, body, units="cm")).points[0, 0], [0.01, 0.02, 0.03])


def test_trc_unknown_units_names_line_3(tmp_path):
    with pytest.raises(TRCError, match=r"t.trc: line 3: units 'inch'"):
        read_trc(_trc(tmp_path, "1\t0\t1\t2\t3\n", units="inch"))


def test_trc_wrong_first_line(tmp_path):
    p = tmp_path / "x.trc"
    p.write_text("time,x,y,z\n0,1,2,3\n0.01,1,2,3\n1\n2\n3\n")
    with pytest.raises(TRCError, match="line 1 .*PathFileType"):
        read_trc(p)


def test_trc_num_markers_mismatch(tmp_path):
    with pytest.raises(TRCError, match="NumMarkers 2 but line 4 names 1"):
        read_trc(_trc(tmp_path, "1\t0\t1\t2\t3\n", n_markers=2))


def test_trc_ragged_row_names_line(tmp_path):
    body = "1\t0.00\t1\t2\t3\n2\t0.01\t1\t2\n"
    with pytest.raises(TRCError, match="line 8 has 4 cells; a row of 1 marker"):
        read_trc(_trc(tmp_path, body))


def test_trc_text_cell_names_line(tmp_path):
    with pytest.raises(TRCError, match="line 7: 'abc' is not a number"):
        read_trc(_trc(tmp_path, "1\t0.00\tabc\t2\t3\n"))


def test_trc_missing_frames_and_cells_are_nan(tmp_path):
    # frame 2 absent from the file, frame 3's marker not seen (empty cells), trailing tabs
    body = "1\t0.00\t1\t2\t3\t\n3\t0.02\t\t\t\t\n4\t0.03\t4\t5\t6\t\n"
    trial = read_trc(_trc(tmp_path, body))
    assert trial.n_frames == 4
    assert np.isnan(trial.points[1:3]).all() and trial.points[3, 0].tolist() == [0.004, 0.005, 0.006]


def test_trc_cut_short_of_its_num_frames_is_refused(tmp_path):
    # a copy interrupted after 2 of the 3 rows NumFrames promises: refused by name, not read as whole
    body = "1\t0.00\t1\t2\t3\n2\t0.01\t1\t2\t3\n3\t0.02\t1\t2\t3\n"
    path = _trc(tmp_path, body)
    assert read_trc(path).n_frames == 3
    path.write_text(path.read_text().rsplit("3\t0.02", 1)[0])
    with pytest.raises(TRCError, match=r"t.trc: line 3 says NumFrames 3, but the data end after 2 rows \(line 8\)"):
        read_trc(path)


def test_trc_time_off_grid(tmp_path):
    with pytest.raises(TRCError, match="line 8: time 0.015 s is not on the frame grid of 100 Hz"):
        read_trc(_trc(tmp_path, "1\t0.00\t1\t2\t3\n2\t0.015\t1\t2\t3\n"))


def test_trc_rate_that_disagrees_with_its_time_column(tmp_path):
    # DataRate 100 Hz over rows 0.02 s apart: half the frames would be empty, silently
    body = "".join(f"{k + 1}\t{0.02 * k:.2f}\t1\t2\t3\n" for k in range(20))
    with pytest.raises(TRCError, match=r"steps by 0.02 s \(50 Hz\) but the rate is 100 Hz"):
        read_trc(_trc(tmp_path, body))


def test_trc_first_time_between_frames_warns(tmp_path):
    with pytest.warns(DataQualityWarning, match="not a whole number of frames"):
        trial = read_trc(_trc(tmp_path, "1\t0.003\t1\t2\t3\n2\t0.013\t1\t2\t3\n"))
    assert trial.first_frame == 1


def test_marker_csv_one_header_row(tmp_path):
    p = tmp_path / "m.csv"
    p.write_text("time_s,l_toe_x,l_toe_y,l_toe_z,frame\n0.50,1,2,3,7\n0.51,4,5,,8\n")
    trial = read_marker_csv(p, TableLayout(), unit="m")
    assert trial.point_labels == ["l_toe"] and trial.point_rate == pytest.approx(100.0)
    assert trial.first_frame == 51 and trial.point_time[0] == pytest.approx(0.5)
    assert trial.points[0, 0].tolist() == [1.0, 2.0, 3.0] and np.isnan(trial.points[1]).all()


def test_marker_csv_time_in_milliseconds_is_named(tmp_path):
    # 120 Hz in ms: steps of 8.33, not whole numbers, so only the implied 0.12 Hz system gives it away
    p = tmp_path / "m.csv"
    rows = "".join(f"{k * 1000 / 120:.3f},{k},2,3\n" for k in range(50))
    p.write_text("time_s,toe_x,toe_y,toe_z\n" + rows)
    with pytest.raises(CSVError, match='0.12 Hz marker system.*set time_unit = "ms"'):
        read_marker_csv(p, TableLayout(), unit="m")
    trial = read_marker_csv(p, TableLayout(time_unit="ms"), unit="m")
    assert trial.point_rate == pytest.approx(120.0, rel=1e-3)


def test_marker_csv_missing_axis(tmp_path):
    p = tmp_path / "m.csv"
    p.write_text("time_s,toe_x,toe_y\n0,1,2\n")
    with pytest.raises(CSVError, match="marker 'toe' has no z column"):
        read_marker_csv(p, TableLayout())


def test_marker_csv_unknown_unit(tmp_path):
    p = tmp_path / "m.csv"
    p.write_text("time_s,toe_x,toe_y,toe_z\n0,1,2,3\n")
    with pytest.raises(CSVError, match="position unit 'ft'"):
        read_marker_csv(p, TableLayout(), unit="ft")


def test_gaitmap_marker_csv_as_shipped_equals_c3d():
    """gaitmap's mocap_sample.csv through its study gives the markers of the C3D conversion."""
    csv_study = load_study(GAITMAP / "study_left_foot_csv.toml")
    c3d_study = load_study(GAITMAP / "study_left_foot.toml")
    from_csv, from_c3d = load_markers(csv_study.trials[0]), load_markers(c3d_study.trials[0])
    assert from_csv.point_labels == from_c3d.point_labels
    assert (from_csv.first_frame, from_csv.point_rate) == (from_c3d.first_frame, from_c3d.point_rate)
    # the C3D holds the source's float32 mm exactly (data/real/README.md)
    np.testing.assert_allclose(from_csv.points, from_c3d.points, rtol=0, atol=1e-11)


def test_twin_study_with_trc_markers_gives_same_results(tmp_path):
    """A trial named by its TRC file runs through the chain to the same numbers as its C3D."""
    study = load_study(DATA / "study.toml")
    folder = tmp_path / "twin"
    shutil.copytree(DATA, folder, ignore=shutil.ignore_patterns("cohort", "real", "*.png"))
    rec = study.trials[0]
    write_trc(folder / f"{rec.name}.trc", read_c3d(rec.c3d))
    text = (folder / "study.toml").read_text()
    old = f'"{rec.name}.c3d"'
    assert text.count(old) == 1
    (folder / "study.toml").write_text(text.replace(old, f'{{ c3d = "{rec.name}.c3d", trc = "{rec.name}.trc" }}'))
    trc_study = load_study(folder / "study.toml")
    assert trc_study.trials[0].trc is not None and trc_study.trials[0].markers_file.suffix == ".trc"
    a, b = pipeline.run(study), pipeline.run(trc_study)
    ma, mb = a.metrics(), b.metrics()
    np.testing.assert_allclose(mb.select_dtypes("number"), ma.select_dtypes("number"), rtol=1e-6, atol=1e-6)
