"""Writing a twin study: C3D/CSV files, the study file, the truth and the README, into a
folder :mod:`imubio.twin.folder` lets it write (new, empty, or the twin's own, unchanged).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from imubio.files.c3d import Trial, write_c3d
from imubio.twin.body import DEG, geometry, shank_geometry
from imubio.twin.config import TwinConfig, named_rng
from imubio.twin.figure import sts_figure
from imubio.twin.folder import write_into_place
from imubio.twin.protocol import simulate_recordings
from imubio.twin.readme import render_readme
from imubio.twin.sensors import draw_unit, fold_factor, lab_frame

#: The knee session (``imubio generate --knee``, ``data/knee/``): the default twin with the
#: shank unit on; no README or figure (docs/joint_angles.md describes it).
KNEE_CONFIG = TwinConfig(shank=True, figure=False, readme=False)


#: The truth series' columns (time_s, omega_B [rad/s], f_com_B [m/s²], gyro_saturated): 1e-6 rad/s
#: and 1e-4 m/s², 100× finer than the sensor's noise a sample, 10⁴× coarser than the rounding
#: that another CPU's kernels leave in them (the COM force is a second finite difference: 6e-9
#: m/s² apart between OpenBLAS's SkylakeX and Haswell kernels). docs/testing.md.
TRUTH_FORMATS = ["%.8f"] + ["%.6f"] * 3 + ["%.4f"] * 3 + ["%d"]
#: Significant digits of truth.json's floats, after rounding below 1e-15 to zero (a coordinate
#: that is zero by construction comes out as 1e-19 on one CPU and 0 on another).
TRUTH_JSON_DIGITS = 10


def _json_truth(value):
    """``value`` with every float at :data:`TRUTH_JSON_DIGITS` digits, so another CPU writes the same."""
    if isinstance(value, dict):
        return {k: _json_truth(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_truth(v) for v in value]
    if isinstance(value, float):
        v = float(f"{round(value, 15):.{TRUTH_JSON_DIGITS}g}")
        return 0.0 if v == 0 else v
    return value


def _say(progress, msg):
    if progress:
        print(f"imubio generate: {msg}", file=sys.stderr)


def _write_csv(path, header, rows, fmts):
    lines = [",".join(header)]
    fmt = ",".join(fmts)
    lines += [fmt % tuple(r) for r in rows.tolist()]
    path.write_text("\n".join(lines) + "\n")


def _write_recording(config, out, rec):
    written = []
    channels = rec.channels or list(config.accel_labels) + list(config.gyro_labels)
    n = rec.points.shape[0]
    with_analog = config.imu_source == "c3d"
    point_rate = rec.rate_hz or config.point_rate      # the still recording: analog only, its own rate
    if rec.kind not in ("characterisation", "still") or with_analog:
        trial = Trial(points=rec.points, point_labels=rec.point_labels, point_rate=point_rate,
                      analogs=rec.volts if with_analog else np.zeros((n, 0)),
                      analog_labels=channels if with_analog else [],
                      analog_units=["V"] * len(channels) if with_analog else [],
                      analog_rate=(rec.rate_hz or config.imu_rate) if with_analog else point_rate,
                      first_frame=config.first_frame, manufacturer="imubio digital twin")
        written.append(write_c3d(out / f"{rec.name}.c3d", trial, units=config.point_units,
                                 overwrite=True))
    if not with_analog:
        path = out / f"{rec.name}_imu.csv"
        _write_csv(path, ["time_s"] + channels, np.column_stack([rec.t_imu, rec.volts]),
                   ["%.8f"] + ["%.7f" if rec.kind != "still" else "%.8f"] * 6)
        written.append(path)
    if rec.truth_rows is not None:
        path = out / "truth" / f"{rec.name}.csv"
        _write_csv(path, ["time_s", "omega_B_x", "omega_B_y", "omega_B_z", "f_com_B_x",
                          "f_com_B_y", "f_com_B_z", "gyro_saturated"],
                   rec.truth_rows, TRUTH_FORMATS)
        written.append(path)
        path = out / "truth" / f"{rec.name}_pose.csv"
        _write_csv(path, ["time_s", "q_G_B_w", "q_G_B_x", "q_G_B_y", "q_G_B_z",
                          "p_com_G_x", "p_com_G_y", "p_com_G_z"],
                   rec.pose_rows, ["%.8f"] + ["%.9f"] * 4 + ["%.7f"] * 3)
        written.append(path)
    if rec.shank is not None and "truth_rows" in rec.shank:
        written += _write_shank_truth(out, rec)
    return written


def _write_shank_truth(out, rec):
    """The shank's truth series of one trial (truth/shank/): ω_B and COM force at the IMU's
    samples, its pose, and the true knee angles at the markers' samples."""
    (out / "truth" / "shank").mkdir(parents=True, exist_ok=True)
    sh = rec.shank
    path = out / "truth" / "shank" / f"{rec.name}.csv"
    _write_csv(path, ["time_s", "omega_B_x", "omega_B_y", "omega_B_z", "f_com_B_x",
                      "f_com_B_y", "f_com_B_z", "gyro_saturated"],
               sh["truth_rows"], TRUTH_FORMATS)
    pose = out / "truth" / "shank" / f"{rec.name}_pose.csv"
    _write_csv(pose, ["time_s", "q_G_B_w", "q_G_B_x", "q_G_B_y", "q_G_B_z",
                      "p_com_G_x", "p_com_G_y", "p_com_G_z"],
               sh["pose_rows"], ["%.8f"] + ["%.9f"] * 4 + ["%.7f"] * 3)
    knee = out / "truth" / "shank" / f"{rec.name}_knee.csv"
    _write_csv(knee, ["time_s", "flexion_deg", "adduction_deg", "internal_rotation_deg"],
               sh["knee_rows"], ["%.8f"] + ["%.7f"] * 3)
    return [path, pose, knee]


