"""Units: the one home of gravity and of the factors from a file's units to SI.

Two gravities, kept apart because they mean different things:

* :data:`STANDARD_GRAVITY` = 9.80665 m/s² is the *unit* "g" (a definition, CGPM 1901): what a
  datasheet or a file's "g" column means. It converts; it is never a lab's gravity.
* :data:`LOCAL_GRAVITY` = 9.81 m/s² is the default magnitude of a lab's gravity, what the static
  poses' specific force is fitted to (the paper's value; the twin's). A lab that knows its own
  passes ``g=`` (the study's ``[calibration] g``, where the chain takes one).

A value's unit is in its name (``_deg``, ``_dps``, ``_mg``, ``_s``, ``_hz``) or SI.

>>> ACCEL_UNITS["g"] == STANDARD_GRAVITY
True
>>> round(GYRO_UNITS["deg/s"] * 180.0, 12) == round(float(np.pi), 12)
True
"""

from __future__ import annotations

import numpy as np

__all__ = ["STANDARD_GRAVITY", "LOCAL_GRAVITY", "ACCEL_UNITS", "GYRO_UNITS", "RAW_UNITS"]

#: Standard gravity [m/s²]: the unit "g" of datasheets and files (unit conversion only).
STANDARD_GRAVITY = 9.80665
#: A lab's gravity [m/s²] unless told otherwise: the magnitude the static poses are fitted to.
LOCAL_GRAVITY = 9.81

#: Units an IMU channel may be given in, and the factor to SI (None: raw output — volts through
#: the sensor model, counts through the nominal scale — calibrated by the characterisation).
ACCEL_UNITS = {"V": None, "counts": None, "m/s^2": 1.0, "g": STANDARD_GRAVITY}
GYRO_UNITS = {"V": None, "counts": None, "rad/s": 1.0, "deg/s": np.pi / 180.0}
#: Raw units: what the characterisation (or a calibration file) turns into SI.
RAW_UNITS = ("V", "counts")
