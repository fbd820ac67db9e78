"""Tests of imubio.twin: determinism, file layout, realism measured from the files, the
folder guard (manifest), interrupted writes, and cohorts.

The realism checks read the generated files the way a user would (read_c3d, Welch PSD
on static stretches found from the signals, six-position and turn sensitivities) and
compare with the datasheet / data/README.md numbers written here as constants — never with
the generator's own parameters.
"""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import numpy as np
import pytest
from scipy.signal import welch

from imubio.errors import ImubioError, StudyError
from imubio.files.c3d import read_c3d
from imubio.run.reproducibility import file_differences, summary
from imubio.twin import MANIFEST, TwinConfig, cohort_configs, generate, generate_cohort
from imubio.twin.folder import other_datasets

DATA = Path(__file__).resolve().parents[1] / "data"
G = 9.81

# Datasheet (ADXL203, ADXRS150 Table 1) and data/README.md values the realism checks measure against
ACCEL_DENSITY_UG = 110.0          # µg/√Hz, ADXL203
GYRO_DENSITY_DPS = 0.05           # (°/s)/√Hz, ADXRS150
MARKER_SD_MM = np.array([0.1, 0.15, 0.1])  # per lab axis, y = camera depth
ACCEL = ["IMU_AX", "IMU_AY", "IMU_AZ"]
GYRO = ["IMU_GX", "IMU_GY", "IMU_GZ"]


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    out = tmp_path_factory.mktemp("twin_small")
    files = generate(out, TwinConfig.small(), progress=False)
    return out, files


# a second, different study: left thigh, other rates, labels, mounting, first frame
OTHER = dict(side="left", point_rate=120.0, imu_rate=600.0, first_frame=25, seed=7,
             cluster_labels=("LT1", "LT2", "LT3", "LT4"), proximal_label="LGT",
             lateral_distal_label="LLFE", medial_distal_label="LMFE",
             R_B_S_euler_deg=(-70.0, 20.0, -40.0), lever_arm_B=(0.02, 0.05, -0.06),
             clock_offset_s=0.0052)


# a female subject (de Leva 1996 female proportions and thigh COM), shorter
FEMALE = dict(sex="female", subject_height_m=1.58, subject_mass_kg=55.0, com_fraction=0.3612,
              seed=99)


@pytest.fixture(scope="module", params=["default", "other", "female"])
def study_dir(request, small, tmp_path_factory):
    if request.param == "default":
        return small[0]
    out = tmp_path_factory.mktemp(f"twin_{request.param}")
    generate(out, TwinConfig.small(**(OTHER if request.param == "other" else FEMALE)),
             progress=False)
    return out


def _tree(folder: Path) -> dict[str, bytes]:
    return {p.relative_to(folder).as_posix(): p.read_bytes()
            for p in sorted(folder.rglob("*")) if p.is_file()}


# ----------------------------------------------------------------------------- determinism

def test_generate_small_twice_identical(small, tmp_path):
    out, _ = small
    generate(tmp_path, TwinConfig.small(), progress=False)
    first, second = _tree(out), _tree(tmp_path)
    assert sorted(first) == sorted(second)
    for name in first:
        assert first[name] == second[name], f"{name} differs between two runs"


def _assert_regenerates(fresh_dir: Path, committed_dir: Path, leave_out=()) -> dict[str, bytes]:
    """``fresh_dir`` is what ``committed_dir`` holds: C3D files, the study, README and figure
    byte for byte; the truth tables and JSON within each quantity's tolerance (another CPU's
    kernels round the truth's second differences otherwise: docs/testing.md); the manifest
    lists the same files, with the same hash wherever the bytes agree."""
    fresh = _tree(fresh_dir)
    committed = {k: v for k, v in _tree(committed_dir).items() if k.split("/")[0] not in leave_out}
    where = committed_dir.relative_to(DATA.parent).as_posix()
    assert sorted(fresh) == sorted(committed), f"{where}/ holds other files than generate writes"
    for name in fresh:
        if name == MANIFEST:
            continue
        beyond = [d for d in file_differences(committed_dir / name, fresh_dir / name) if not d.within]
        assert not beyond, f"{where}/{name} is not what generate writes: " + "; ".join(summary(beyond)[:4])
    listed = [json.loads(fresh[MANIFEST])["files"], json.loads(committed[MANIFEST])["files"]]
    assert sorted(listed[0]) == sorted(listed[1])
    for name, sha in listed[0].items():
        assert (sha == listed[1][name]) == (fresh[name] == committed[name]), name
    return fresh


def test_generate_default_matches_committed_data(tmp_path):
    # The full default config (about 10 s): data/ must be what the code writes.
    files = generate(tmp_path, progress=False)
    beside = other_datasets(DATA)
    # the cohort table, the knee session and the real recordings live beside the twin
    assert beside == ["cohort", "knee", "real"]
    fresh = _assert_regenerates(tmp_path, DATA, leave_out=beside)
    assert len(files) == len(fresh)
    assert sum(len(b) for b in fresh.values()) < 6e6      # "a few MB"