def _toml_list(items):
    return "[" + ", ".join(items) + "]"


def _study_toml(config, geo, tape, names):
    def q(s):  # TOML basic strings share JSON's escapes for our labels
        return json.dumps(s)

    csv = config.imu_source == "csv"

    def entry(name, has_c3d=True):
        if not csv:
            return q(f"{name}.c3d")
        parts = ([f"c3d = {q(name + '.c3d')}"] if has_c3d else []) + [f"csv = {q(name + '_imu.csv')}"]
        return "{ " + ", ".join(parts) + " }"

    lever = geo.lever_arm_B + tape
    lines = [
        "# Study file of the imubio digital twin (written by `python -m imubio generate`).",
        "# Paths are relative to this file. See data/README.md for what each file is.",
        f"name = {q(config.study_name)}",
        'ground_truth = "truth/truth.json"            # only for validation cells',
        "",
        "[segment]",
        f'name = "{config.side} thigh"',
        f"side = {q(config.side)}",
        f"cluster = {_toml_list(q(x) for x in config.cluster_labels)}",
        f"proximal = {q(config.proximal_label)}",
        f"lateral_distal = {q(config.lateral_distal_label)}",
        f"medial_distal = {q(config.medial_distal_label)}",
        f"com_fraction = {config.com_fraction!r}",
        "",
        "[imu]",
        f"source = {q(config.imu_source)}",
        'units = "V"',
        f"accel_channels = {_toml_list(q(x) for x in config.accel_labels)}",
        f"gyro_channels = {_toml_list(q(x) for x in config.gyro_labels)}",
        'accel_model = "ADXL203"',
        'gyro_model = "ADXRS150"',
        f"lever_arm_B = {_toml_list(f'{x:.3f}' for x in lever)}   # sensor → COM in B [m], tape-measured",
    ]
    if csv:
        lines.append('csv_time_column = "time_s"')
    lines += [
        "",
        "[characterisation]",
        f"files = [{entry('characterisation', has_c3d=False)}]",
        "turn_angle_deg = 360.0",
        "",
    ]
    if names.get("still"):
        lines += [
            "[noise]                     # a long still recording: Allan deviation (notebook 01)",
            f"files = [{entry(names['still'][0], has_c3d=False)}]",
            "",
        ]
    lines += [
        "[poses]",
        f"files = {_toml_list(entry(n) for n in names['pose'])}",
        "",
        "[sit_to_stand]",
        f"files = {_toml_list(entry(n) for n in names['sts'])}",
        "",
        "[filters]",
        "# marker_cutoff_hz = 6.0   # leave out: the notebooks choose it by residual analysis",
        "max_gap_s = 0.1",
    ]
    return "\n".join(lines) + "\n"


