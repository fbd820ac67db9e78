"""Cohorts of twin subjects: N subjects, each with its own anthropometry, mounting,
sensor unit and seed, each written as its own study (``subject_01/study.toml``, …).

Ranges (uniform draws unless stated):

- sex alternates male, female, male, … (subject 1 is male);
- stature within about the 5th–95th percentiles of adults: men 1.63–1.88 m, women
  1.50–1.73 m (NHANES 2007–2010; Fryar, Gu & Ogden 2012, Vital Health Stat 11(252));
- mass from a body-mass index of 19–30 kg/m² (WHO normal weight to the upper end of
  overweight) times stature²;
- segment proportions and thigh COM by sex from de Leva (1996) (see ``config.DE_LEVA``);
- sensor-to-thigh rotation ``R_B_S``: intrinsic ZYX angles of 20–160° (z, x) and
  20–70° (y) in magnitude, random sign, i.e. tens of degrees about every axis (the
  paper, Section 2: the sensor is fixed wherever convenient, arbitrarily oriented),
  redrawn until the thigh's flexion axis z_B lies within 26° (cos ≥ 0.9) of one sensor
  axis: the fast rise's ≈ 250 °/s then clips that gyro (ADXRS150 range ±150 °/s), as
  the fast trial is meant to;
- sensor site on the anterolateral thigh, redrawn until the lever arm to the COM is
  5–10 cm (the twin's choice: a sensor strapped to the thigh's surface, de Leva's COM
  inside it); clock offset 2–6 ms (the twin's choice, "a few ms"); heading ±30°;
- rise times: three natural in 1.65–2.2 s (around the mean self-selected rise of 1.91 s,
  Kerr et al. 1997, Clin Biomech 12(4):236–245; less the fastest end, whose peak thigh
  rate would reach the gyro's 150 °/s range) and one fast in 0.85–0.95 s (≈ 0.9 s,
  above the range);
- the sensor unit is drawn from the datasheet spreads by each subject's own seed.
"""

from __future__ import annotations

import json
import sys
import zlib
from dataclasses import replace
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from imubio.errors import ImubioError
from imubio.twin.body import geometry
from imubio.twin.config import DE_LEVA, TwinConfig
from imubio.twin.folder import write_into_place, write_manifest
from imubio.twin.writer import write_study

__all__ = ["cohort_configs", "generate_cohort", "COHORT_RANGES"]

#: The published ranges the draws lie in (see the module docstring for the sources).
COHORT_RANGES = {
    "height_m": {"male": (1.63, 1.88), "female": (1.50, 1.73)},
    "bmi_kg_m2": (19.0, 30.0),
    "lever_arm_m": (0.05, 0.10),
    "clock_offset_s": (0.002, 0.006),
    "natural_rise_s": (1.65, 2.2),
    "fast_rise_s": (0.85, 0.95),
    "flexion_axis_min_cos": 0.9,
}
DEFAULT_SEED = 20050614


def _subject_rng(seed: int, i: int) -> np.random.Generator:
    key = zlib.crc32(b"cohort subject")
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(key, i)))


def _signed(rng, lo, hi):
    return float(rng.choice([-1.0, 1.0]) * rng.uniform(lo, hi))


