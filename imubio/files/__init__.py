"""Every reader and writer of the files a study holds or a run leaves: C3D (`c3d`), text tables
of samples (`tables`), IMU logs (`imu_files`), rigid-body poses (`pose_files`), a calibration
session's sections (`section_files`), vendors' IMU exports (`vendor_files`), marker tables
(`marker_files`), calibration files (`calibration_files`), OpenSim tables (`opensim_files`),
and the one rule for which folder a run may write (`run_folders`). Imports only the base and
the math.
"""