def test_regeneration_check_fails_on_a_physical_change(tmp_path):
    # the tolerance above must still see what a lab would call a change: 1 mg of COM force in
    # one sample, 0.001° of R_B_S (an element by 2e-5), one marker coordinate's byte
    out = tmp_path / "twin"
    generate(out, TwinConfig.small(figure=False, readme=False), progress=False)
    name = next(p.name for p in (out / "truth").glob("sts_*.csv") if "_pose" not in p.name)
    table = (out / "truth" / name).read_text().splitlines()
    cells = table[40].split(",")
    cells[4] = f"{float(cells[4]) + 0.0098:.4f}"
    moved = tmp_path / name
    moved.write_text("\n".join(table[:40] + [",".join(cells)] + table[41:]) + "\n")
    beyond = [d for d in file_differences(out / "truth" / name, moved) if not d.within]
    assert [d.path for d in beyond] == [f"{name}/f_com_B_x[39]"]
    truth = json.loads((out / "truth" / "truth.json").read_text())
    truth["R_B_S"][0][1] += 2e-5
    (tmp_path / "truth.json").write_text(json.dumps(truth))
    beyond = [d for d in file_differences(out / "truth" / "truth.json", tmp_path / "truth.json") if not d.within]
    assert [d.path for d in beyond] == ["truth.json/R_B_S[0][1]"]
    c3d = bytearray((out / "pose_1.c3d").read_bytes())
    c3d[-100] ^= 1
    (tmp_path / "pose_1.c3d").write_bytes(bytes(c3d))
    assert not all(d.within for d in file_differences(out / "pose_1.c3d", tmp_path / "pose_1.c3d"))


def test_regenerate_keeps_a_table_that_agrees_within_tolerance(tmp_path):
    # data/ written on another CPU: a truth value one written step away. Regenerating here
    # keeps that file as it is (nothing committed changes); a value a physical amount away is
    # an edit the manifest does not know, so generate refuses, as it refuses any edit.
    from imubio.files.run_folders import file_sha256

    out = tmp_path / "twin"
    generate(out, TwinConfig.small(figure=False, readme=False), progress=False)
    name = next(p.name for p in (out / "truth").glob("sts_*.csv") if "_pose" not in p.name)
    path = out / "truth" / name
    table = path.read_text().splitlines()
    cells = table[40].split(",")
    cells[5] = f"{float(cells[5]) + 1e-4:.4f}"             # one step of the last digit
    elsewhere = "\n".join(table[:40] + [",".join(cells)] + table[41:]) + "\n"
    path.write_text(elsewhere)
    manifest = json.loads((out / MANIFEST).read_text())
    manifest["files"][f"truth/{name}"] = file_sha256(path)
    (out / MANIFEST).write_text(json.dumps(manifest, indent=1, sort_keys=True) + "\n")
    generate(out, TwinConfig.small(figure=False, readme=False), progress=False)
    assert path.read_text() == elsewhere
    assert json.loads((out / MANIFEST).read_text())["files"][f"truth/{name}"] == file_sha256(path)


def test_generate_progress_lines(tmp_path, capsys):
    files = generate(tmp_path, TwinConfig.small(), progress=True)
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == len(files)
    assert all(line.startswith("imubio generate: wrote ") for line in err)


# ----------------------------------------------------------------------------- study file

def test_study_toml_parses_and_files_exist():
    study = tomllib.loads((DATA / "study.toml").read_text())
    names = [study["ground_truth"]]
    for key in ("characterisation", "poses", "sit_to_stand"):
        names += study[key]["files"]
    assert len(study["poses"]["files"]) == 5 and len(study["sit_to_stand"]["files"]) == 4
    for name in names:
        assert (DATA / name).is_file(), name
    for name in study["sit_to_stand"]["files"]:
        assert (DATA / "truth" / (Path(name).stem + ".csv")).is_file()
    assert study["imu"]["accel_channels"] == ACCEL and study["imu"]["gyro_channels"] == GYRO


def test_csv_mode_layout(tmp_path):
    cfg = TwinConfig.small(imu_source="csv", imu_rate=256.0, point_rate=120.0, side="left",
                           cluster_labels=("LT1", "LT2", "LT3", "LT4"), proximal_label="LGT",
                           lateral_distal_label="LLFE", medial_distal_label="LMFE",
                           accel_labels=("ax", "ay", "az"), gyro_labels=("gx", "gy", "gz"))
    generate(tmp_path, cfg, progress=False)
    study = tomllib.loads((tmp_path / "study.toml").read_text())
    assert study["imu"]["source"] == "csv" and study["imu"]["csv_time_column"] == "time_s"
    assert study["characterisation"]["files"] == [{"csv": "characterisation_imu.csv"}]
    entry = study["sit_to_stand"]["files"][0]
    assert set(entry) == {"c3d", "csv"}
    trial = read_c3d(tmp_path / entry["c3d"])
    assert trial.point_rate == 120.0 and trial.analogs.shape[1] == 0
    assert trial.point_labels == ["LT1", "LT2", "LT3", "LT4"]
    table = np.loadtxt(tmp_path / entry["csv"], delimiter=",", skiprows=1)
    header = (tmp_path / entry["csv"]).read_text().splitlines()[0].split(",")
    assert header == ["time_s", "ax", "ay", "az", "gx", "gy", "gz"]
    np.testing.assert_allclose(np.diff(table[:, 0]), 1 / 256.0, atol=1e-8)
    truth = np.loadtxt(tmp_path / "truth" / "sts_natural_1.csv", delimiter=",", skiprows=1)
    assert truth.shape[0] == table.shape[0]
    np.testing.assert_allclose(truth[:, 0], table[:, 0], atol=1e-8)


