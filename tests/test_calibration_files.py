"""Tests of imubio.files.calibration_files, and parity with imucal on imucal's own example session.

The session (``data/real/imucal/``) is a real NilsPod IMU's Ferraris calibration: six still
positions and three 360° hand turns. imucal computes its calibration from the operator's
hand-marked sections; imubio finds the rests and turns itself. The two use the same
estimators for the accelerometer (offset ½(v_up + v_down), sensitivity = row norm of the
±g differences / 2g), so they differ only in which samples they average; the gyro differs
in model (bias: imucal's plain mean of the six positions, imubio's least squares with the
g-sensitivity; turn axis: imucal assumes the housing axis, imubio fits it from the gravity
circle; turn window: imucal's hand-marked section, imubio's rest to rest). Each tolerance
below is computed from the data and those stated differences (docs/calibration.md).
"""

import dataclasses
import json
import os
import shutil
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from imubio.chains import pipeline, unit
from imubio.characterisation import characterise_sections
from imubio.characterisation.static_set import SECTION_POSES, SECTION_TURNS
from imubio.errors import (
    CalibrationFileError,
    CSVError,
    DataQualityWarning,
    DegenerateGeometryWarning,
    DegenerateInputError,
    StudyError,
)
from imubio.files import calibration_files
from imubio.files.section_files import read_section_list, sections_from_labels
from imubio.study import load_study
from imubio.study.recordings import load_imu, sensor_specs

imucal = pytest.importorskip("imucal")
from imucal import FerrarisCalibration, ferraris_regions_from_df, ferraris_regions_from_section_list  # noqa: E402
from imucal.management import load_calibration_info  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SESSION = ROOT / "data" / "real" / "imucal"
FS = 102.4
G = 9.81
ACC, GYR = ["acc_x", "acc_y", "acc_z"], ["gyr_x", "gyr_y", "gyr_z"]


@pytest.fixture(scope="module")
def session():
    """The study, the raw table, the operator's sections, imucal's and imubio's calibrations."""
    study = load_study(SESSION / "study.toml")
    data = pd.read_csv(study.characterisation[0].csv)
    sections = read_section_list(SESSION / "example_ferraris_session_list.json")
    table = pd.DataFrame({k: {"start": v.start, "end": v.stop} for k, v in sections.items()}).T
    theirs = FerrarisCalibration(grav=G).compute(ferraris_regions_from_section_list(data, table),
                                                 sampling_rate_hz=FS, from_acc_unit="m/s^2",
                                                 from_gyr_unit="deg/s")
    ours = pipeline.characterise_sensor(study)
    return study, data, sections, theirs, ours


def _mean(x, s):
    return x[s].mean(axis=0)


def _slow_sigma(x, rests, fs=FS):
    """Per-channel noise σ of one sample that, averaged, behaves like the rests' 1-s means.

    The standard deviation of 1-s block means within each rest, × √(samples per block):
    white noise gives its per-sample σ, slow wander (1/f, a hand settling) makes it larger,
    so σ/√n bounds the error of an n-sample mean more honestly than the sample σ does.
    """
    block = int(fs)
    dev = [x[r.start + k:r.start + k + block].mean(0) - x[r].mean(0)
           for r in rests if r.stop - r.start >= 2 * block
           for k in range(0, r.stop - r.start - block + 1, block)]
    return np.std(dev, axis=0) * np.sqrt(block)


def _pose_mean_bound(acc, ours, sections, name, sigma):
    """Bound on |imubio's mean − imucal's mean| of one position, per channel [m/s²].

    imubio averages every rest it labelled with that position (e.g. the rests before and
    after a turn are "+x" too: other placements of the same face); imucal averages the
    operator's one section. Each placement's mean lies within the range of the placements'
    means, and the samples not shared add white-noise error: range + 3σ√(1/n₁ + 1/n₂).
    """
    j, sg = SECTION_POSES[name]
    label = ("+" if sg > 0 else "-") + "xyz"[j]
    rests = [r for r, lab in zip(ours.rests, ours.pose_labels, strict=True) if lab == label]
    means = np.array([_mean(acc, r) for r in rests])
    n_ours = sum(r.stop - r.start for r in rests)
    n_theirs = sections[name].stop - sections[name].start
    return np.ptp(means, axis=0) + 3 * sigma * np.sqrt(1 / n_ours + 1 / n_theirs)