def _shank_study_toml(config, sgeo, tape, names):
    """``study_shank.toml``: the shank unit's study, on the same C3D files as the thigh's."""
    q = json.dumps
    lm, mm, ltc, mtc = config.shank_landmark_labels
    lever = sgeo.lever_arm_B + tape
    lines = [
        "# Study file of the shank unit of the imubio digital twin's knee session (written by",
        "# `python -m imubio generate --knee`): the same recordings as study.toml beside it, the",
        "# second IMU's channels and the shank's markers. See docs/joint_angles.md.",
        f"name = {q(config.study_name + ', shank unit')}",
        'ground_truth = "truth/shank/truth.json"      # only for validation cells',
        "",
        "[segment]",
        f'name = "{config.side} shank"',
        'kind = "shank"',
        f"side = {q(config.side)}",
        f"cluster = {_toml_list(q(x) for x in config.shank_cluster_labels)}",
        f"landmarks = {{ lateral_malleolus = {q(lm)}, medial_malleolus = {q(mm)}, "
        f"lateral_condyle = {q(ltc)}, medial_condyle = {q(mtc)} }}",
        f"com_fraction = {config.shank_com_fraction!r}   # from the condyles towards the malleoli",
        "",
        "[imu]",
        'source = "c3d"',
        'units = "V"',
        f"accel_channels = {_toml_list(q(x) for x in config.shank_accel_labels)}",
        f"gyro_channels = {_toml_list(q(x) for x in config.shank_gyro_labels)}",
        'accel_model = "ADXL203"',
        'gyro_model = "ADXRS150"',
        f"lever_arm_B = {_toml_list(f'{x:.3f}' for x in lever)}   # sensor → COM in B [m], tape-measured",
        "",
        "[characterisation]",
        'files = ["characterisation_shank.c3d"]',
        "turn_angle_deg = 360.0",
        "",
        "[poses]",
        f"files = {_toml_list(q(n + '.c3d') for n in names['pose'])}",
        "",
        "[sit_to_stand]",
        f"files = {_toml_list(q(n + '.c3d') for n in names['sts'])}",
        "",
        "[filters]",
        "max_gap_s = 0.1",
    ]
    return "\n".join(lines) + "\n"


