# Paths are relative to the repository root (the book's source folder).
format: jb-book
root: README
parts:
  - caption: The notebooks, step by step through the paper
    chapters:
      - file: notebooks/01_sensor_characterisation
      - file: notebooks/02_five_pose_calibration
      - file: notebooks/03_reference_angular_velocity
      - file: notebooks/04_sit_to_stand_comparison
      - file: notebooks/05_real_recordings
      - file: notebooks/06_cohort
      - file: notebooks/07_outlook_imu_only
      - file: notebooks/08_motion_report
      - file: notebooks/09_knee_angles
  - caption: Using the suite
    chapters:
      - file: docs/study_files
      - file: docs/study_keys
      - file: docs/results
      - file: docs/calibration
      - file: docs/noise
      - file: docs/opensim
      - file: docs/sessions
      - file: docs/joint_angles
      - file: docs/package
      - file: docs/errors
      - file: docs/c3d
      - file: docs/real_recordings
      - file: docs/other_protocols
      - file: docs/vendor_files
      - file: docs/twin
      - file: docs/goals
      - file: docs/frames
      - file: docs/library
      - file: docs/speed
      - file: docs/testing
      - file: docs/jupyterlab
      - file: docs/book
  - caption: The data
    chapters:
      - file: data/README
      - file: data/real/README
  - caption: About
    chapters:
      - file: CHANGELOG