# ------------------------------------------------------------------------- parity with imucal
def test_offsets_and_sensitivities_agree_with_imucal(session):
    study, data, sections, theirs, ours = session
    acc = data[ACC].to_numpy()
    sigma = _slow_sigma(acc, ours.rests)
    d = {name: _pose_mean_bound(acc, ours, sections, name, sigma) for name in SECTION_POSES}
    # offset_j = ½(up_j + down_j) on channel j: half the two positions' bounds
    tol_offset = np.array([0.5 * (d[f"{a}_p"][j] + d[f"{a}_a"][j]) for j, a in enumerate("xyz")])
    err_offset = np.abs(ours.accel.zero_V - theirs.b_a)
    assert np.all(err_offset <= tol_offset), (err_offset, tol_offset)
    # sensitivity_j = ‖row j of K_H‖, K_H[j, i] = (up_i − down_i)[j] / 2g: |Δ‖r‖| ≤ Σ |r_i| |Δr_i| / ‖r‖
    # (first order) + ½ Σ Δr_i² / ‖r‖
    K_H = ours.accel.K @ ours.accel.R_S_H
    s = np.linalg.norm(K_H, axis=1)
    dK = np.array([[(d[f"{a}_p"][j] + d[f"{a}_a"][j]) / (2 * G) for a in "xyz"] for j in range(3)])
    tol_sens = ((np.abs(K_H) * dK).sum(1) + 0.5 * (dK ** 2).sum(1)) / s
    err_sens = np.abs(ours.accel.sensitivity - np.diag(theirs.K_a)) / np.diag(theirs.K_a)
    assert np.all(err_sens <= tol_sens), (err_sens, tol_sens)
    # what these come to on this session (docs/calibration.md quotes them): below 1 mg, 0.1 %
    assert tol_offset.max() < 1e-3 * G and tol_sens.max() < 1e-3


def test_gyro_biases_agree_with_imucal(session):
    study, data, sections, theirs, ours = session
    gyr = data[GYR].to_numpy()  # °/s, as imucal's b_g
    # imucal's plain mean over the six sections keeps the g-sensitivity of their unequal
    # lengths, K_ga · Σ n_i f_i / N (f_i = ±g along the axis up), which imubio's fit removes.
    n = np.array([sections[k].stop - sections[k].start for k in SECTION_POSES])
    f = np.array([sg * G * np.eye(3)[j] for j, sg in SECTION_POSES.values()])
    leak = theirs.K_ga @ (n @ f) / n.sum()
    ours_dps = np.degrees(ours.gyro.bias_V)
    sigma = _slow_sigma(gyr, ours.rests)
    n_ours = sum(r.stop - r.start for r in ours.rests)
    tol = 3 * sigma * (1 / np.sqrt(n.sum()) + 1 / np.sqrt(n_ours))  # the samples may all differ
    err = np.abs(ours_dps - (theirs.b_g - leak))
    assert np.all(err <= tol), (err, tol)
    assert tol.max() < 0.01  # °/s


def test_gyro_scales_agree_with_imucal(session):
    study, data, sections, theirs, ours = session
    acc, gyr = data[ACC].to_numpy(), np.radians(data[GYR].to_numpy())
    K = ours.gyro.K  # raw rad/s per rad/s: the same ratio as imucal's raw °/s per °/s
    s_ours, s_theirs = np.linalg.norm(K, axis=1), np.diag(theirs.K_g)
    # (1) imucal takes each turn about the housing axis; imubio fits the axis. With imubio's
    # axes A (rows), imucal's matrix is K Aᵀ, whose row norms are imucal's scales.
    axis_term = np.abs(np.linalg.norm(K @ ours.gyro.turn_axes_S.T, axis=1) - s_ours)
    # (2) imucal integrates over the hand-marked section only; the rate imubio integrates
    # outside it (the hand settling after the turn) is angle imucal does not see.
    omega = ours.gyro.apply(gyr, ours.accel.apply(acc))
    window_term = np.zeros(3)
    bias_term = np.zeros(3)
    dbias = np.abs(ours.gyro.bias_V - np.radians(theirs.b_g))
    sigma = _slow_sigma(gyr, ours.rests)
    for k, (turn, name) in enumerate(zip(ours.turns, SECTION_TURNS, strict=True)):
        sec = sections[name]
        outside = np.ones(turn.stop - turn.start, bool)
        outside[max(sec.start, turn.start) - turn.start:min(sec.stop, turn.stop) - turn.start] = False
        assert sec.start >= turn.start and sec.stop <= turn.stop  # imubio's turn holds imucal's
        lost = omega[turn][outside].sum(0) / FS  # rad, in S
        window_term += np.abs(K @ lost) / (2 * np.pi) * np.abs(ours.gyro.turn_axes_S[k])  # row k ≈ axis k
        # (3) the bias difference over the turn, and the white noise of the unshared samples
        bias_term += (dbias * (turn.stop - turn.start) / FS + 3 * sigma * np.sqrt(outside.sum()) / FS) \
            / (2 * np.pi) * np.abs(ours.gyro.turn_axes_S[k])
    tol = axis_term + window_term + bias_term * s_ours
    err = np.abs(s_ours - s_theirs)
    assert np.all(err <= tol), (err / s_theirs, tol / s_theirs)
    assert np.all(tol / s_theirs < 5e-4)