def cohort_configs(n: int, seed: int = DEFAULT_SEED, **overrides) -> list[TwinConfig]:
    """N twin subjects drawn within published ranges, one seed each.

    Subject ``i`` depends only on ``seed`` and ``i``, so the first subjects of a larger
    cohort are those of a smaller one.

    Parameters
    ----------
    n : int
        Number of subjects (≥ 1).
    seed : int
        Seed of the cohort; each subject's own seed is drawn from it.
    **overrides
        TwinConfig fields applied to every subject (e.g. shorter rests for speed).

    Returns
    -------
    list of TwinConfig
        Each with the full protocol: characterisation set, five poses, three natural
        and one fast sit-to-stand (unless overridden).

    Examples
    --------
    >>> cfgs = cohort_configs(2, seed=1)
    >>> [c.sex for c in cfgs], len({c.seed for c in cfgs})
    (['male', 'female'], 2)
    >>> all(1.50 <= c.subject_height_m <= 1.88 for c in cfgs)
    True
    """
    if int(n) != n or n < 1:
        raise ImubioError(f"cohort size is {n!r}; expected a whole number of subjects ≥ 1")
    out, seeds = [], set()
    for i in range(int(n)):
        rng = _subject_rng(seed, i)
        sub_seed = int(rng.integers(1, 2 ** 31 - 1))
        while sub_seed in seeds:                  # distinct seeds, deterministically
            sub_seed += 1
        seeds.add(sub_seed)
        sex = "male" if i % 2 == 0 else "female"
        h = round(float(rng.uniform(*COHORT_RANGES["height_m"][sex])), 3)
        mass = round(float(rng.uniform(*COHORT_RANGES["bmi_kg_m2"])) * h * h, 1)
        while True:   # the flexion axis z_B within 26° of a sensor axis, so the fast rise clips
            euler = (round(_signed(rng, 20, 160), 1), round(_signed(rng, 20, 70), 1),
                     round(_signed(rng, 20, 160), 1))
            z_B_in_S = Rotation.from_euler("ZYX", euler, degrees=True).as_matrix()[2]
            if np.abs(z_B_in_S).max() >= COHORT_RANGES["flexion_axis_min_cos"]:
                break
        natural = tuple(round(float(x), 2) for x in rng.uniform(*COHORT_RANGES["natural_rise_s"], 3))
        fast = (round(float(rng.uniform(*COHORT_RANGES["fast_rise_s"])), 2),)
        base = TwinConfig(
            seed=sub_seed, study_name=f"imubio digital twin, cohort subject {i + 1:02d}",
            sex=sex, subject_height_m=h, subject_mass_kg=mass,
            com_fraction=DE_LEVA[sex]["com_fraction"], R_B_S_euler_deg=euler,
            clock_offset_s=round(float(rng.uniform(*COHORT_RANGES["clock_offset_s"])), 5),
            heading_deg=round(float(rng.uniform(-30, 30)), 1),
            natural_rise_s=natural, fast_rise_s=fast, figure=False,
            still_duration_s=0.0)   # no 2-hour still recording per subject: the noise is the unit's
        lo, hi = COHORT_RANGES["lever_arm_m"]
        for _ in range(1000):                      # sensor site: anterolateral thigh surface
            site = (round(float(rng.uniform(0.03, 0.08)), 3), round(float(rng.uniform(-0.25, -0.08)), 3),
                    round(float(rng.uniform(0.04, 0.09)), 3))
            cfg = replace(base, sensor_site_A=site)
            if lo <= np.linalg.norm(geometry(cfg).lever_arm_B) <= hi:
                break
        else:  # pragma: no cover - the site box makes this practically impossible
            raise ImubioError("cohort: no sensor site with a 5–10 cm lever arm was found")
        out.append(replace(cfg, **overrides) if overrides else cfg)
    return out


def _subject_record(folder: str, cfg: TwinConfig) -> dict:
    geo = geometry(cfg)
    return {"folder": folder, "study": f"{folder}/study.toml", "seed": cfg.seed, "sex": cfg.sex,
            "height_m": cfg.subject_height_m, "mass_kg": cfg.subject_mass_kg,
            "R_B_S_euler_ZYX_deg": list(cfg.R_B_S_euler_deg),
            "lever_arm_B_true_m": [float(x) for x in geo.lever_arm_B],
            "clock_offset_s": cfg.clock_offset_s, "natural_rise_s": list(cfg.natural_rise_s),
            "fast_rise_s": list(cfg.fast_rise_s)}


def generate_cohort(out_dir, n: int, seed: int = DEFAULT_SEED, progress: bool = True,
                    **overrides) -> list[Path]:
    """Write ``n`` twin subjects to ``out_dir/subject_01/…``, each its own study.

    The folder is guarded like :func:`~imubio.twin.generate` (new, empty, or the twin's
    own unchanged output), written into a temporary sibling and moved into place. Each
    subject folder holds its study file, C3D files, truth, README and manifest;
    ``cohort.json`` lists the subjects and their drawn parameters.

    Parameters
    ----------
    out_dir : path-like
        Output folder of the cohort.
    n : int
        Number of subjects.
    seed : int
        Seed of the cohort (see :func:`cohort_configs`).
    progress : bool
        One progress bar over the subjects on stderr (tqdm).
    **overrides
        TwinConfig fields applied to every subject.

    Returns
    -------
    list of Path
        Each subject's ``study.toml``, in order.
    """
    from tqdm import tqdm  # tqdm only with progress on

    configs = cohort_configs(n, seed, **overrides)
    out = Path(out_dir)
    width = max(2, len(str(len(configs))))
    folders = [f"subject_{i + 1:0{width}d}" for i in range(len(configs))]

    def fill(tmp: Path) -> list[str]:
        rel: list[str] = []
        with tqdm(total=len(configs), desc="imubio cohort", unit="subject", file=sys.stderr,
                  disable=not progress) as bar:
            for folder, cfg in zip(folders, configs, strict=True):
                root = tmp / folder
                cmd = f".venv/bin/python -m imubio generate --cohort {len(configs)} --seed {seed} --out DIR"
                files = write_study(root, cfg, lambda r: None, title=f"{folder}/", regenerate=cmd)
                files.append(write_manifest(root, files))
                rel += [f"{folder}/{r}" for r in files]
                bar.update(1)
        record = {"n_subjects": len(configs), "seed": seed, "ranges": COHORT_RANGES,
                  "overrides": {k: (list(v) if isinstance(v, tuple) else v) for k, v in overrides.items()},
                  "subjects": [_subject_record(f, c) for f, c in zip(folders, configs, strict=True)]}
        (tmp / "cohort.json").write_text(json.dumps(record, indent=1, sort_keys=True) + "\n")
        return rel + ["cohort.json"]

    write_into_place(out, fill)
    return [out / f / "study.toml" for f in folders]
