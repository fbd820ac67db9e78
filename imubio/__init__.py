"""imubio — an inertial sensor on a body segment, checked against optical markers.

The helper library of the imubio notebook suite, which reproduces Kamnik et al.,
"Design of inertial motion sensor and its usage in biomechanical analysis".

Layers, each importing only from the ones before it (``tests/test_contract.py`` checks):

* flat modules: the base (``errors``, ``units``, ``contract``, ``suite``) and the math
  (``rotations``, ``signals``, ``metrics``, ``sensor``, ``rests``, ``characterisation``,
  ``alignment``, ``markers``, ``kinematics``, ``comparison``, ``hinge_axis``, ``joints``, ...);
* ``files``: every reader and writer (C3D, IMU and pose tables, vendors, calibration files,
  OpenSim tables) and the rule for where a run may write;
* ``study``: study files, sessions, and a study's recordings as the chains need them;
* ``chains``: the paper's chain (``pipeline``), the chain from motion, the knee, the checks;
* ``report``: what the notebooks call (``figures``, the setup and tables);
* ``run``: ``imubio run``, results, cohorts; ``exports``: OpenSim, OpenSense, BIDS;
* ``twin``: the digital twin; ``__main__``: the command line.

A module keeps its name in its folder. The modules the notebooks name as ``from imubio import
pipeline, figures, ...`` are also reachable from here, imported on first use.
"""

import importlib

from imubio.errors import ImubioError

__version__ = "0.2.0.dev0"
__all__ = ["ImubioError", "__version__"]

# public module name -> its layer; imported when first asked for, so `import imubio` stays light
_LAYER_OF = {
    "c3d": "files", "imu_files": "files", "vendor_files": "files", "marker_files": "files",
    "calibration_files": "files", "opensim_files": "files",
    "session": "study", "recordings": "study",
    "pipeline": "chains", "motion": "chains", "joint_imu": "chains", "clocks": "chains",
    "checks": "chains", "unit": "chains", "validation": "chains", "orientation": "chains",
    "figures": "report",
    "runner": "run", "cohort": "run", "results": "run", "timeseries": "run",
    "opensim_export": "exports", "opensense_session": "exports", "bids_export": "exports",
}


def __getattr__(name: str):
    if name in _LAYER_OF:
        return importlib.import_module(f"imubio.{_LAYER_OF[name]}.{name}")
    raise AttributeError(f"module 'imubio' has no attribute {name!r}")