# ------------------------------------------------ imucal's annotated session, as imucal lays it out
ANNOTATED_FS = 204.8     # imucal's own tests run this session at 204.8 Hz


@pytest.fixture(scope="module")
def annotated(tmp_path_factory):
    """imucal's annotated session (raw counts, rows by section, the counter restarting): imucal's
    Ferraris calibration with its default expected_angle −360, and imubio's with turn_angle_deg = −360."""
    study = load_study(SESSION / "study_annotated.toml")
    data = pd.read_csv(study.characterisation[0].csv, index_col=[0, 1])
    theirs = FerrarisCalibration(grav=G).compute(ferraris_regions_from_df(data), ANNOTATED_FS,
                                                 from_acc_unit="a.u.", from_gyr_unit="a.u.")
    with pytest.warns(DegenerateGeometryWarning, match="inverts the gyro's sign on every axis"):
        ours = pipeline.characterise_sensor(study)
    path = calibration_files.write_imucal(ours, tmp_path_factory.mktemp("annotated") / "cal.json",
                                          accel_units="counts", gyro_units="counts")
    return data, theirs, ours, load_calibration_info(path)


def test_annotated_session_is_read_as_imucal_lays_it_out(annotated):
    data, theirs, ours, written = annotated
    # every section found where imucal's part column puts it, each its rows in file order
    labels = data.index.get_level_values(0).to_numpy()
    assert sections_from_labels(labels) == (dict(zip(SECTION_POSES, ours.rests, strict=True))
                                            | dict(zip(SECTION_TURNS, ours.turns, strict=True)))


def test_annotated_session_calibration_file_equals_imucals(annotated):
    data, theirs, ours, written = annotated
    # the same estimator on the same samples: the accelerometer to rounding; imucal's R_a is in
    # the housing frame, imubio's in S (docs/calibration.md), so their products agree
    np.testing.assert_allclose(written.b_a, theirs.b_a, rtol=0, atol=1e-9)
    np.testing.assert_allclose(np.diag(written.K_a), np.diag(theirs.K_a), rtol=1e-12)
    np.testing.assert_allclose(ours.accel.K @ ours.accel.R_S_H, theirs.K_a @ theirs.R_a, atol=1e-9)
    # the gyro's sign as imucal gives it: K_g positive, R_g carrying the sign (both ≈ −I here)
    assert (np.diag(written.K_g) > 0).all() and (np.diag(theirs.K_g) > 0).all()
    np.testing.assert_array_equal(np.sign(np.diag(written.R_g)), np.sign(np.diag(theirs.R_g)))
    assert (np.diag(theirs.R_g) < -0.99).all()
    # scales: imucal takes each turn about the housing axis, imubio about the axis fitted from
    # the gravity circle (imucal's matrix is K Aᵀ, A imubio's axes); and each integrates the
    # turn less its own bias and g-sensitivity: those differences over the turn's length
    K = ours.gyro.K * np.pi / 180                                  # counts per °/s
    axis_term = np.abs(np.linalg.norm(K @ ours.gyro.turn_axes_S.T, axis=1) - np.linalg.norm(K, axis=1))
    acc = data[["acc_x", "acc_y", "acc_z"]].to_numpy()
    f = ours.accel.apply(acc)
    d_bias = np.abs(np.asarray(written.b_g) - theirs.b_g)
    d_G = np.abs(np.asarray(written.K_ga) - theirs.K_ga)
    offset_term = sum((d_bias * (t.stop - t.start) + d_G @ np.abs(f[t]).sum(0)) / ANNOTATED_FS / 360.0
                      for t in ours.turns)
    err = np.abs(np.diag(written.K_g) - np.diag(theirs.K_g))
    assert np.all(err <= axis_term + offset_term), (err, axis_term, offset_term)
    assert np.all(err / np.diag(theirs.K_g) < 1e-3)
    # and the gyro bias: within what the two fits' g-sensitivity terms leave, 0.001 °/s here
    assert np.all(d_bias / np.diag(theirs.K_g) < 1e-3)


def test_annotated_session_refuses_a_gap_inside_a_section(tmp_path):
    # a counter that skips inside a section: the section is not one run of samples
    shutil.copy(SESSION / "study_annotated.toml", tmp_path / "study.toml")
    lines = (SESSION / "annotated_session.csv").read_text().splitlines()
    (tmp_path / "annotated_session.csv").write_text("\n".join(lines[:500] + lines[501:]) + "\n")
    with pytest.raises(CSVError, match="does not count up by one within section 'x_a'"):
        pipeline.characterise_sensor(load_study(tmp_path / "study.toml"))