def _truth(config, geo, unit, tape, recs):
    g = config.g

    def mat(a):
        return np.asarray(a, float).round(15).tolist()

    def vec(a):
        return [float(x) for x in np.asarray(a, float).ravel()]

    def misalign(M):
        return vec(np.degrees(np.arccos(np.clip(np.abs(np.diag(M)) / np.linalg.norm(M, axis=1), -1, 1))))

    tau_a = 1 / (2 * np.pi * config.accel_bandwidth_hz)
    tau_g = 1 / (2 * np.pi * config.gyro_bandwidth_hz)
    R_W_G = lab_frame(config)
    trials = {r.name: r.meta for r in recs}
    return {
        "seed": config.seed,
        "generator": "imubio.twin.generate with TwinConfig(); see data/README.md",
        "g_m_s2": g,
        "gravity_G": vec(R_W_G.T @ np.array([0, 0, -g])),
        "lab_tilt_deg": config.lab_tilt_deg,
        "R_W_G": mat(R_W_G),
        "R_B_S": mat(geo.R_B_S),
        "R_B_S_euler_ZYX_deg": list(config.R_B_S_euler_deg),
        "lever_arm_B_true_m": vec(geo.lever_arm_B),
        "lever_arm_B_study_m": vec(np.round(geo.lever_arm_B + tape, 3)),
        "imu_clock_offset_s": config.clock_offset_s,
        "imu_clock_offset_definition": (
            "IMU sample k, labelled analog_time[k] (or the CSV time_s[k]), was taken at true "
            "time analog_time[k] - imu_clock_offset_s: the IMU lags the optical clock by the offset"),
        "delay_accel_s": config.clock_offset_s + tau_a,
        "delay_gyro_s": config.clock_offset_s + tau_g,
        "com_fraction": config.com_fraction,
        "side": config.side,
        "accelerometer": {
            "model": "ADXL203",
            "zero_V": vec(unit.accel_zero_V),
            "sensitivity_V_per_m_s2": vec(unit.accel_sens),
            "sensitivity_V_per_g": vec(unit.accel_sens * g),
            "matrix_V_per_m_s2": mat(unit.accel_M),
            "matrix_definition": "volts = zero_V + matrix @ f_S (f_S specific force in S, m/s2)",
            "axis_misalignment_deg": misalign(unit.accel_M),
            "noise_density_V_rtHz": vec(unit.accel_noise_V),
            "noise_density_ug_rtHz": config.accel_noise_ug_rtHz,
            "bandwidth_hz": config.accel_bandwidth_hz,
            "rails_V": list(config.accel_rails_V),
        },
        "gyroscope": {
            "model": "ADXRS150",
            "zero_V": vec(unit.gyro_zero_V),
            "sensitivity_V_per_rad_s": vec(unit.gyro_sens),
            "sensitivity_mV_per_deg_s": vec(unit.gyro_sens * 1e3 * DEG),
            "matrix_V_per_rad_s": mat(unit.gyro_M),
            "g_sensitivity_V_per_m_s2": mat(unit.gyro_G),
            "matrix_definition": ("volts = zero_V + matrix @ omega_S + g_sensitivity @ f_S "
                                  "(omega_S rad/s, f_S m/s2, both in S)"),
            "axis_misalignment_deg": misalign(unit.gyro_M),
            "noise_density_V_rtHz": vec(unit.gyro_noise_V),
            "noise_density_deg_s_rtHz": config.gyro_noise_dps_rtHz,
            "bandwidth_hz": config.gyro_bandwidth_hz,
            "rails_V": list(config.gyro_rails_V),
        },
        "adc": {"bits": config.adc_bits, "range_V": list(config.adc_range_V),
                "lsb_V": (config.adc_range_V[1] - config.adc_range_V[0]) / 2 ** config.adc_bits},
        "rates_hz": {"point": config.point_rate, "imu": config.imu_rate,
                     "imu_source": config.imu_source},
        "marker_noise_m": {"per_axis": config.marker_noise_m, "depth": config.marker_noise_depth_m,
                           "depth_axis": config.depth_axis},
        "cluster_in_B_m": mat((geo.cluster_A - geo.com_A) @ geo.R_A_B),
        "anatomical_in_B_m": {k: vec(geo.R_A_B.T @ (v - geo.com_A)) for k, v in geo.landmarks_A.items()},
        "trials": trials,
        "config": config.as_record(),
        **_noise_truth(config, unit, recs),
    }


def _noise_truth(config, unit, recs):
    """The still recording's true noise per channel (accel x, y, z, gyro x, y, z), in SI.

    White noise: the one-sided density at the recorded samples — the datasheet's, times the
    sampling's aliasing of the single-pole output (√fold), plus the ADC's quantisation
    (LSB²/12 spread over 0–imu_rate/2); block means keep the low-frequency density.
    """
    still = next((r for r in recs if r.kind == "still"), None)
    if still is None:
        return {}
    g = config.g
    sens = np.concatenate([np.linalg.norm(unit.accel_M, axis=1), np.linalg.norm(unit.gyro_M, axis=1)])
    datasheet = np.array([config.accel_noise_ug_rtHz * 1e-6 * g] * 3 + [config.gyro_noise_dps_rtHz * DEG] * 3)
    fold = np.array([fold_factor(config, config.accel_bandwidth_hz)] * 3 +
                    [fold_factor(config, config.gyro_bandwidth_hz)] * 3)
    lsb = (config.adc_range_V[1] - config.adc_range_V[0]) / 2 ** config.adc_bits
    quant = lsb ** 2 / (6 * config.imu_rate) / sens ** 2                  # one-sided, SI²/Hz
    white = np.sqrt(datasheet ** 2 * fold + quant)
    m = still.meta
    vec = lambda a: [float(x) for x in a]  # noqa: E731
    return {"noise": {
        "recording": "still",
        "channels": ["accel_x", "accel_y", "accel_z", "gyro_x", "gyro_y", "gyro_z"],
        "units": "accelerometer m/s2, gyroscope rad/s (densities per sqrt(Hz), K per sqrt(s))",
        "white_density_one_sided": vec(white),
        "white_density_datasheet": vec(datasheet),
        "white_density_definition": (
            "one-sided (rms = density * sqrt(bandwidth)) at the recorded samples: the datasheet "
            "density with the sampling's aliasing of the single-pole output and the ADC's "
            "quantisation; the Allan deviation's N at tau = 1 s is this / sqrt(2)"),
        "bias_instability": vec(m["bias_instability_SI"]),
        "bias_instability_definition": ("flicker noise of two-sided PSD B^2/(2 pi f) (IEEE Std 952): "
                                        "Allan deviation flat at 0.664 B"),
        "rate_random_walk": vec(m["rate_random_walk_SI_rts"]),
        "rate_random_walk_definition": "random walk of the bias: Allan deviation K sqrt(tau/3)",
        "bandwidth_hz": [config.accel_bandwidth_hz] * 3 + [config.gyro_bandwidth_hz] * 3,
    }}