# ----------------------------------------------------------------------------- realism

def _rests(volts: np.ndarray, fs: float, block_s=0.5, min_s=2.0, tol_V=0.02):
    """Static stretches as a user finds them: blocks whose smoothed signals barely move."""
    k = int(0.05 * fs)
    smooth = np.stack([np.convolve(v, np.ones(k) / k, mode="same") for v in volts.T], axis=1)
    nb = int(block_s * fs)
    nblk = volts.shape[0] // nb
    blocks = smooth[:nblk * nb].reshape(nblk, nb, -1)
    still = np.ptp(blocks, axis=1).max(axis=1) < tol_V
    out, i = [], 0
    while i < nblk:
        if still[i]:
            j = i
            while j < nblk and still[j]:
                j += 1
            if (j - i) * block_s >= min_s:
                out.append(slice((i + 1) * nb, (j - 1) * nb))   # trim one block each end
            i = j
        else:
            i += 1
    return out


@pytest.fixture(scope="module")
def characterisation():
    trial = read_c3d(DATA / "characterisation.c3d")
    assert trial.points.shape[1] == 0
    acc, gyr = trial.analogs_of(ACCEL), trial.analogs_of(GYRO)
    rests = _rests(np.hstack([acc, gyr]), trial.analog_rate)
    return trial.analog_rate, acc, gyr, rests


def _density(x: np.ndarray, fs: float, rests, band=(1.0, 10.0)):
    psd = []
    for r in rests:
        f, p = welch(x[r], fs=fs, nperseg=500, axis=0)
        psd.append(p[(f >= band[0]) & (f <= band[1])].mean(axis=0))
    return np.sqrt(np.mean(psd, axis=0))


def test_characterisation_accel_noise_density(characterisation):
    fs, acc, gyr, rests = characterisation
    assert len(rests) >= 9                     # six orientations + rests around three turns
    means = np.array([acc[r].mean(axis=0) for r in rests])
    sens_V_per_g = (means.max(axis=0) - means.min(axis=0)) / 2.0    # six-position
    np.testing.assert_allclose(sens_V_per_g, 1.0, atol=0.05)        # ±4 % spread
    dens_ug = _density(acc, fs, rests) / sens_V_per_g * 1e6
    # Within ±20 % of the datasheet density (the 12-bit ADC adds ≈ 2 %, aliasing ≈ 2 %).
    assert np.all(np.abs(dens_ug / ACCEL_DENSITY_UG - 1) < 0.2), dens_ug


def test_characterisation_gyro_noise_density(characterisation):
    fs, acc, gyr, rests = characterisation
    sens = np.full(3, np.nan)
    for a, b in zip(rests[:-1], rests[1:], strict=True):
        # a hand turn returns to the same orientation: same accelerometer reading either side
        if np.abs(acc[a].mean(0) - acc[b].mean(0)).max() > 0.03:
            continue
        bias = 0.5 * (gyr[a].mean(0) + gyr[b].mean(0))
        area = (gyr[a.stop:b.start] - bias).sum(axis=0) / fs      # V·s
        axis = int(np.argmax(np.abs(area)))
        sens[axis] = abs(area[axis]) / (2 * np.pi)                 # V per rad/s, 360° turn
    assert np.all(np.isfinite(sens)), "expected one 360° turn about each sensor axis"
    sens_dps = sens * np.pi / 180                                   # V per °/s
    np.testing.assert_allclose(sens_dps, 12.5e-3, rtol=0.11)       # ±10 % unit spread
    dens = _density(gyr, fs, rests) / sens_dps
    assert np.all(np.abs(dens / GYRO_DENSITY_DPS - 1) < 0.2), dens


def _flat_runs_at_extreme(v: np.ndarray, min_run=5):
    """Longest run of samples equal to the channel's max (or min) value."""
    best = 0
    for extreme in (v.max(), v.min()):
        hit = np.isclose(v, extreme, atol=1e-6)
        run = 0
        for h in hit:
            run = run + 1 if h else 0
            best = max(best, run)
    return best


def test_fast_trial_gyro_clips_at_rail():
    trial = read_c3d(DATA / "sts_fast_1.c3d")
    gyr = trial.analogs_of(GYRO)
    clipped = [c for c in range(3) if _flat_runs_at_extreme(gyr[:, c]) >= 5
               and abs(np.abs(gyr[:, c] - 2.5).max() - 2.25) < 0.01]   # rails 2.5 ± 2.25 V
    assert clipped, "no gyro channel of the fast trial sits at its rail"
    truth = np.loadtxt(DATA / "truth" / "sts_fast_1.csv", delimiter=",", skiprows=1)
    flagged = truth[:, 7].astype(bool)
    at_rail = np.zeros(len(gyr), bool)
    for c in range(3):
        at_rail |= np.abs(np.abs(gyr[:, c] - 2.5) - 2.25) < 1e-3
    np.testing.assert_array_equal(flagged, at_rail)