def test_turns_one_way_and_the_other_are_refused(tmp_path):
    # the Ferraris session with its z turn mirrored (the gyro reads it the other way): no one
    # sign of the gyro fits all three turns
    study = load_study(SESSION / "study.toml")
    data = pd.read_csv(study.characterisation[0].csv)
    sections = read_section_list(SESSION / "example_ferraris_session_list.json")
    z, still = sections["z_rot"], sections["z_p"]
    for c in GYR:                       # mirrored about the gyro's zero, from a rest
        data.loc[z.start:z.stop - 1, c] = 2 * data[c].iloc[still].mean() - data[c].iloc[z]
    data.to_csv(tmp_path / "example_ferraris_session.csv", index=False)
    shutil.copy(SESSION / "study.toml", tmp_path / "study.toml")
    with pytest.raises(DegenerateInputError, match="ran the other way from the rest"):
        pipeline.characterise_sensor(load_study(tmp_path / "study.toml"))


def test_operator_sections_give_imucals_accelerometer_exactly(session):
    # Same estimator, same samples: the offsets and sensitivities are imucal's to rounding.
    study, data, sections, theirs, ours = session
    specs = sensor_specs(study.imu)
    cal = characterise_sections(data[ACC].to_numpy(), np.radians(data[GYR].to_numpy()), FS, sections,
                                accel_spec=specs[0], gyro_spec=specs[1])
    np.testing.assert_allclose(cal.accel.zero_V, theirs.b_a, rtol=0, atol=1e-12)
    np.testing.assert_allclose(cal.accel.sensitivity, np.diag(theirs.K_a), rtol=1e-12)
    # imucal's K_a R_a is imubio's housing-frame matrix K_H = K R_S_H
    np.testing.assert_allclose(cal.accel.K @ cal.accel.R_S_H, theirs.K_a @ theirs.R_a, atol=1e-12)
    # the gyro bias: imucal's mean = imubio's fit + the leak of unequal lengths + the fit's residuals
    n = np.array([sections[k].stop - sections[k].start for k in SECTION_POSES])
    f_rest = cal.accel.apply(np.array([data[ACC].to_numpy()[sections[k]].mean(0) for k in SECTION_POSES]))
    predicted = cal.gyro.bias_V + cal.gyro.G @ (n @ f_rest) / n.sum()
    gyr_means = np.array([np.radians(data[GYR].to_numpy())[sections[k]].mean(0) for k in SECTION_POSES])
    resid = gyr_means - cal.gyro.bias_V - f_rest @ cal.gyro.G.T
    np.testing.assert_allclose(predicted + n @ resid / n.sum(), np.radians(theirs.b_g), atol=1e-12)


# ------------------------------------------------------------------------- round trips
def test_our_imucal_file_calibrates_in_imucal_as_we_do(session, tmp_path):
    study, data, sections, theirs, ours = session
    path = calibration_files.write_imucal(ours, tmp_path / "cal.json", accel_units="m/s^2", gyro_units="deg/s")
    info = load_calibration_info(path)
    acc_i, gyr_i = info.calibrate(data[ACC].to_numpy(), data[GYR].to_numpy(), "m/s^2", "deg/s")
    imu = load_imu(study.imu, study.characterisation[0])
    f_S, omega_S = ours.apply(imu.accel_raw, imu.gyro_raw)
    np.testing.assert_allclose(acc_i, f_S, rtol=0, atol=1e-10)
    np.testing.assert_allclose(gyr_i, np.degrees(omega_S), rtol=0, atol=1e-9)
    # and imucal's unit check sees the units we wrote
    with pytest.raises(ValueError, match="unit"):
        info.calibrate(data[ACC].to_numpy(), data[GYR].to_numpy(), "m/s^2", "rad/s")


def test_imucals_file_calibrates_in_imubio_as_in_imucal(session, tmp_path):
    study, data, sections, theirs, ours = session
    path = tmp_path / "imucal.json"
    theirs.to_json_file(path)
    cal = calibration_files.read_calibration(path, accel_units="m/s^2", gyro_units="deg/s")
    acc_i, gyr_i = theirs.calibrate(data[ACC].to_numpy(), data[GYR].to_numpy(), "m/s^2", "deg/s")
    imu = load_imu(study.imu, study.characterisation[0])
    f_S, omega_S = cal.apply(imu.accel_raw, imu.gyro_raw)
    np.testing.assert_allclose(f_S, acc_i, rtol=0, atol=1e-10)
    np.testing.assert_allclose(np.degrees(omega_S), gyr_i, rtol=0, atol=1e-9)
    assert cal.accel.method == "imucal"


