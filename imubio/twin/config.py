"""Every knob of the digital twin (:class:`TwinConfig`) and its named random streams."""

from __future__ import annotations

import zlib
from dataclasses import MISSING, dataclass, field, fields

import numpy as np

from imubio.errors import ImubioError
from imubio.units import LOCAL_GRAVITY

__all__ = ["TwinConfig"]

#: Fields added after ``data/`` was first written carry this metadata: ``truth.json``
#: lists them only when they differ from their default, so the committed dataset's
#: bytes do not change when a knob is added (a non-default value is always recorded).
_NEW = {"truth": "if_changed"}


@dataclass(frozen=True)
class TwinConfig:
    """Every knob of the digital twin; the defaults build the committed ``data/``.

    All lengths in metres, times in seconds, rates in Hz, angles in degrees unless
    a name says otherwise. Tuples, never arrays, so a config is hashable and
    printable. Sensor values default to the Analog Devices datasheets (ADXL203,
    ADXRS150); spreads are half-widths of uniform draws of each unit's true value.

    Examples
    --------
    >>> cfg = TwinConfig.small(imu_source="csv", imu_rate=256.0)
    >>> cfg.imu_source, cfg.n_natural, cfg.figure
    ('csv', 1, False)
    >>> TwinConfig(sex="female").proportions["thigh"]     # de Leva (1996), female
    0.3685
    """

    seed: int = 20050614
    study_name: str = "imubio digital twin of Kamnik et al."
    # --- labels and side
    side: str = "right"
    cluster_labels: tuple[str, ...] = ("RTC1", "RTC2", "RTC3", "RTC4")
    proximal_label: str = "RGT"
    lateral_distal_label: str = "RLFE"
    medial_distal_label: str = "RMFE"
    accel_labels: tuple[str, str, str] = ("IMU_AX", "IMU_AY", "IMU_AZ")
    gyro_labels: tuple[str, str, str] = ("IMU_GX", "IMU_GY", "IMU_GZ")
    # --- rates and files
    point_rate: float = 100.0
    imu_rate: float = 500.0           # analog rate of the C3D ("c3d") or CSV rate ("csv")
    imu_source: str = "c3d"           # "c3d": IMU as analog channels; "csv": separate CSV
    first_frame: int = 1
    point_units: str = "mm"
    # --- measurement sets
    n_poses: int = 5
    pose_duration_s: float = 3.0
    natural_rise_s: tuple[float, ...] = (1.75, 1.95, 2.15)
    fast_rise_s: tuple[float, ...] = (0.9,)
    quiet_sit_s: float = 2.5
    quiet_stand_s: float = 2.5
    char_rest_s: float = 6.0
    turn_s: float = 6.0
    turn_rest_s: float = 4.0
    # --- geometry of the experiment
    R_B_S_euler_deg: tuple[float, float, float] = (35.0, -55.0, 120.0)  # intrinsic "ZYX"
    lever_arm_B: tuple[float, float, float] | None = None  # sensor → COM in B; None: from sensor site
    sensor_site_A: tuple[float, float, float] = (0.065, -0.150, 0.055)
    tape_error_sd_m: float = 0.003
    clock_offset_s: float = 0.0037
    lab_tilt_deg: float = 0.2
    lab_tilt_azimuth_deg: float = 30.0
    table_tilt_deg: float = 0.2
    table_face_error_deg: float = 0.1
    heading_deg: float = 12.0
    subject_height_m: float = 1.72
    subject_mass_kg: float = 72.0
    com_fraction: float = 0.4095      # thigh COM from the hip; de Leva (1996) male (female 0.3612)
    g: float = LOCAL_GRAVITY
    # --- markers (Optotrak 3020-like)
    marker_noise_m: float = 1.0e-4
    marker_noise_depth_m: float = 1.5e-4
    depth_axis: int = 1               # lab axis along the camera depth (0=x, 1=y, 2=z)
    dropout_fraction: float = 0.02
    dropout_max_run: int = 8
    long_gap_s: float = 0.3           # one longer gap of one cluster marker (0: none)
    # --- accelerometer ADXL203 (datasheet, Vs = 5 V)
    accel_sensitivity_V_per_g: float = 1.000
    accel_sensitivity_spread: float = 0.04
    accel_zero_V: float = 2.5
    accel_zero_spread_g: float = 0.100
    accel_noise_ug_rtHz: float = 110.0
    accel_bandwidth_hz: float = 50.0
    accel_cross_axis: float = 0.015
    accel_chip_misalignment_deg: float = 1.0
    accel_rails_V: tuple[float, float] = (0.1, 4.9)
    # --- gyroscope ADXRS150 (datasheet, Vs = 5 V)
    gyro_sensitivity_mV_per_dps: float = 12.5
    gyro_sensitivity_spread: float = 0.10
    gyro_zero_V: float = 2.5
    gyro_zero_spread_dps: float = 16.0
    gyro_noise_dps_rtHz: float = 0.05
    gyro_bandwidth_hz: float = 40.0
    gyro_misalignment_deg: float = 1.0
    gyro_g_sensitivity_dps_per_g: float = 0.2
    gyro_rails_V: tuple[float, float] = (0.25, 4.75)
    # --- acquisition
    adc_bits: int = 12
    adc_range_V: tuple[float, float] = (0.0, 5.0)
    fine_rate_min_hz: float = 5000.0
    # --- outputs
    figure: bool = True
    readme: bool = True
    # --- added later (recorded in truth.json only when changed, see _NEW)
    sex: str = field(default="male", metadata=_NEW)
    long_gap_trial: int = field(default=2, metadata=_NEW)    # natural trial number with the gap
    long_gap_marker: int = field(default=1, metadata=_NEW)   # index into cluster_labels
    # --- long still recording for the noise (Allan deviation); 0 s: none
    still_duration_s: float = field(default=7200.0, metadata=_NEW)
    still_rate_hz: float = field(default=10.0, metadata=_NEW)  # logger: block means of imu_rate samples
    # bias drift, in the still recording only (see README.template.md): flicker noise of this
    # bias instability (IEEE 952 B) and a rate random walk, each channel's drawn within
    # ±drift_spread of these; neither datasheet specifies them (assumed values)
    gyro_bias_instability_dps: float = field(default=0.02, metadata=_NEW)
    gyro_rate_random_walk_dps_rts: float = field(default=8e-4, metadata=_NEW)
    accel_bias_instability_ug: float = field(default=60.0, metadata=_NEW)
    accel_rate_random_walk_ug_rts: float = field(default=3.0, metadata=_NEW)
    drift_spread: float = field(default=0.2, metadata=_NEW)
    # --- a second unit on the shank (off by default: data/ is the paper's one-sensor study).
    # Its randomness comes from its own named streams, so switching it on leaves every thigh
    # draw as it was; its channels and markers are added after the thigh's in each file.
    shank: bool = field(default=False, metadata=_NEW)
    shank_cluster_labels: tuple[str, ...] = field(default=("RSC1", "RSC2", "RSC3", "RSC4"), metadata=_NEW)
    shank_landmark_labels: tuple[str, str, str, str] = field(   # LM, MM, lateral/medial tibial condyle
        default=("RLM", "RMM", "RLTC", "RMTC"), metadata=_NEW)
    shank_accel_labels: tuple[str, str, str] = field(default=("SHK_AX", "SHK_AY", "SHK_AZ"), metadata=_NEW)
    shank_gyro_labels: tuple[str, str, str] = field(default=("SHK_GX", "SHK_GY", "SHK_GZ"), metadata=_NEW)
    shank_R_B_S_euler_deg: tuple[float, float, float] = field(default=(-25.0, 40.0, 70.0), metadata=_NEW)
    shank_sensor_site_K: tuple[float, float, float] = field(   # in the shank frame K, right side
        default=(0.040, -0.130, 0.040), metadata=_NEW)
    shank_com_fraction: float = field(default=0.4459, metadata=_NEW)  # de Leva (1996) male, from the knee

    def __post_init__(self) -> None:
        if self.side not in ("right", "left"):
            raise ImubioError(f"TwinConfig: side is {self.side!r}; expected 'right' or 'left'")
        if self.sex not in ("male", "female"):
            raise ImubioError(f"TwinConfig: sex is {self.sex!r}; expected 'male' or 'female' "
                              "(the two sets of de Leva 1996 proportions)")
        if self.imu_source not in ("c3d", "csv"):
            raise ImubioError(f"TwinConfig: imu_source is {self.imu_source!r}; expected 'c3d' or 'csv'")
        ratio = self.imu_rate / self.point_rate
        if self.imu_source == "c3d" and abs(ratio - round(ratio)) > 1e-9:
            raise ImubioError(
                f"TwinConfig: imu_rate {self.imu_rate:g} Hz is not an integer multiple of "
                f"point_rate {self.point_rate:g} Hz, which a C3D file needs; choose another "
                "rate or imu_source='csv'")
        if len(self.cluster_labels) != 4:
            raise ImubioError(f"TwinConfig: cluster_labels has {len(self.cluster_labels)} "
                              "labels; the twin's cluster has 4 markers")
        if not 1 <= self.n_poses <= 5:
            raise ImubioError(f"TwinConfig: n_poses is {self.n_poses}; the twin has 1 to 5 poses")
        if self.still_duration_s and (self.imu_rate / self.still_rate_hz) % 1 > 1e-9:
            raise ImubioError(f"TwinConfig: still_rate_hz {self.still_rate_hz:g} Hz does not divide "
                              f"imu_rate {self.imu_rate:g} Hz; the logger averages whole blocks of samples")
        if self.shank and self.imu_source != "c3d":
            raise ImubioError("TwinConfig: the shank unit is written as analog channels of the C3D "
                              "files; set imu_source='c3d' with shank=True")
        if self.shank and len(self.shank_cluster_labels) != 4:
            raise ImubioError(f"TwinConfig: shank_cluster_labels has {len(self.shank_cluster_labels)} "
                              "labels; the twin's shank cluster has 4 markers")
        if not 0 <= self.long_gap_marker < 4:
            raise ImubioError(f"TwinConfig: long_gap_marker is {self.long_gap_marker}; expected "
                              "an index 0–3 into cluster_labels")

    @classmethod
    def small(cls, **overrides) -> TwinConfig:
        """A reduced study that generates in a few seconds (tests, examples).

        Three poses, one natural and one fast trial, short rests, no figure or README;
        any field may be overridden. Rests stay ≥ 2 s so that the characterisation still
        finds every rest (it trims their ends and needs ≥ 1 s of stillness).
        """
        base = dict(n_poses=3, pose_duration_s=2.0, natural_rise_s=(1.8,), fast_rise_s=(0.9,),
                    quiet_sit_s=2.0, quiet_stand_s=2.0, char_rest_s=2.0, turn_s=5.0,
                    turn_rest_s=2.0, figure=False, readme=False, still_duration_s=0.0)
        base.update(overrides)
        return cls(**base)

    @property
    def n_natural(self) -> int:
        """Number of natural-speed sit-to-stand trials."""
        return len(self.natural_rise_s)

    @property
    def mirror(self) -> float:
        """+1 for a right thigh, -1 for a left one (mirrors lateral coordinates)."""
        return 1.0 if self.side == "right" else -1.0

    @property
    def long_gap_trial_name(self) -> str | None:
        """The natural trial that carries the long cluster-marker gap, or None."""
        if self.long_gap_s <= 0 or not 1 <= self.long_gap_trial <= self.n_natural:
            return None
        return f"sts_natural_{self.long_gap_trial}"

    @property
    def proportions(self) -> dict:
        """de Leva (1996) stature, thigh and shank lengths [m] for this config's sex."""
        return DE_LEVA[self.sex]

    def as_record(self) -> dict:
        """The config as JSON-ready values (tuples as lists) for ``truth.json``."""
        out = {}
        for f in fields(self):
            v = getattr(self, f.name)
            if f.metadata.get("truth") == "if_changed" and f.default is not MISSING and v == f.default:
                continue
            out[f.name] = list(v) if isinstance(v, tuple) else v
        return out


#: de Leva (1996) "Adjustments to Zatsiorsky–Seluyanov's segment inertia parameters",
#: J Biomech 29:1223–1230, table 4: mean stature, thigh (hip to knee joint centre) and
#: shank (knee joint centre to lateral malleolus) lengths, thigh COM from the hip.
DE_LEVA = {
    "male": {"stature": 1.741, "thigh": 0.4222, "shank": 0.4340, "com_fraction": 0.4095},
    "female": {"stature": 1.735, "thigh": 0.3685, "shank": 0.4323, "com_fraction": 0.3612},
}


def named_rng(config: TwinConfig, name: str) -> np.random.Generator:
    """Independent, named random stream: SeedSequence(seed, spawn_key=(crc32(name),))."""
    key = zlib.crc32(name.encode("ascii"))
    return np.random.default_rng(np.random.SeedSequence(config.seed, spawn_key=(key,)))