# ----------------------------------------------------------------------------- public

def write_study(root: Path, config: TwinConfig, say, **readme) -> list[str]:
    """Simulate the study and write it into ``root``; returns paths relative to ``root``.
    ``readme`` passes the README's ``title`` and ``regenerate`` command."""

    (root / "truth").mkdir(parents=True, exist_ok=True)
    geo = geometry(config)
    unit = draw_unit(config, named_rng(config, "sensor unit"))
    tape = named_rng(config, "tape measure").normal(size=3) * config.tape_error_sd_m
    written: list[str] = []

    def done(path):
        rel = Path(path).relative_to(root).as_posix()
        written.append(rel)
        say(rel)

    shank = None
    if config.shank:
        shank = (shank_geometry(config, geo), draw_unit(config, named_rng(config, "shank sensor unit")))
    recs = []
    names = {"pose": [], "sts": [], "still": []}
    for rec in simulate_recordings(config, geo, unit, shank):
        for path in _write_recording(config, root, rec):
            done(path)
        if rec.kind in names:
            names[rec.kind].append(rec.name)
        rec.points = rec.volts = None          # keep only what the README and truth need
        recs.append(rec)
    if shank is not None:
        for path in _write_shank_study(root, config, shank, recs, names):
            done(path)
        recs = [r for r in recs if r.name != "characterisation_shank"]
    truth = _truth(config, geo, unit, tape, recs)
    path = root / "truth" / "truth.json"
    path.write_text(json.dumps(_json_truth(truth), indent=1, sort_keys=True) + "\n")
    done(path)
    path = root / "study.toml"
    path.write_text(_study_toml(config, geo, tape, names))
    done(path)
    if shank is not None:  # both units in one study file: the session with its knee (docs/sessions.md)
        session = root / "study_knee.toml"
        session.write_text(_session_toml(config, path.read_text(), (root / "study_shank.toml").read_text()))
        done(session)
    if config.figure:
        done(sts_figure(config, geo, recs, root))
    if config.readme:
        path = root / "README.md"
        path.write_text(render_readme(config, truth, recs, written, root, **readme))
        done(path)
    return written


#: Tables of a one-sensor study file that belong to its sensor in a study listing several.
_SENSOR_TABLES = ("segment", "imu", "characterisation", "noise")


def _tables(text: str) -> tuple[list[str], dict[str, list[str]]]:
    """A study file this module wrote, cut into its top-level key lines and its tables' lines."""
    top, tables, current = [], {}, None
    for line in text.splitlines():
        if line.startswith("["):
            current = line.split("]")[0].strip("[")
            tables[current] = [line[line.index("]") + 1:]]  # a comment after the header stays
        elif current is None:
            if line and not line.startswith("#"):
                top.append(line)
        elif line:
            tables[current].append(line)
    return top, tables


def _session_toml(config, thigh_text: str, shank_text: str) -> str:
    """``study_knee.toml``: the two units' studies as one, each sensor's tables under its
    ``[[sensors]]``, the poses, trials and filters shared, and the knee between them."""
    lines = [
        "# The knee session of the imubio digital twin (written by `python -m imubio generate --knee`):",
        "# the thigh's and the shank's unit in one study file, the same recordings as study.toml and",
        "# study_shank.toml beside it, and the knee joint between them. See docs/sessions.md.",
        f"name = {json.dumps(config.study_name + ', knee session')}",
    ]
    shared = None
    for sensor, text in (("thigh", thigh_text), ("shank", shank_text)):
        top, tables = _tables(text)
        shared = shared or tables
        lines += ["", "[[sensors]]", f"name = {json.dumps(sensor)}",
                  *[ln for ln in top if ln.startswith("ground_truth")]]
        for key in _SENSOR_TABLES:
            if key in tables:
                head, *body = tables[key]
                lines += ["", f"[sensors.{key}]{head}", *body]
    for key in ("poses", "sit_to_stand", "filters"):
        head, *body = shared[key]
        lines += ["", f"[{key}]{head}", *body]
    lines += ["", "[[joints]]", 'joint = "knee"', 'proximal = "thigh"', 'distal = "shank"']
    return "\n".join(lines) + "\n"