def test_imubio_file_round_trip_in_counts(session, tmp_path):
    # Raw values are stored in the study's units: counts stay counts, °/s stays °/s.
    _, _, _, _, ours = session
    for au, gu in (("m/s^2", "deg/s"), ("g", "rad/s"), ("counts", "counts")):
        path = calibration_files.write_calibration(ours, tmp_path / f"{au[0]}.json", accel_units=au,
                                                   gyro_units=gu, sensor_id="u7", date="2024-01-02")
        back = calibration_files.read_calibration(path, accel_units=au, gyro_units=gu, sensor_id="u7")
        for a, b in ((back.accel.zero_V, ours.accel.zero_V), (back.accel.K, ours.accel.K),
                     (back.gyro.bias_V, ours.gyro.bias_V), (back.gyro.K, ours.gyro.K),
                     (back.gyro.G, ours.gyro.G)):
            np.testing.assert_allclose(a, b, rtol=1e-15, atol=0)
        assert back.turns == ours.turns and back.pose_labels == ours.pose_labels
    doc = json.loads((tmp_path / "m.json").read_text())
    assert doc["gyroscope"]["raw_unit"] == "deg/s"
    np.testing.assert_allclose(doc["gyroscope"]["zero"], np.degrees(ours.gyro.bias_V), rtol=1e-15)


# ------------------------------------------------------------------------- studies
@pytest.mark.slow
def test_characterisation_only_run_writes_both_files(session, tmp_path):
    # imubio run on the sensor alone: notebook 01 only, and both calibration files beside results.json
    import nbformat

    from imubio.run.runner import run_study

    out = run_study(SESSION / "study.toml", tmp_path / "run", html=False, progress=False)
    assert sorted(p.name for p in out.glob("*.ipynb")) == ["01_sensor_characterisation.ipynb"]
    nb = nbformat.read(out / "01_sensor_characterisation.ipynb", as_version=4)
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs]
    assert not [o for o in outputs if o.output_type == "error" or o.get("name") == "stderr"]
    assert (out / "figures" / "fig_char_recording.png").exists()
    np.testing.assert_allclose(json.loads((out / "results.json").read_text())["sensor"]["accel_zero_mps2"],
                               session[4].accel.zero_V, rtol=5e-6)  # results.json: 6 digits
    ours = calibration_files.read_calibration(out / "calibration.json", accel_units="m/s^2",
                                              gyro_units="deg/s", sensor_id="imucal example NilsPod")
    theirs = load_calibration_info(out / "calibration_imucal.json")
    doc = json.loads((out / "calibration.json").read_text())
    assert doc["session"]["recordings"][0]["file"] == "example_ferraris_session.csv"
    assert doc["kind"] == calibration_files.KIND and theirs.CAL_TYPE == "Ferraris"
    np.testing.assert_allclose(np.diag(theirs.K_a), ours.accel.sensitivity, rtol=1e-14)
    assert json.loads((out / "results.json").read_text())["calibration_files"] == [
        "calibration.json", "calibration_imucal.json"]


def _twin_copy(tmp_path: Path, edit) -> Path:
    """The shipped twin study in tmp_path (recordings linked), its study.toml through ``edit``."""
    dest = tmp_path / "twin"
    dest.mkdir()
    for item in (ROOT / "data").iterdir():
        if item.suffix == ".c3d" or item.name == "truth":
            os.symlink(item, dest / item.name)
    (dest / "study.toml").write_text(edit((ROOT / "data" / "study.toml").read_text()))
    return dest / "study.toml"


def test_second_study_reuses_the_calibration_file(tmp_path):
    char_table = '[characterisation]\nfiles = ["characterisation.c3d"]\nturn_angle_deg = 360.0\n'
    text = (ROOT / "data" / "study.toml").read_text()
    assert char_table in text
    # the first study: the sensor alone
    imu_table = text[text.index("[imu]"):text.index("[characterisation]")]
    first = tmp_path / "first"
    first.mkdir()
    os.symlink(ROOT / "data" / "characterisation.c3d", first / "characterisation.c3d")
    (first / "study.toml").write_text(f'name = "unit alone"\n{imu_table}{char_table}')
    sensor_alone = load_study(first / "study.toml")
    assert sensor_alone.characterisation_only
    ours, _ = unit.write_session_calibration(sensor_alone, first)
    # the second study: the full protocol, the characterisation set replaced by the file
    second = _twin_copy(tmp_path, lambda t: t.replace(char_table, f'[characterisation]\ncalibration = "{ours}"\n'))
    reuse, original = load_study(second), load_study(ROOT / "data" / "study.toml")
    assert reuse.characterisation == () and reuse.calibration_file == ours
    cal_a, cal_b = pipeline.characterise_sensor(original), pipeline.characterise_sensor(reuse)
    rec = original.sit_to_stand[0]
    imu = load_imu(original.imu, rec)
    for x, y in zip(cal_a.apply(imu.accel_raw, imu.gyro_raw), cal_b.apply(imu.accel_raw, imu.gyro_raw), strict=True):
        np.testing.assert_allclose(y, x, rtol=0, atol=1e-12)
    seg_a = pipeline.calibrate_segment(original, cal_a)
    seg_b = pipeline.calibrate_segment(reuse, cal_b)
    np.testing.assert_allclose(seg_b.R_B_S, seg_a.R_B_S, atol=1e-12)


