"""The study's sensor unit: its characterisation (notebook 01), shared by both chains.

The static-pose chain (:mod:`imubio.chains.pipeline`) and the chain aligned from motion
(:mod:`imubio.chains.motion`) both start here when the IMU logs volts; this module sits below
both, so neither imports the other for it.
"""

from __future__ import annotations

import dataclasses
import os
import warnings
from pathlib import Path

import numpy as np

from imubio import characterisation
from imubio.chains import checks
from imubio.characterisation import noise
from imubio.errors import CalibrationFileError, DegenerateInputError, StudyError
from imubio.files import calibration_files
from imubio.files.run_folders import file_sha256
from imubio.files.section_files import read_label_column, read_section_list, sections_from_labels
from imubio.study import Study
from imubio.study.recordings import ImuSignals, join, load_imu, sensor_specs
from imubio.units import LOCAL_GRAVITY

__all__ = ["characterisation_recording", "characterise_sensor", "session_sections", "calibration_figures",
           "noise_recording", "characterise_noise",
           "session_record", "write_session_calibration"]


def characterisation_recording(study: Study) -> ImuSignals:
    """The static characterisation set as one recording (several files joined end to end)."""
    checks.recording_lists(study)
    imu = study.imu
    if study.part_column is not None and imu.layout is not None:
        # imucal's annotated layout: rows section by section, the counter restarting in each
        imu = dataclasses.replace(imu, layout=dataclasses.replace(imu.layout, sections_column=study.part_column))
    return join([load_imu(imu, rec) for rec in study.characterisation], "characterisation files")


def characterise_sensor(study: Study, g: float = LOCAL_GRAVITY, accel_method: str = "tilt_robust"
                        ) -> characterisation.SensorCalibration:
    """Offsets, sensitivities and gyro axes from the static characterisation set (01).

    Several characterisation files are joined end to end (one file per pose is fine); a
    turn must lie within one file, between two rests. ``accel_method`` is passed to
    ``characterisation.accel_six_position``
    (``"paper"``, ``"six_position"`` or the default ``"tilt_robust"``). A session the
    operator has cut into sections (``characterisation.sections``, a section list, or
    ``characterisation.part_column``, imucal's annotated layout) is characterised on
    those sections (``characterisation.characterise_sections``); a study that names a
    calibration file instead (``characterisation.calibration``) gets that file's
    calibration (``calibration_files.read_calibration``; ``accel_method`` does not apply).

    Examples
    --------
    >>> from imubio.study import load_study
    >>> cal = characterise_sensor(load_study())
    >>> len(cal.turns), cal.summary().shape[0]
    (3, 3)
    """
    if study.calibration_file is not None:
        return calibration_files.read_calibration(study.calibration_file, accel_units=study.imu.accel_units,
                                gyro_units=study.imu.gyro_units, sensor_id=study.imu.sensor_id,
                                channels=(study.imu.accel_channels, study.imu.gyro_channels))
    imu = characterisation_recording(study)
    checks.imu_units(study.imu, imu.accel_raw, imu.gyro_raw, "the characterisation set", g=g)
    accel_spec, gyro_spec = sensor_specs(study.imu)
    unknown = [k for k, s in (("accel", accel_spec), ("gyro", gyro_spec)) if np.isinf(s.rails).all()]
    if unknown:
        warnings.warn(f"{study.path.name}: no rails known for the {' and the '.join(unknown)} (no sensor model "
                      "named, no imu.*_rails given): the characterisation's saturation check is off; give "
                      f"imu.{unknown[0]}_rails = [low, high] in the study's units where the unit clips",
                      UserWarning, stacklevel=2)
    kw = dict(turn_angle_deg=study.turn_angle_deg, g=g, accel_method=accel_method,
              accel_spec=accel_spec, gyro_spec=gyro_spec)
    sections = session_sections(study, len(imu.time))
    try:
        if sections is not None:
            return characterisation.characterise_sections(imu.accel_raw, imu.gyro_raw, imu.fs,
                                                          sections, **kw)
        return characterisation.characterise(imu.accel_raw, imu.gyro_raw, imu.fs, **kw)
    except DegenerateInputError as err:
        if sections is not None:
            where = study.sections or study.characterisation[0].csv
            note = checks.turn_units(study.imu, study.turn_angle_deg, imu.accel_raw, imu.gyro_raw, imu.fs)
            raise StudyError(f"{where}: {err}" + (f"; {note}" if note else "")) from None
        note = (checks.turn_units(study.imu, study.turn_angle_deg, imu.accel_raw, imu.gyro_raw, imu.fs)
                or checks.turn_axes(study.imu, study.turn_angle_deg, imu.accel_raw, imu.gyro_raw, imu.fs))
        if note is None:
            raise
        raise StudyError(f"the characterisation set: {note}") from None


