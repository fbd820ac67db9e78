"""Winter's residual analysis from the spectrum against the old computation by filtering.

Issue 31, decision 4: ``signals.residual_analysis`` may compute its residuals another way
(from the spectrum instead of one zero-phase filtering per cut-off) if the chosen cut-off
stays the same on at least 95 % of the trials of the twin, the shipped real recordings and
the motion benchmark's 22 windows, and within one grid step on the rest. Here every
analysis those chains run is captured (its input, rate and grid, as the chain passes them)
and the cut-off chosen against :func:`_reference_residual_analysis`, the old computation
written out with scipy (``sosfiltfilt`` per cut-off, per gap-free stretch).
"""

import importlib.util
from pathlib import Path

import numpy as np
import pytest
from scipy import signal

from imubio import signals
from imubio.chains import motion, pipeline
from imubio.study import load_study

ROOT = Path(__file__).resolve().parents[1]
TWIN = ("study.toml", "knee/study.toml", "knee/study_shank.toml")  # markers' residual analysis
REAL = ("real/broad/study_07.toml", "real/broad/study_24.toml",     # the motion chain's
        "real/gaitmap/study_left_foot.toml", "real/gaitmap/study_right_foot.toml")
STEP_HZ = 0.5           # the chains' grid step
SAME_HZ = 0.05 * STEP_HZ  # "the same cut-off": within a twentieth of a grid step


def _reference_residual_analysis(x, fs, grid, order=2):
    """The cut-off as ``residual_analysis`` chose it before the spectrum: rms(x − filtfilt)
    per cut-off (every gap-free stretch of each column longer than the edge padding
    filtered on its own, pooled), the noise line over the upper half of the grid, the
    first crossing of its intercept, linear interpolation."""
    x = np.asarray(x, float).reshape(len(x), -1)
    c = (np.sqrt(2.0) - 1.0) ** (1.0 / (2 * order))
    res = []
    for fc in grid:
        sos = signal.butter(order, fs / np.pi * np.arctan(np.tan(np.pi * fc / fs) / c), fs=fs, output="sos")
        squares, count = 0.0, 0
        for col in x.T:
            starts, stops = signals.true_runs(np.isfinite(col))
            for i, j in zip(starts, stops, strict=True):
                if j - i > 3 * (2 * len(sos) + 1):  # sosfiltfilt's default padding
                    squares += np.sum((col[i:j] - signal.sosfiltfilt(sos, col[i:j])) ** 2)
                    count += j - i
        res.append(np.sqrt(squares / count))
    res = np.array(res)
    band = grid >= np.median(grid)
    _, intercept = np.polyfit(grid[band], res[band], 1)
    i = np.flatnonzero(res <= intercept)[0]
    if i == 0:
        return float(grid[0])
    return float(grid[i - 1] + (res[i - 1] - intercept) * (grid[i] - grid[i - 1]) / (res[i - 1] - res[i]))


def _bench_windows(tmp_path):
    """The 22-window study ``benchmarks/bench_motion_chain.py`` times, written by its own code."""
    spec = importlib.util.spec_from_file_location("bench_motion_chain", ROOT / "benchmarks" / "bench_motion_chain.py")
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    return load_study(bench.write_study(tmp_path))


@pytest.fixture(scope="module")
def analyses(tmp_path_factory):
    """(where, x, fs, grid, chosen cut-off) of every residual analysis the chains run."""
    seen, where = [], [""]
    original = signals.residual_analysis

    def record(x, fs, cutoffs=None, **kw):
        out = original(x, fs, cutoffs, **kw)
        seen.append((where[0], np.array(x), fs, np.array(cutoffs), out[2]))
        return out

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(signals, "residual_analysis", record)
        for name in TWIN:  # the static chain: every sit-to-stand trial's cluster coordinates
            where[0] = f"twin {name}"
            pipeline.choose_marker_cutoff(load_study(ROOT / "data" / name))
        studies = [(f"real {n}", load_study(ROOT / "data" / n)) for n in REAL]
        studies.append(("benchmark window", _bench_windows(tmp_path_factory.mktemp("windows"))))
        for label, study in studies:  # the motion chain: each trial's optical quaternions
            for rec in study.sit_to_stand:
                where[0] = f"{label} {rec.name}"
                motion.choose_cutoff(study, motion.segment_orientation(study, rec))
    return seen


def test_every_trial_is_analysed(analyses):
    # 4 sit-to-stand trials in each twin study, one walk per gaitmap foot, 2 BROAD excerpts, 22 windows
    assert len(analyses) == 3 * 4 + 2 + 2 + 22
    assert all(np.allclose(np.diff(grid), STEP_HZ) for _, _, _, grid, _ in analyses)


def test_cutoff_from_the_spectrum_is_the_filtered_ones(analyses):
    moved = [(where, fc - _reference_residual_analysis(x, fs, grid)) for where, x, fs, grid, fc in analyses]
    other = [(w, d) for w, d in moved if abs(d) > SAME_HZ]
    assert len(other) <= 0.05 * len(moved), other
    assert max(abs(d) for _, d in moved) <= STEP_HZ, moved