def test_sections_in_a_study_and_the_annotated_layout(session, tmp_path):
    study, data, sections, theirs, _ = session
    # the section list, as imucal's CSV
    shutil.copy(study.characterisation[0].csv, tmp_path / "session.csv")
    pd.DataFrame({k: {"start": v.start, "end": v.stop} for k, v in sections.items()}).T.to_csv(
        tmp_path / "sections.csv")
    text = (SESSION / "study.toml").read_text().replace("example_ferraris_session.csv", "session.csv")
    (tmp_path / "listed.toml").write_text(text.replace('# sections = "example_ferraris_session_list.json"',
                                                       'sections = "sections.csv"'))
    listed = pipeline.characterise_sensor(load_study(tmp_path / "listed.toml"))
    np.testing.assert_allclose(listed.accel.zero_V, theirs.b_a, atol=1e-12)
    # imucal's annotated layout: the sections back to back, a part column naming each
    parts = pd.concat({k: data.iloc[v] for k, v in sections.items()}, names=["part", "row"])
    parts = parts.reset_index(level=0).drop(columns="n_samples")
    parts.to_csv(tmp_path / "annotated.csv", index=False)
    ann = text.replace("session.csv", "annotated.csv").replace('index_column = "n_samples"', "")
    ann = ann.replace('# sections = "example_ferraris_session_list.json"', 'part_column = "part"')
    (tmp_path / "annotated.toml").write_text(ann)
    annotated = pipeline.characterise_sensor(load_study(tmp_path / "annotated.toml"))
    labels = pd.read_csv(tmp_path / "annotated.csv")["part"]
    assert list(sections_from_labels(labels)) == list(sections)
    for a, b in ((annotated.accel.zero_V, listed.accel.zero_V), (annotated.accel.K, listed.accel.K),
                 (annotated.gyro.K, listed.gyro.K), (annotated.gyro.bias_V, listed.gyro.bias_V)):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)


def test_counts_use_the_nominal_scale_only_to_recognise(session, tmp_path):
    # The session in the logger's counts (its steps: 9.81/2048 m/s², 1/16.384 °/s); the
    # nominal scale given 4 % off still gives the same calibrated signals.
    study, data, _, _, ours = session
    counts = data.copy()
    counts[ACC] = np.round(data[ACC] * 2048 / G)
    counts[GYR] = np.round(data[GYR] * 16.384)
    assert np.allclose(counts[ACC] * G / 2048, data[ACC], atol=1e-9)
    counts.to_csv(tmp_path / "counts.csv", index=False)
    text = (SESSION / "study.toml").read_text().replace("example_ferraris_session.csv", "counts.csv")
    text = text.replace('accel_units = "m/s^2"', 'accel_units = "counts"\naccel_counts_per_g = 2130')
    text = text.replace('gyro_units = "deg/s"', 'gyro_units = "counts"\ngyro_range_dps = 2000\ngyro_bits = 16')
    text = text.replace("accel_rails = [-156.96, 156.96]\ngyro_rails = [-2000.0, 2000.0]\n", "")
    (tmp_path / "study.toml").write_text(text)
    raw = load_study(tmp_path / "study.toml")
    assert raw.imu.units == "counts"
    cal = pipeline.characterise_sensor(raw)
    imu_c = load_imu(raw.imu, raw.characterisation[0])
    imu_s = load_imu(study.imu, study.characterisation[0])
    pairs = zip(ours.apply(imu_s.accel_raw, imu_s.gyro_raw), cal.apply(imu_c.accel_raw, imu_c.gyro_raw), strict=True)
    for x, y in pairs:
        np.testing.assert_allclose(y, x, rtol=0, atol=1e-9)
    np.testing.assert_allclose(cal.accel.sensitivity * G, 2048 * ours.accel.sensitivity, rtol=1e-12)
    # a counts file written and read keeps counts
    path = calibration_files.write_imucal(cal, tmp_path / "c.json", accel_units="counts", gyro_units="counts")
    assert load_calibration_info(path).from_gyr_unit == "counts"


# ------------------------------------------------------------------------- bad files
def _bad(tmp_path, edit, name="bad.json"):
    _, _, _, _, ours = _SESSION_CACHE
    path = calibration_files.write_calibration(ours, tmp_path / name, accel_units="m/s^2", gyro_units="deg/s",
                                               sensor_id="imucal example NilsPod")
    doc = json.loads(path.read_text())
    edit(doc)
    path.write_text(json.dumps(doc))
    return path


_SESSION_CACHE = None