def calibration_note(study: Study) -> str:
    """What turned the study's logged values into SI when it is characterised (the set of
    notebook 01, or its calibration file): ``ImuTrial.calibration``'s words."""
    if study.calibration_file is None:
        return "characterisation set (notebook 01)"
    return f"calibration file {study.calibration_file.name} (characterisation.calibration)"


def session_sections(study: Study, samples: int) -> dict[str, slice] | None:
    """The operator's sections of the characterisation session, or None to find them (01).

    From ``characterisation.sections`` (imucal's section list, JSON or CSV) or the
    ``characterisation.part_column`` of the session's CSV (imucal's annotated layout).
    """
    if study.sections is not None:
        sections = read_section_list(study.sections)
        late = [f"{k} ({v.start}–{v.stop})" for k, v in sections.items() if v.stop > samples]
        if late:
            raise StudyError(f"{study.sections}: section(s) {', '.join(late)} end after the "
                             f"session's {samples} samples; is it the section list of this recording?")
        return sections
    if study.part_column is not None:
        rec = study.characterisation[0]
        if rec.csv is None:
            raise StudyError(f"{study.path}: characterisation.part_column names a column of a CSV "
                             f"session, but {rec.name!r} is not a CSV file")
        labels = read_label_column(rec.csv, study.part_column, study.imu.layout)
        return sections_from_labels(labels, str(rec.csv))
    return None


def noise_recording(study: Study) -> ImuSignals | None:
    """The study's long still recording(s) (``[noise]``) joined end to end, or None without one."""
    if not study.noise:
        return None
    return join([load_imu(study.imu, rec) for rec in study.noise], "noise files")


def characterise_noise(study: Study, sensor_cal: characterisation.SensorCalibration,
                       ci: float | None = None) -> list:
    """Noise of the six channels by Allan deviation, from the study's still recording.

    The recording is calibrated with ``sensor_cal`` (SI, frame S) and each channel analysed
    by :func:`imubio.characterisation.noise.characterise_channels` with the study's sensor
    models' bandwidths (the fit range) and datasheet densities (shown beside the result).

    Returns
    -------
    list of imubio.characterisation.noise.ChannelNoise
        accel x, y, z, gyro x, y, z.

    Raises
    ------
    StudyError
        The study has no ``[noise]`` recording, or it is under a minute long or not still
        (:func:`imubio.chains.checks.noise_record`; under ten minutes it warns).
    """
    imu = noise_recording(study)
    if imu is None:
        raise StudyError(f"{study.path}: no [noise] recording; give a long still recording of the "
                         "sensor alone (at least 10 minutes, better an hour or two) as [noise] files = [...]")
    f_S, omega_S = sensor_cal.apply(imu.accel_raw, imu.gyro_raw)
    checks.noise_record(study.noise[0].name if len(study.noise) == 1 else "the [noise] files",
                        omega_S, imu.fs)
    acc_spec, gyr_spec = sensor_specs(study.imu)
    return noise.characterise_channels(
        f_S, omega_S, imu.fs, accel_bandwidth_hz=acc_spec.bandwidth_hz,
        gyro_bandwidth_hz=gyr_spec.bandwidth_hz,
        accel_density=acc_spec.noise_density, gyro_density=gyr_spec.noise_density,
        ci=noise.CI_3SIGMA if ci is None else ci)


