"""The errors and warnings imubio raises.

Every error derives from :class:`ImubioError`, itself a ``ValueError``, so a
caller can catch one class for anything the suite rejects. Messages say what
was given, what was expected and what to do.
"""

import contextlib
import warnings


class ImubioError(ValueError):
    """Base class of every error imubio raises on bad input."""


class C3DError(ImubioError):
    """A C3D file cannot be read or written (names the file and what is wrong)."""


class LabelError(ImubioError):
    """A marker or analog label was asked for that the recording does not have."""


class StudyError(ImubioError):
    """A study file is missing, malformed, or names something that is not there."""


class DegenerateInputError(ImubioError):
    """Input that cannot determine the quantity asked for (too few, collinear, NaN)."""


class ImubioWarning(UserWarning):
    """Base class of every warning imubio emits."""


class DegenerateGeometryWarning(ImubioWarning):
    """Input that determines the result only poorly (near-collinear, near-degenerate)."""


class SaturationWarning(ImubioWarning):
    """A sensor channel reached its output rail; affected samples are flagged."""


class TableError(ImubioError):
    """A table of samples (text or HDF5) cannot be read (names the file and what is wrong)."""


class CSVError(TableError):
    """An IMU CSV table cannot be read (names the file and what is wrong)."""


class TRCError(TableError):
    """A TRC marker file (OpenSim's marker text format) cannot be read or written; names the
    file, the line and what is wrong."""


class C3DWarning(ImubioWarning):
    """A C3D file has a recoverable defect (truncated data, inconsistent header);
    the message names the file, the defect and what was read instead."""


class AnatomyWarning(DegenerateGeometryWarning):
    """The segment frame disagrees with the anatomy the data show (a mirrored frame from a
    wrong ``segment.side`` or swapped epicondyle labels, a long axis that never points up);
    the message names the labels and settings to check."""


class DataQualityWarning(ImubioWarning):
    """A recording's data look wrong for what the study says it is (a dead channel, a trial
    that does not move, agreement far outside the study's other trials); names the trial."""


class CalibrationFileError(StudyError):
    """A calibration file (imubio's or imucal's JSON) cannot be used: missing keys, another format
    version, another kind of sensor or other units than the study's; the message names the file."""


@contextlib.contextmanager
def warnings_kept_on_failure():
    """Record the warnings a chain raises (the ``with`` target, a list) and pass them on at the
    end; if the chain fails with an :class:`ImubioError`, the warnings recorded before travel in
    its message, since they often say why (a pose whose residual is 19°, a gyro that does not
    follow the markers) where the error only says that nothing was left.

    >>> import warnings
    >>> try:
    ...     with warnings_kept_on_failure():
    ...         warnings.warn("pose_2 leaves a residual of 18.8°")
    ...         raise StudyError("no trial has IMU and marker data overlapping in time")
    ... except StudyError as err:
    ...     print(err)  # doctest: +ELLIPSIS
    no trial has IMU and marker data overlapping in time (before this, the chain warned: pose_2 ...)
    """
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        failure = None
        try:
            yield caught
        except ImubioError as err:
            failure = err
    for w in caught:  # pass them on to the caller (a notebook shows them)
        warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    if failure is None:
        return
    if not caught:
        raise failure
    said = "; ".join(dict.fromkeys(str(w.message) for w in caught))
    try:
        kept = type(failure)(f"{failure} (before this, the chain warned: {said})")
    except TypeError:           # an error class with other arguments: the note goes beside it
        failure.add_note(f"before this, the chain warned: {said}")
        raise failure from None
    raise kept.with_traceback(failure.__traceback__) from None


def number_text(x: float, digits: int = 3) -> str:
    """A number as text for a message, to ``digits`` significant digits (never ``np.float64(...)``).

    >>> number_text(0.123456), number_text(12345.6, 2)
    ('0.123', '1.2e+04')
    """
    return f"{float(x):.{digits}g}"