def test_natural_trials_peak_omega_and_no_clipping():
    study = tomllib.loads((DATA / "study.toml").read_text())
    natural = [Path(f).stem for f in study["sit_to_stand"]["files"] if "natural" in f]
    assert len(natural) >= 3
    for name in natural:
        truth = np.loadtxt(DATA / "truth" / f"{name}.csv", delimiter=",", skiprows=1)
        peak = np.degrees(np.linalg.norm(truth[:, 1:4], axis=1).max())
        assert 80.0 <= peak <= 150.0, (name, peak)
        assert truth[:, 7].sum() == 0
        gyr = read_c3d(DATA / f"{name}.c3d").analogs_of(GYRO)
        assert np.abs(gyr - 2.5).max() < 2.2


def test_cluster_distance_spread_matches_marker_noise():
    # d = |p1 − p2| with independent noise N(0, diag(σ²)) on each marker gives
    # var(d) ≈ 2 Σ_k σ_k² u_k² for the pair's unit direction u (σ = 0.1 mm, 0.15 mm on
    # the depth axis y), i.e. a spread between 0.1·√2 and 0.15·√2 mm. Sampling error of
    # a std from ≥ 2000 samples is ≈ 1/√(2N) < 2 %, so ±10 % is a tolerance that can fail.
    study = tomllib.loads((DATA / "study.toml").read_text())
    labels = study["segment"]["cluster"]
    measured, expected = [], []
    for f in study["sit_to_stand"]["files"]:
        pts = read_c3d(DATA / f).markers(labels) * 1e3          # mm
        for i in range(4):
            for j in range(i + 1, 4):
                d = pts[:, i] - pts[:, j]
                ok = ~np.isnan(d).any(axis=1)
                dist = np.linalg.norm(d[ok], axis=1)
                u = d[ok] / dist[:, None]
                measured.append(dist - dist.mean())
                expected.append(2 * (u ** 2 @ MARKER_SD_MM ** 2))
    measured = np.concatenate(measured)
    expected = np.concatenate(expected)
    ratio = measured.std() / np.sqrt(expected.mean())
    assert abs(ratio - 1) < 0.1, ratio
    assert 0.1 * np.sqrt(2) * 0.9 < measured.std() < 0.15 * np.sqrt(2) * 1.1


def test_cluster_dropouts_about_two_percent():
    study = tomllib.loads((DATA / "study.toml").read_text())
    labels = study["segment"]["cluster"]
    frac = [np.isnan(read_c3d(DATA / f).markers(labels)[..., 0]).mean()
            for f in study["sit_to_stand"]["files"]]
    assert 0.01 < np.mean(frac) < 0.04


# ----------------------------------------------------------------------------- truth consistency

def _load_truth(folder):
    import json
    return json.loads((folder / "truth" / "truth.json").read_text())


def test_gyro_and_accel_match_truth_after_delay(study_dir):
    # Convert the volts with the true unit parameters, rotate by R_B_S, move the
    # specific force to the COM with eq. 6, and compare with the truth at t − delay.
    # Expected residual: gyro noise 0.05·√(π/2·40) ≈ 0.40 °/s rms (+ 0.03 ADC), so
    # RMSE < 0.6 °/s; accel noise 110 µg·√(π/2·50) ≈ 0.010 m/s² (+ 0.004 ADC) plus the
    # single pole's amplitude error on the few-Hz motion, so RMSE < 0.03 m/s².
    out = study_dir
    truth = _load_truth(out)
    R_B_S = np.array(truth["R_B_S"])
    acc_t, gyr_t = truth["accelerometer"], truth["gyroscope"]
    study = tomllib.loads((out / "study.toml").read_text())
    acc_l, gyr_l = study["imu"]["accel_channels"], study["imu"]["gyro_channels"]
    trial = read_c3d(out / "sts_natural_1.c3d")
    assert trial.first_frame == truth["config"]["first_frame"]
    va, vg = trial.analogs_of(acc_l), trial.analogs_of(gyr_l)
    f_S = np.linalg.solve(np.array(acc_t["matrix_V_per_m_s2"]), (va - acc_t["zero_V"]).T).T
    w_S = np.linalg.solve(np.array(gyr_t["matrix_V_per_rad_s"]),
                          (vg - gyr_t["zero_V"] - f_S @ np.array(gyr_t["g_sensitivity_V_per_m_s2"]).T).T).T
    ref = np.loadtxt(out / "truth" / "sts_natural_1.csv", delimiter=",", skiprows=1)
    t = trial.analog_time
    np.testing.assert_allclose(ref[:, 0], t, atol=1e-9)
    fs = trial.analog_rate

    def at(x, delay):
        return np.stack([np.interp(t - delay, t, c) for c in x.T], axis=1)

    w_true = at(ref[:, 1:4], truth["delay_gyro_s"])
    w_B = w_S @ R_B_S.T
    inner = slice(50, -50)
    rmse_w = np.degrees(np.sqrt(np.mean((w_B - w_true)[inner] ** 2)))
    assert rmse_w < 0.6, rmse_w
    # during the rise (|ω| > 20 °/s) a wrong delay sign (7.4 ms off) at least doubles it
    moving = np.linalg.norm(w_true, axis=1) > np.radians(20)
    w_wrong = at(ref[:, 1:4], truth["delay_gyro_s"] - 2 * truth["imu_clock_offset_s"])
    rmse_move = np.degrees(np.sqrt(np.mean((w_B - w_true)[moving] ** 2)))
    rmse_wrong = np.degrees(np.sqrt(np.mean((w_B - w_wrong)[moving] ** 2)))
    assert rmse_move < 0.6 and rmse_wrong > 2 * rmse_move, (rmse_move, rmse_wrong)
    r = np.array(truth["lever_arm_B_true_m"])
    w_a = at(ref[:, 1:4], truth["delay_accel_s"])
    wd_a = np.gradient(w_a, 1 / fs, axis=0)
    f_com = f_S @ R_B_S.T + np.cross(wd_a, r) + np.cross(w_a, np.cross(w_a, r))
    rmse_f = np.sqrt(np.mean((f_com - at(ref[:, 4:7], truth["delay_accel_s"]))[inner] ** 2))
    assert rmse_f < 0.03, rmse_f