@pytest.fixture
def bad(session, tmp_path):
    global _SESSION_CACHE
    _SESSION_CACHE = session
    return lambda edit, name="bad.json": _bad(tmp_path, edit, name)


@pytest.mark.parametrize("edit, expected", [
    (lambda d: d["gyroscope"].pop("K"), "'K' is missing"),
    (lambda d: d.pop("accelerometer"), "'accelerometer' is missing"),
    (lambda d: d.update(format_version="7.0"), "format_version '7.0'"),
    (lambda d: d.update(kind="magnetometer"), "'magnetometer' sensor"),
    (lambda d: d["accelerometer"].update(raw_unit="V"), "logged in 'V'"),
    (lambda d: d["accelerometer"].update(raw_unit="furlongs"), "not a unit imubio knows"),
    (lambda d: d["gyroscope"].update(K=[[1, 0], [0, 1]]), "shape (2, 2)"),
    (lambda d: d.update(sensor_id="unit 12"), "sensor 'unit 12'"),
])
def test_bad_imubio_file_names_the_file(bad, edit, expected):
    path = bad(edit)
    with pytest.raises(CalibrationFileError) as err:
        calibration_files.read_calibration(path, accel_units="m/s^2", gyro_units="deg/s",
                                           sensor_id="imucal example NilsPod")
    assert str(path) in str(err.value) and expected in str(err.value), str(err.value)
    assert isinstance(err.value, StudyError)


@pytest.mark.parametrize("edit, expected", [
    (lambda d: d.pop("K_ga"), "'K_ga' is missing"),
    (lambda d: d.update(_format_version="1.0.0"), "_format_version '1.0.0'"),
    (lambda d: d.pop("_format_version"), "imucal's 1.x format"),
    (lambda d: d.update(cal_type="Magnetometer"), "type 'Magnetometer'"),
    (lambda d: d.update(from_gyr_unit="rad/s"), "logged in 'rad/s'"),
])
def test_bad_imucal_file_names_the_file(session, tmp_path, edit, expected):
    _, _, _, theirs, _ = session
    path = tmp_path / "imucal.json"
    theirs.to_json_file(path)
    doc = json.loads(path.read_text())
    edit(doc)
    path.write_text(json.dumps(doc))
    with pytest.raises(CalibrationFileError) as err:
        calibration_files.read_calibration(path, accel_units="m/s^2", gyro_units="deg/s")
    assert str(path) in str(err.value) and expected in str(err.value), str(err.value)


def test_not_a_calibration_file(tmp_path):
    path = tmp_path / "results.json"
    path.write_text('{"format": "imubio results 1", "trials": {}}')
    with pytest.raises(CalibrationFileError, match="not 'imubio-calibration'"):
        calibration_files.read_calibration(path)
    path.write_text("[1, 2]")
    with pytest.raises(CalibrationFileError, match="not a calibration file"):
        calibration_files.read_calibration(path)
    path.write_text("{")
    with pytest.raises(CalibrationFileError, match="not a JSON"):
        calibration_files.read_calibration(path)


def test_study_with_a_bad_calibration_file_says_so(session, tmp_path):
    # Through the study: the other sensor kind is refused when the chain first needs it.
    _, _, _, theirs, _ = session
    path = tmp_path / "unit.json"
    theirs.to_json_file(path)
    doc = json.loads(path.read_text())
    doc["from_acc_unit"] = "V"
    path.write_text(json.dumps(doc))
    study_file = _twin_copy(tmp_path, lambda t: t.replace(
        'files = ["characterisation.c3d"]\nturn_angle_deg = 360.0',
        f'calibration = "{path}"'))
    study = load_study(study_file)
    with pytest.raises(StudyError, match=r"unit.json: .*logged in 'deg/s'.*imu.gyro_units"):
        pipeline.characterise_sensor(study)


def test_study_refuses_calibration_with_files(tmp_path):
    study_file = _twin_copy(tmp_path, lambda t: t.replace(
        "turn_angle_deg = 360.0", 'turn_angle_deg = 360.0\ncalibration = "x.json"'))
    with pytest.raises(StudyError, match="calibration"):
        load_study(study_file)


def test_counts_need_a_nominal_scale(tmp_path):
    text = (SESSION / "study.toml").read_text().replace('accel_units = "m/s^2"', 'accel_units = "counts"')
    text = text.replace("example_ferraris_session.csv", str(SESSION / "example_ferraris_session.csv"))
    (tmp_path / "s.toml").write_text(text)
    with pytest.raises(StudyError, match="accel_counts_per_g"):
        load_study(tmp_path / "s.toml")


def test_section_list_outside_the_recording(session, tmp_path):
    study, *_ = session
    (tmp_path / "late.json").write_text(json.dumps({"x_p": {"start": 10, "end": 99999}}))
    late = dataclasses.replace(study, sections=tmp_path / "late.json")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(StudyError, match="end after the session's 10376 samples"):
            pipeline.characterise_sensor(late)


