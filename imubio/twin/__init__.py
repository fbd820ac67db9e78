"""The digital twin of Kamnik et al.: a simulated lab that writes the default ``data/``.

The paper's recordings are not public, so the notebooks run on files this package
writes: C3D files with optical markers (Optotrak-like, 100 Hz) and the inertial
sensor's six analog outputs (ADXL203 ×2, ADXRS150 ×3, 500 Hz, in volts), a study
file, and the ground truth in open formats. :func:`generate` writes them all;
``python -m imubio generate --out DIR`` calls it and rewrites ``data/`` (recordings byte for byte, the truth
within tolerance on another CPU: docs/testing.md);
:func:`generate_cohort` (``--cohort N``) writes N subjects, each its own study.

How a recording is made
-----------------------
1. Motion (:mod:`~imubio.twin.protocol`, :mod:`~imubio.twin.body`). Each recording is
   a smooth analytic function of time: the thigh's pose from minimum-jerk shank and
   thigh angle profiles of a planar ankle-knee-hip chain, small out-of-plane motion and
   postural sway; or, for the characterisation set, the sensor's pose on a tilted
   table. ``W`` is the true world frame (z exactly up); the optical lab frame ``G`` is
   ``W`` tilted by ``lab_tilt_deg``.
2. Kinematics. Angular velocity, angular acceleration and point accelerations come
   from fourth-order central differences of that function with a 0.2 ms step
   (truncation and round-off errors below 1e-6 in SI units).
3. Sensor (:mod:`~imubio.twin.sensors`). On a fine grid (≥ 5 kHz): volts = zero +
   3×3 sensitivity · signal (+ g-sensitivity) + white noise at the datasheet density,
   single-pole low-pass, clipping at the rails, sampling, 12-bit ADC.
4. Markers. Rigid 4-marker cluster and anatomical markers, in ``G``, white noise per
   lab axis (larger along the camera depth), short dropouts on cluster markers.
5. Files (:mod:`~imubio.twin.writer`): C3D/CSV, ``study.toml``, ``truth/``, the README
   from ``README.template.md``, and ``twin_manifest.json`` last.

Everything random is drawn from ``numpy.random.SeedSequence(seed, spawn_key=(k,))``
with ``k`` a fixed number per purpose (CRC-32 of its name), so one recording's
draws do not depend on the others'.
"""

from imubio.twin.cohort import cohort_configs, generate_cohort
from imubio.twin.config import TwinConfig
from imubio.twin.folder import MANIFEST, check_target
from imubio.twin.writer import generate

__all__ = ["TwinConfig", "generate", "generate_cohort", "cohort_configs", "check_target", "MANIFEST"]