def test_pose_gravity_in_B_matches_markers(study_dir):
    # B from the anatomical markers by the contract's definition (written again here),
    # gravity from the accelerometer through the true calibration and R_B_S: the two
    # must agree within the noise (markers 0.1 mm over 0.4 m ≈ 0.015°, averaged; sway
    # accelerations ≈ 0.01 m/s² ≈ 0.06°), so 0.2°.
    out = study_dir
    truth = _load_truth(out)
    R_B_S = np.array(truth["R_B_S"])
    acc_t = truth["accelerometer"]
    up_G = -np.array(truth["gravity_G"]) / np.linalg.norm(truth["gravity_G"])
    study = tomllib.loads((out / "study.toml").read_text())
    seg = study["segment"]
    for f in study["poses"]["files"]:
        trial = read_c3d(out / f)
        gt, lfe, mfe = (np.nanmean(trial.marker(seg[k]), axis=0)
                        for k in ("proximal", "lateral_distal", "medial_distal"))
        knee = (lfe + mfe) / 2
        y = (gt - knee) / np.linalg.norm(gt - knee)
        z = (lfe - mfe) if seg["side"] == "right" else (mfe - lfe)
        z = z - z.dot(y) * y
        z /= np.linalg.norm(z)
        R_G_B = np.column_stack([np.cross(y, z), y, z])
        f_S = np.linalg.solve(np.array(acc_t["matrix_V_per_m_s2"]),
                              trial.analogs_of(study["imu"]["accel_channels"]).mean(axis=0) - acc_t["zero_V"])
        f_G = R_G_B @ R_B_S @ f_S
        angle = np.degrees(np.arccos(np.clip(f_G.dot(up_G) / np.linalg.norm(f_G), -1, 1)))
        assert angle < 0.2, (f, angle)
        assert abs(np.linalg.norm(f_S) - G) < 0.05


def test_generate_refuses_a_folder_of_someone_elses_files(tmp_path):
    # A lab's folder with its own files must never be written into by `imubio generate`.
    from imubio.twin import TwinConfig, generate

    own = tmp_path / "lab"
    own.mkdir()
    (own / "study.toml").write_text("name = 'our lab'\n")
    (own / "pose_1.c3d").write_bytes(b"ours")
    with pytest.raises(ImubioError, match="refusing to overwrite"):
        generate(own, TwinConfig.small(), progress=False)
    assert (own / "pose_1.c3d").read_bytes() == b"ours"


# ----------------------------------------------------------------------------- folder guard

def _small_twin(folder: Path) -> dict[str, bytes]:
    generate(folder, TwinConfig.small(), progress=False)
    return _tree(folder)


def test_manifest_lists_every_file_with_its_sha256(small):
    import hashlib
    import json

    out, files = small
    assert files[-1] == out / MANIFEST
    listed = json.loads((out / MANIFEST).read_text())["files"]
    tree = _tree(out)
    assert sorted(listed) == sorted(name for name in tree if name != MANIFEST)
    for name, digest in listed.items():
        assert hashlib.sha256(tree[name]).hexdigest() == digest, name


@pytest.mark.slow
def test_generate_refuses_edited_study_keeping_twin_header(tmp_path):
    # The data-loss case of issue 13: a copy of a twin folder whose study file was edited
    # (its first line still the twin's) must not be overwritten.
    folder = tmp_path / "copy"
    _small_twin(folder)
    study = folder / "study.toml"
    text = study.read_text()
    assert text.startswith("# Study file of the imubio digital twin")
    study.write_text(text.replace("max_gap_s = 0.1", "max_gap_s = 0.25"))
    before = _tree(folder)
    with pytest.raises(StudyError, match=r"refusing to overwrite.*") as err:
        generate(folder, TwinConfig.small(), progress=False)
    assert "'study.toml'" in str(err.value) and "changed" in str(err.value)
    assert "empty folder" in str(err.value)
    assert _tree(folder) == before


@pytest.mark.slow
def test_generate_refuses_a_foreign_file_among_twin_files(tmp_path):
    folder = tmp_path / "copy"
    _small_twin(folder)
    (folder / "sts_mine_1.c3d").write_bytes(b"a real recording")
    before = _tree(folder)
    with pytest.raises(StudyError, match="'sts_mine_1.c3d' that imubio generate did not write"):
        generate(folder, TwinConfig.small(), progress=False)
    assert _tree(folder) == before