def _write_shank_study(root: Path, config: TwinConfig, shank, recs, names) -> list[Path]:
    """The shank unit's truth (truth/shank/truth.json, the layout of truth.json, plus the
    true knee angles' summary) and its study file ``study_shank.toml``."""
    sgeo, sunit = shank
    tape = named_rng(config, "shank tape measure").normal(size=3) * config.tape_error_sd_m
    srecs = []
    for rec in recs:
        if rec.name == "characterisation_shank":
            srecs.append(rec)
        elif rec.shank is not None:
            srecs.append(_Shadow(rec.name, rec.shank["meta"], rec.kind))
    truth = _truth(config, sgeo, sunit, tape, srecs)
    truth["R_B_S_euler_ZYX_deg"] = list(config.shank_R_B_S_euler_deg)
    truth["com_fraction"] = config.shank_com_fraction
    truth["segment"] = "shank"
    truth["anatomical_in_B_m"] = {k: [float(x) for x in sgeo.R_A_B.T @ (v - sgeo.com_A)]
                                  for k, v in sgeo.landmarks_A.items()}
    truth["knee_angles"] = {
        "definition": ("knee joint angles by the ISB joint coordinate system (Grood and Suntay 1983) "
                       "between the thigh frame of study.toml and the shank frame of study_shank.toml, "
                       "both true (no marker noise): flexion, adduction (varus), internal rotation "
                       "[deg], imubio.joints.joint_angles; per trial in truth/shank/<trial>_knee.csv"),
        "peak_flexion_deg": {r.name: r.meta["peak_knee_flexion_deg"] for r in srecs
                             if "peak_knee_flexion_deg" in r.meta}}
    (root / "truth" / "shank").mkdir(parents=True, exist_ok=True)
    path = root / "truth" / "shank" / "truth.json"
    path.write_text(json.dumps(_json_truth(truth), indent=1, sort_keys=True) + "\n")
    study = root / "study_shank.toml"
    study.write_text(_shank_study_toml(config, sgeo, tape, names))
    return [path, study]


class _Shadow:
    """A recording's name, meta and kind, as :func:`_truth` reads them."""

    def __init__(self, name, meta, kind):
        self.name, self.meta, self.kind = name, meta, kind


def generate(out_dir, config: TwinConfig = TwinConfig(), progress: bool = True) -> list[Path]:
    """Simulate the whole study and write it to ``out_dir`` (byte-identical on rerun).

    Parameters
    ----------
    out_dir : path-like
        Output folder, created if missing. An existing folder is written only if it is
        empty or holds exactly what the twin wrote there (see :func:`imubio.twin.folder.check_target`); a
        lab's own files are never overwritten. The study is written into a temporary
        sibling folder and moved into place, so an interrupted run changes nothing.
    config : TwinConfig
        The twin's knobs; the default builds the committed ``data/``.
    progress : bool
        Print one short line per file written to stderr.

    Returns
    -------
    list of Path
        The files written (``out_dir / name``), in the order written; the last is
        ``twin_manifest.json``.

    Raises
    ------
    StudyError
        ``out_dir`` holds a file the twin did not write, or one edited since.

    Examples
    --------
    >>> import tempfile, tomllib
    >>> from pathlib import Path
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     files = generate(tmp, TwinConfig.small(), progress=False)
    ...     study = tomllib.loads((Path(tmp) / "study.toml").read_text())
    >>> study["sit_to_stand"]["files"]
    ['sts_natural_1.c3d', 'sts_fast_1.c3d']
    >>> files[-1].name
    'twin_manifest.json'
    """
    out = Path(out_dir)

    def say(rel):
        _say(progress, f"wrote {out / rel}")

    rel = write_into_place(out, lambda tmp: write_study(tmp, config, say))
    say(rel[-1])
    return [out / r for r in rel]