def test_a_unit_that_names_no_model_has_no_rails(tmp_path):
    # imucal's Ferraris session without its rails: no model named, so the paper's ±150 °/s
    # is not assumed; every turn is kept, the check says once that it is off, and the
    # calibration is the one with the unit's own rails (no sample comes near them)
    text = (SESSION / "study.toml").read_text()
    cut = "\n".join(ln for ln in text.splitlines() if not ln.startswith(("accel_rails", "gyro_rails"))) + "\n"
    for name in ("example_ferraris_session.csv",):
        shutil.copy(SESSION / name, tmp_path / name)
    (tmp_path / "study.toml").write_text(cut)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        bare = pipeline.characterise_sensor(load_study(tmp_path / "study.toml"))
    off = [w for w in caught if "saturation check is off" in str(w.message)]
    assert len(off) == 1 and "accel and the gyro" in str(off[0].message)
    railed = pipeline.characterise_sensor(load_study(SESSION / "study.toml"))
    assert len(bare.turns) == 3
    np.testing.assert_array_equal(bare.gyro.K, railed.gyro.K)
    np.testing.assert_array_equal(bare.accel.K, railed.accel.K)


# ------------------------------------------- issue 32: a calibration file knows its channels
KNEE = ROOT / "data" / "knee"


@pytest.fixture
def thigh_unit_file(tmp_path):
    """The knee session's thigh unit characterised alone (channels IMU_*), its file written in tmp_path."""
    for c3d in KNEE.glob("*.c3d"):
        (tmp_path / c3d.name).symlink_to(c3d)
    text = (KNEE / "study.toml").read_text()
    imu_table = text[text.index("[imu]"):text.index("[characterisation]")]
    char = '[characterisation]\nfiles = ["characterisation.c3d"]\nturn_angle_deg = 360.0\n'
    (tmp_path / "unit.toml").write_text(f'name = "thigh unit alone"\n{imu_table}{char}')
    ours, _ = unit.write_session_calibration(load_study(tmp_path / "unit.toml"), tmp_path / "cal")
    return ours


def _with_calibration(tmp_path: Path, study: str, path: Path) -> Path:
    text = (KNEE / study).read_text()
    table = text[text.index("[characterisation]"):text.index("[poses]")]
    out = tmp_path / f"reuse_{study}"
    text = "".join(ln for ln in text.splitlines(keepends=True) if not ln.startswith("ground_truth"))
    out.write_text(text.replace(table, f'[characterisation]\ncalibration = "{path}"\n\n'))
    return out


def test_calibration_file_records_its_channels_and_recordings(thigh_unit_file):
    doc = json.loads(thigh_unit_file.read_text())
    assert doc["accelerometer"]["channels"] == ["IMU_AX", "IMU_AY", "IMU_AZ"]
    assert doc["gyroscope"]["channels"] == ["IMU_GX", "IMU_GY", "IMU_GZ"]
    (rec,) = doc["session"]["recordings"]
    assert rec["file"] == "characterisation.c3d" and len(rec["sha256"]) == 64
    # imucal's file stays imucal's: it loads in imucal as before (no keys imucal does not know)
    load_calibration_info(thigh_unit_file.with_name("calibration_imucal.json"))


def test_a_calibration_reused_on_other_channels_is_named(thigh_unit_file, tmp_path):
    # the thigh unit's file named for the shank (channels SHK_*): warned of by both channel lists
    # and the recording it was made from; the thigh's own study reading it says nothing
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        pipeline.characterise_sensor(load_study(_with_calibration(tmp_path, "study.toml", thigh_unit_file)))
    shank = load_study(_with_calibration(tmp_path, "study_shank.toml", thigh_unit_file))
    with pytest.warns(DataQualityWarning) as caught:
        pipeline.characterise_sensor(shank)
    text = " ".join(str(w.message) for w in caught)
    assert "['IMU_AX', 'IMU_AY', 'IMU_AZ']" in text and "['SHK_AX', 'SHK_AY', 'SHK_AZ']" in text
    assert "imu.gyro_channels" in text and "characterisation.c3d" in text and str(thigh_unit_file) in text


def test_a_calibration_file_without_channels_still_reads(thigh_unit_file, tmp_path):
    # files written before the labels were kept: read as before, nothing to compare
    doc = json.loads(thigh_unit_file.read_text())
    for table in ("accelerometer", "gyroscope"):
        del doc[table]["channels"]
    old = tmp_path / "old.json"
    old.write_text(json.dumps(doc))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        cal = calibration_files.read_calibration(old, channels=(("a", "b", "c"), ("d", "e", "f")))
    new = calibration_files.read_calibration(thigh_unit_file)
    np.testing.assert_array_equal(cal.gyro.K, new.gyro.K)