@pytest.mark.slow
def test_generate_refuses_a_foreign_file_inside_its_own_subfolder(tmp_path):
    # truth/ is the twin's own folder: a file of the user's there is refused and kept
    # (a foreign *top-level* folder is another data set, kept beside the twin: see
    # test_generate_keeps_other_datasets_beside_the_twin).
    folder = tmp_path / "copy"
    _small_twin(folder)
    (folder / "truth" / "notes.txt").write_text("mine")
    with pytest.raises(StudyError, match="truth/notes.txt"):
        generate(folder, TwinConfig.small(), progress=False)
    assert (folder / "truth" / "notes.txt").read_text() == "mine"


@pytest.mark.slow
def test_generate_refuses_twin_folder_without_manifest(tmp_path):
    # A folder that looks like the twin's (its study header) but has no manifest: refused.
    folder = tmp_path / "copy"
    _small_twin(folder)
    (folder / MANIFEST).unlink()
    before = _tree(folder)
    with pytest.raises(StudyError, match="no valid twin_manifest.json"):
        generate(folder, TwinConfig.small(), progress=False)
    assert _tree(folder) == before


def test_generate_refuses_a_file_as_target(tmp_path):
    target = tmp_path / "notes.txt"
    target.write_text("mine")
    with pytest.raises(StudyError, match="is a file"):
        generate(target, TwinConfig.small(), progress=False)
    assert target.read_text() == "mine"


@pytest.mark.slow
def test_generate_rewrites_its_own_unchanged_folder(tmp_path):
    folder = tmp_path / "twin"
    first = _small_twin(folder)
    (folder / "truth" / "sts_fast_1.csv").unlink()        # a deleted twin file is no loss
    generate(folder, TwinConfig.small(), progress=False)
    assert _tree(folder) == first
    assert sorted(p.name for p in tmp_path.iterdir()) == ["twin"]   # no temporary folders left


@pytest.mark.slow
def test_generate_into_an_empty_folder(tmp_path):
    folder = tmp_path / "empty"
    folder.mkdir()
    generate(folder, TwinConfig.small(), progress=False)
    assert (folder / MANIFEST).is_file() and (folder / "study.toml").is_file()


def _fail_study_toml(*args, **kwargs):
    raise RuntimeError("simulated interruption while writing study.toml")


@pytest.mark.slow
def test_generate_interrupted_leaves_no_half_folder(tmp_path, monkeypatch):
    import imubio.twin.writer as writer

    monkeypatch.setattr(writer, "_study_toml", _fail_study_toml)
    with pytest.raises(RuntimeError, match="simulated interruption"):
        generate(tmp_path / "new", TwinConfig.small(), progress=False)
    assert list(tmp_path.iterdir()) == []              # neither the target nor a temporary


@pytest.mark.slow
def test_generate_interrupted_keeps_previous_twin(tmp_path, monkeypatch):
    import imubio.twin.writer as writer

    folder = tmp_path / "twin"
    before = _small_twin(folder)
    monkeypatch.setattr(writer, "_study_toml", _fail_study_toml)
    with pytest.raises(RuntimeError):
        generate(folder, TwinConfig.small(seed=1), progress=False)
    assert _tree(folder) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["twin"]


