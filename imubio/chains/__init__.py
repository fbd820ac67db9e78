"""The chains that turn a study into results: the paper's static-pose chain (`pipeline`), the
chain aligned from motion (`motion`), the sensor unit's characterisation (`unit`), clocks,
checks, the knee from two sensors (`joint_imu`), the IMU-only outlook (`orientation`), the
twin's validation and the shared chain cache.
"""
