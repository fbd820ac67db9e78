"""One figure style and one ``save`` for every notebook, and every figure the notebooks draw.

Modules by role, their public names re-exported here (``from imubio import figures;
figures.fig3(...)``):

- :mod:`~imubio.report.figures.style` — the rcParams (:data:`STYLE`, :func:`apply_style`),
  the colours of the two systems, and :func:`save` / :func:`show`, which write a figure's PNG
  and PDF with their metadata stripped, byte-identical on rerun;
- :mod:`~imubio.report.figures.traces` — long traces decimated for drawing (:func:`decimated`),
  saturated samples shaded;
- one module a family of figures: :mod:`~imubio.report.figures.calibration` (01, 02),
  :mod:`~imubio.report.figures.reference` (03), :mod:`~imubio.report.figures.comparison`
  (04: Fig. 3, every trial at a glance), :mod:`~imubio.report.figures.from_motion` (05, 08),
  :mod:`~imubio.report.figures.cohort` (06), :mod:`~imubio.report.figures.outlook` (07),
  :mod:`~imubio.report.figures.knee` (09).
"""

from imubio.report.figures.calibration import allan_deviation, characterisation_recording, five_pose_gravity
from imubio.report.figures.cohort import cohort_agreement, cohort_bland_altman, cohort_calibration
from imubio.report.figures.comparison import fig3, fig3_all, trials_overview
from imubio.report.figures.from_motion import motion_omega, motion_rigidity
from imubio.report.figures.knee import knee_angles, peak_flexion_bland_altman
from imubio.report.figures.outlook import broad_errors, outlook_com, outlook_inclination
from imubio.report.figures.reference import marker_omega, omega_methods, residual_analysis
from imubio.report.figures.style import (
    COLOURS,
    FORMATS_ENV,
    PROJECT_ROOT,
    STYLE,
    apply_style,
    figure_formats,
    figures_folder,
    save,
    show,
)
from imubio.report.figures.traces import decimated

__all__ = [
    "PROJECT_ROOT", "STYLE", "COLOURS", "FORMATS_ENV", "apply_style", "figure_formats", "figures_folder",
    "save", "show", "decimated",
    "characterisation_recording", "allan_deviation", "five_pose_gravity",
    "residual_analysis", "marker_omega", "omega_methods",
    "fig3", "fig3_all", "trials_overview",
    "motion_omega", "motion_rigidity",
    "cohort_bland_altman", "cohort_calibration", "cohort_agreement",
    "outlook_inclination", "outlook_com", "broad_errors",
    "knee_angles", "peak_flexion_bland_altman",
]