def test_cli_generate_refusal_exit_code(tmp_path, capsys):
    from imubio.__main__ import main

    lab = tmp_path / "lab"
    lab.mkdir()
    (lab / "study.toml").write_text("name = 'our lab'\n")
    assert main(["generate", "--out", str(lab), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "refusing to overwrite" in err and "study.toml" in err
    assert (lab / "study.toml").read_text() == "name = 'our lab'\n"


def test_cli_cohort_needs_out_and_positive_n(tmp_path):
    from imubio.__main__ import main

    with pytest.raises(SystemExit):
        main(["generate", "--cohort", "2"])
    with pytest.raises(SystemExit):
        main(["generate", "--cohort", "0", "--out", str(tmp_path / "c")])
    with pytest.raises(SystemExit):
        main(["generate", "--seed", "3", "--out", str(tmp_path / "d")])
    assert list(tmp_path.iterdir()) == []


# ----------------------------------------------------------------------------- README, long gap

def _longest_nan_run(x: np.ndarray) -> int:
    best = run = 0
    for missing in np.isnan(x):
        run = run + 1 if missing else 0
        best = max(best, run)
    return best


def test_long_gap_is_configured_not_a_trial_name(tmp_path):
    cfg = TwinConfig.small(readme=True, long_gap_trial=1, long_gap_marker=3, long_gap_s=0.4)
    generate(tmp_path, cfg, progress=False)
    pts = read_c3d(tmp_path / "sts_natural_1.c3d").marker(cfg.cluster_labels[3])
    assert _longest_nan_run(pts[:, 0]) >= 40                       # 0.4 s at 100 Hz
    others = read_c3d(tmp_path / "sts_natural_1.c3d").markers(cfg.cluster_labels[:3])
    assert max(_longest_nan_run(others[:, k, 0]) for k in range(3)) <= cfg.dropout_max_run
    readme = (tmp_path / "README.md").read_text()
    assert "plus one 0.4 s gap of RTC4 in `sts_natural_1`" in readme
    assert "${" not in readme and "twin_manifest.json" in readme


def test_no_long_gap_when_switched_off(tmp_path):
    cfg = TwinConfig.small(readme=True, long_gap_s=0.0)
    generate(tmp_path, cfg, progress=False)
    pts = read_c3d(tmp_path / "sts_natural_1.c3d").markers(cfg.cluster_labels)
    assert max(_longest_nan_run(pts[:, k, 0]) for k in range(4)) <= cfg.dropout_max_run
    assert "plus one" not in (tmp_path / "README.md").read_text()


def test_twin_config_shank_needs_c3d_and_four_cluster_markers():
    with pytest.raises(ImubioError, match="analog channels of the C3D"):
        TwinConfig.small(shank=True, imu_source="csv", imu_rate=256.0)
    with pytest.raises(ImubioError, match="shank cluster has 4 markers"):
        TwinConfig.small(shank=True, shank_cluster_labels=("A", "B", "C"))


def test_twin_config_refuses_unknown_sex():
    with pytest.raises(ImubioError, match="sex is 'other'"):
        TwinConfig(sex="other")


# ----------------------------------------------------------------------------- cohorts

# Published ranges the cohort must lie in, written here (not read from the code):
# stature ≈ 5th–95th percentiles of adults (NHANES 2007–2010), BMI 19–30 kg/m²,
# lever arm 5–10 cm and clock offset "a few ms", rise times (imubio.twin.cohort's sources).
HEIGHT_M = {"male": (1.63, 1.88), "female": (1.50, 1.73)}
BMI = (19.0, 30.0)
COM_FRACTION = {"male": 0.4095, "female": 0.3612}     # de Leva (1996)
# shorter rests and poses for speed; the protocol (5 poses, 3 natural, 1 fast) stays
FAST = dict(char_rest_s=5.0, turn_s=5.0, turn_rest_s=2.0, pose_duration_s=2.0,
            quiet_sit_s=2.0, quiet_stand_s=2.0)


@pytest.fixture(scope="module")
def cohort(tmp_path_factory):
    out = tmp_path_factory.mktemp("cohort") / "c"
    studies = generate_cohort(out, 3, seed=11, progress=False, **FAST)
    return out, studies


def test_cohort_subjects_and_distinct_seeds(cohort):
    import json

    out, studies = cohort
    assert [p.parent.name for p in studies] == ["subject_01", "subject_02", "subject_03"]
    seeds = [json.loads((p.parent / "truth" / "truth.json").read_text())["seed"] for p in studies]
    assert len(set(seeds)) == 3
    record = json.loads((out / "cohort.json").read_text())
    assert [s["seed"] for s in record["subjects"]] == seeds
    assert {s["sex"] for s in record["subjects"]} == {"male", "female"}


def test_cohort_studies_load_with_the_full_protocol(cohort):
    from imubio.study import load_study

    out, studies = cohort
    for path in studies:
        study = load_study(path)
        raw = tomllib.loads(path.read_text())
        assert len(raw["poses"]["files"]) == 5
        sts = raw["sit_to_stand"]["files"]
        assert sum("natural" in f for f in sts) >= 3 and sum("fast" in f for f in sts) == 1
        assert study is not None
        assert (path.parent / MANIFEST).is_file()


def test_cohort_parameters_within_published_ranges(cohort):
    import json

    out, studies = cohort
    for s in json.loads((out / "cohort.json").read_text())["subjects"]:
        truth = json.loads((out / s["folder"] / "truth" / "truth.json").read_text())
        cfg = truth["config"]
        sex = cfg.get("sex", "male")                     # default values are not repeated
        assert sex == s["sex"]
        h, m = cfg["subject_height_m"], cfg["subject_mass_kg"]
        assert HEIGHT_M[sex][0] <= h <= HEIGHT_M[sex][1]
        assert BMI[0] - 0.1 <= m / h ** 2 <= BMI[1] + 0.1  # mass rounded to 0.1 kg
        assert truth["com_fraction"] == COM_FRACTION[sex]
        assert 0.05 <= np.linalg.norm(truth["lever_arm_B_true_m"]) <= 0.10
        assert 0.002 <= truth["imu_clock_offset_s"] <= 0.006
        angles = np.abs(truth["R_B_S_euler_ZYX_deg"])
        assert np.all(angles >= 20) and np.all(angles <= 160)   # tens of degrees, every axis
        for name, meta in truth["trials"].items():
            if name.startswith("sts_natural"):
                assert 1.5 <= meta["rise_time_s"] <= 2.2 and meta["n_gyro_saturated"] == 0
            elif name.startswith("sts_fast"):
                assert 0.8 <= meta["rise_time_s"] <= 1.0
                assert meta["peak_omega_deg_s"] > 150 and meta["n_gyro_saturated"] > 0


def test_cohort_sensor_units_differ(cohort):
    import json

    out, studies = cohort
    zeros = [json.loads((p.parent / "truth" / "truth.json").read_text())["gyroscope"]["zero_V"]
             for p in studies]
    for z in zeros:                                   # within the ±16 °/s null spread
        assert np.all(np.abs(np.array(z) - 2.5) <= 16 * 12.5e-3 * 1.0001)
    assert len({tuple(z) for z in zeros}) == 3


@pytest.mark.slow
def test_cohort_regenerates_byte_identical(cohort, tmp_path):
    out, _ = cohort
    generate_cohort(tmp_path / "again", 3, seed=11, progress=False, **FAST)
    assert _tree(tmp_path / "again") == _tree(out)


def test_cohort_refuses_edited_subject(cohort, tmp_path):
    import shutil

    out, studies = cohort
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    study = copy / "subject_02" / "study.toml"
    study.write_text(study.read_text() + "# our note\n")
    before = _tree(copy)
    with pytest.raises(StudyError, match="subject_02/study.toml"):
        generate_cohort(copy, 3, seed=11, progress=False, **FAST)
    assert _tree(copy) == before


def test_cohort_configs_prefix_stable_and_validated():
    assert cohort_configs(2, seed=5) == cohort_configs(4, seed=5)[:2]
    assert cohort_configs(2, seed=5) != cohort_configs(2, seed=6)
    with pytest.raises(ImubioError, match="cohort size"):
        cohort_configs(0)


def test_cohort_progress_bar_on_stderr(tmp_path, capsys):
    generate_cohort(tmp_path / "c", 1, seed=3, progress=True, **FAST)
    err = capsys.readouterr().err
    assert "imubio cohort" in err and "1/1" in err


def test_generate_unwritable_parent_is_a_study_error(tmp_path, monkeypatch):
    # (a chmod'ed folder does not stop root, so the refusal of the OS is simulated)
    import tempfile

    def refuse(*args, **kwargs):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(tempfile, "mkdtemp", refuse)
    with pytest.raises(StudyError, match="cannot create a working folder.*Permission denied"):
        generate(tmp_path / "twin", TwinConfig.small(), progress=False)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
def test_generate_keeps_other_datasets_beside_the_twin(tmp_path):
    # A folder the manifest does not list (data/real/ in the repository) is another data
    # set: regenerating the twin leaves it byte for byte as it was; a foreign *file* is
    # still refused.
    out = tmp_path / "twin"
    generate(out, TwinConfig.small(), progress=False)
    (out / "real").mkdir()
    (out / "real" / "recording.csv").write_text("time_s,gx\n0,1\n")
    generate(out, TwinConfig.small(), progress=False)
    assert (out / "real" / "recording.csv").read_text() == "time_s,gx\n0,1\n"
    (out / "mine.c3d").write_bytes(b"not the twin's")
    with pytest.raises(StudyError, match="mine.c3d"):
        generate(out, TwinConfig.small(), progress=False)
    assert (out / "mine.c3d").read_bytes() == b"not the twin's"


# ----------------------------------------------------------------------------- the still recording

def test_still_recording_long_small_and_listed():
    trial = read_c3d(DATA / "still.c3d")
    assert trial.analog_rate == 10.0
    duration = trial.analogs.shape[0] / trial.analog_rate
    assert duration >= 600.0                                   # ≥ 10 min: the minimum shows
    assert (DATA / "still.c3d").stat().st_size < 3e6            # a few MB at most
    study = tomllib.loads((DATA / "study.toml").read_text())
    assert study["noise"]["files"] == ["still.c3d"]
    assert "still.c3d" in (DATA / MANIFEST).read_text()


def test_still_recording_in_csv_mode_and_off_by_default_in_small(tmp_path):
    generate(tmp_path / "off", TwinConfig.small(), progress=False)
    assert "[noise]" not in (tmp_path / "off" / "study.toml").read_text()
    cfg = TwinConfig.small(imu_source="csv", imu_rate=250.0, still_duration_s=120.0, still_rate_hz=25.0)
    generate(tmp_path / "csv", cfg, progress=False)
    study = tomllib.loads((tmp_path / "csv" / "study.toml").read_text())
    assert study["noise"]["files"] == [{"csv": "still_imu.csv"}]
    rows = (tmp_path / "csv" / "still_imu.csv").read_text().splitlines()
    assert len(rows) == 1 + 120 * 25


def test_still_rate_must_divide_the_imu_rate():
    with pytest.raises(ImubioError, match="does not divide"):
        TwinConfig(still_rate_hz=7.0)


def test_flicker_generator_is_flat_at_0664_B():
    from imubio.characterisation import noise
    from imubio.twin.sensors import _flicker
    B = 2e-3
    ad = noise.allan_deviation(_flicker(np.random.default_rng(8), 36_000, 10.0, B), 10.0, ci=noise.CI_3SIGMA)
    flat = noise.FLICKER_FACTOR * B
    inside = (ad.low <= flat) & (flat <= ad.high)
    assert inside[(ad.tau >= 1) & (ad.tau <= 300)].all(), np.column_stack([ad.tau, ad.adev / flat])


def test_fold_factor_against_freqz():
    from scipy.signal import freqz

    from imubio.twin.sensors import fine_factor, fold_factor
    cfg = TwinConfig()
    dec = fine_factor(cfg)
    a = np.exp(-2 * np.pi * cfg.gyro_bandwidth_hz / (cfg.imu_rate * dec))
    _, h = freqz([(1 - a) / 2, (1 - a) / 2], [1, -a], worN=2 * np.pi * np.arange(dec) / dec)
    assert fold_factor(cfg, cfg.gyro_bandwidth_hz) == pytest.approx(np.sum(np.abs(h) ** 2), rel=1e-12)
    # a 40 Hz pole sampled at 500 Hz folds about 2 % more power onto 0 Hz
    assert 1.01 < fold_factor(cfg, cfg.gyro_bandwidth_hz) < 1.03