def calibration_figures(sensor_cal: characterisation.SensorCalibration, units: str) -> dict:
    """The calibration as ``results.json`` keeps it: zeros, sensitivities and g-sensitivity in S.

    In volts (``units = "V"``): ``accel_zero_V`` (3), ``accel_K_V_per_mps2`` (3×3),
    ``gyro_zero_V`` (3), ``gyro_K_V_per_radps`` (3×3), ``gyro_G_V_per_mps2`` (3×3). An IMU
    logged in SI: offsets in m/s² and rad/s, sensitivities dimensionless, G in s.
    """
    if units in ("V", "counts"):
        u = units
        names = (f"accel_zero_{u}", f"accel_K_{u}_per_mps2", f"gyro_zero_{u}", f"gyro_K_{u}_per_radps",
                 f"gyro_G_{u}_per_mps2")
    else:  # the IMU already in SI units: offsets in m/s² and rad/s, sensitivities dimensionless
        names = ("accel_zero_mps2", "accel_K_1", "gyro_zero_radps", "gyro_K_1", "gyro_G_s")
    acc, gyr = sensor_cal.accel, sensor_cal.gyro
    return dict(zip(names, (acc.zero_V, acc.K, gyr.bias_V, gyr.K, gyr.G), strict=True))


# ------------------------------------------------------------------------------- a session


def session_record(study: Study, cal: characterisation.SensorCalibration, fs: float, samples: int) -> dict:
    """What a calibration file says about the session it came from (JSON-ready)."""
    recs = []
    for rec in study.characterisation:
        f = rec.csv or rec.hdf5 or rec.c3d
        try:
            rel = str(Path(f).relative_to(study.root))
        except ValueError:
            rel = Path(f).name
        recs.append({"name": rec.name, "file": rel, "sha256": file_sha256(Path(f))})
    extra = {}
    if study.sections is not None:
        extra["sections"] = study.sections.name
    if study.part_column is not None:
        extra["part_column"] = study.part_column
    return {"study": study.name, "study_file": Path(study.path).name, "recordings": recs,
            "rate_hz": float(fs), "samples": int(samples), **extra}


def write_session_calibration(study: Study, folder: str | os.PathLike,
                              cal: characterisation.SensorCalibration | None = None, *,
                              date: str | None = None, g: float = LOCAL_GRAVITY) -> tuple[Path, Path]:
    """Characterise a study's sensor and write ``calibration.json`` and ``calibration_imucal.json``.

    Parameters
    ----------
    study : Study
        A study with a characterisation set (a characterisation-only study, typically).
    folder : path
        Where the two files go (a run's folder); created if missing.
    cal : SensorCalibration, optional
        Already computed (:func:`characterise_sensor`); computed if None.

    Returns
    -------
    (Path, Path) — imubio's file and imucal's
    """
    if not study.characterisation:
        raise CalibrationFileError(f"{study.path}: no characterisation set (characterisation.files) "
                                   "to write a calibration from")
    cal = characterise_sensor(study, g=g) if cal is None else cal
    rec = characterisation_recording(study)
    folder = Path(folder)
    units = dict(accel_units=study.imu.accel_units, gyro_units=study.imu.gyro_units)
    ours = calibration_files.write_calibration(cal, folder / "calibration.json", sensor_id=study.imu.sensor_id,
                             session=session_record(study, cal, rec.fs, len(rec.time)), date=date,
                             g=g, channels=(study.imu.accel_channels, study.imu.gyro_channels), **units)
    comment = f"imubio characterisation of {study.name} ({Path(study.path).name})"
    theirs = calibration_files.write_imucal(cal, folder / "calibration_imucal.json", comment=comment, **units)
    return ours, theirs
