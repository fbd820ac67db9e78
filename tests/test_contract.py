"""One result interface for both chains (imubio.contract), and no import circle in imubio/.

One study of each kind — the twin's (static poses) and BROAD's trial 24 excerpt (aligned
from motion) — goes through the same calls: the chain's result, ``results.json``, the
per-trial table, the runner (results only) and the cohort table with notebook 06's figures.
"""

import ast
import json
from pathlib import Path

import numpy as np
import pytest

from imubio import rotations
from imubio.contract import ALIGNMENTS, METRIC_COLUMNS, TRIAL_KEYS, ChainResult, Comparison, ImuTrial, SegmentTrial
from imubio.run import cohort, results, timeseries
from imubio.run.runner import run_study
from imubio.study import load_study

ROOT = Path(__file__).resolve().parents[1]
STUDIES = {"static_poses": ROOT / "data" / "study.toml",
           "motion": ROOT / "data" / "real" / "broad" / "study_24.toml"}


@pytest.fixture(scope="module")
def chain_results():
    return {kind: results.run_pipeline(load_study(path)) for kind, path in STUDIES.items()}


@pytest.fixture(scope="module")
def docs(chain_results):
    return {kind: json.loads(results.dumps(results.study_results(r))) for kind, r in chain_results.items()}


@pytest.mark.parametrize("kind", list(STUDIES))
def test_contract_both_chains_answer_the_same_calls(chain_results, kind):
    result = chain_results[kind]
    assert isinstance(result, ChainResult) and result.alignment == kind and kind in ALIGNMENTS
    names = [r.name for r in result.study.sit_to_stand]
    assert result.trial_names == names
    table = result.metrics()
    assert tuple(table.columns) == METRIC_COLUMNS
    assert set(table["trial"]) == set(names) and result.headline_stage in set(table["stage"])
    figures = result.trial_figures()
    assert list(figures) == names
    for name in names:
        assert set(TRIAL_KEYS) <= set(figures[name]), set(TRIAL_KEYS) - set(figures[name])
        # the headline RMSE pools the three axes of the headline stage: with the same samples
        # on every axis it is the root mean square of the per-axis RMSEs
        rows = table[(table["trial"] == name) & (table["stage"] == result.headline_stage)
                     & (table["quantity"] == "omega_B") & table["axis"].isin(list("xyz"))]
        assert figures[name]["omega_B_rmse_deg_s"] == pytest.approx(np.sqrt(np.mean(rows["rmse"] ** 2)),
                                                                    rel=1e-9)
        assert figures[name]["samples_compared"] == rows["n"].iloc[0]
    assert set(result.featured_trials()) <= set(names)
    time_mk, rate_mk, R_G_B = result.segment_pose(names[0])
    time_imu, rate_imu, omega_S, f_S = result.imu_in_si(names[0])
    assert R_G_B.shape == (len(time_mk), 3, 3) and omega_S.shape == f_S.shape == (len(time_imu), 3)
    assert rate_mk == pytest.approx(1 / np.median(np.diff(time_mk)), rel=1e-6)
    assert rate_imu == pytest.approx(1 / np.median(np.diff(time_imu)), rel=1e-6)
    R = result.R_B_S_of(names[0])
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-9)
    # the IMU put on the optical clock overlaps the optical recording
    assert max(time_mk[0], time_imu[0]) < min(time_mk[-1], time_imu[-1])
    assert all(isinstance(w, str) for w in result.warnings)


# the fields each chain has no value for (None), as contract.ImuTrial and SegmentTrial say
ONLY_STATIC = {"imu": ("omega_B", "f_sensor_B", "excluded"), "segments": ("com_G", "f_com_B", "gaps")}


@pytest.mark.parametrize("kind", list(STUDIES))
def test_contract_one_vocabulary_for_both_chains(chain_results, kind):
    # the same types per trial whichever chain ran, read through the same fields
    result = chain_results[kind]
    names = result.trial_names
    assert list(result.imu) == list(result.segments) == list(result.cutoff_hz) == names
    for name in names:
        imu, seg, cmp = result.imu[name], result.segments[name], result.comparisons[name]
        assert type(imu) is ImuTrial and type(seg) is SegmentTrial and isinstance(cmp, Comparison)
        assert type(result.cutoff_hz[name]) is float and 0 < result.cutoff_hz[name] < seg.fs / 2
        assert seg.cutoff_hz is None or seg.cutoff_hz == result.cutoff_hz[name]
        # the contract's per-trial calls are these fields, nothing recomputed
        time, fs, omega_S, f_S = result.imu_in_si(name)
        assert omega_S is imu.omega_S and f_S is imu.f_S and fs == imu.fs
        np.testing.assert_array_equal(time, imu.time - result.lag_s_of(name))
        assert result.segment_pose(name)[2] is seg.R_G_B
        assert result.lag_s_of(name) == result.trial_figures()[name]["delay_gyro_s"]
        # R_G_B and q_G_B are one orientation (1e-9: rounding of the conversion only)
        ok = np.isfinite(seg.q_G_B).all(axis=1)
        np.testing.assert_allclose(rotations.matrix_from_quat(seg.q_G_B[ok]), seg.R_G_B[ok], atol=1e-9)
        series, used = cmp.compared_series()
        assert used.dtype == bool and used.shape == cmp.time.shape and used.any()
        assert all(v.shape == (len(cmp.time), 3) and unit in ("rad/s", "m/s^2") for v, unit in series.values())
        rows = cmp.metric_rows()
        assert tuple(rows.columns) == METRIC_COLUMNS and set(rows["trial"]) == {name}
        for field, attrs in ONLY_STATIC.items():
            for attr in attrs:
                value = getattr(getattr(result, field)[name], attr)
                assert (value is None) == (kind == "motion"), (field, attr)
        # a caller's one code path: the compared samples' table of either chain
        table = timeseries.compared_table(result, name)
        assert len(table) == len(cmp.time) and table["used"].sum() == used.sum()


# modules that take either chain's result; none asks which chain ran or what a result has
CALLERS = ["imubio/exports/opensim_export.py", "imubio/chains/joint_imu.py", "imubio/run/timeseries.py",
           "imubio/run/results.py", "imubio/run/cohort.py", "imubio/chains/checks.py"]
CHAIN_TYPES = {"StudyResult", "MotionStudyResult", "TrialComparison", "MotionComparison"}
# the names these modules give a chain's result or a trial of it (a getattr with a default on one probes it)
CHAIN_VALUES = {"result", "proximal", "distal", "chain", "trial", "mk", "ik", "imu", "seg", "segment", "c", "cmp"}


def _probes(tree: ast.AST) -> list[str]:
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name):
            first = node.args[0].id if node.args and isinstance(node.args[0], ast.Name) else ""
            if node.func.id == "hasattr" or (node.func.id == "getattr" and len(node.args) == 3
                                             and first in CHAIN_VALUES):
                found.append(f"{node.func.id}() at line {node.lineno}")
            if node.func.id == "isinstance" and CHAIN_TYPES & {n.id for n in ast.walk(node) if isinstance(n, ast.Name)}:
                found.append(f"isinstance on a chain's type at line {node.lineno}")
        if isinstance(node, ast.Compare) and any(isinstance(n, ast.Attribute) and n.attr == "alignment"
                                                 for n in ast.walk(node)):
            found.append(f"a comparison of .alignment at line {node.lineno}")
    return found


def test_callers_of_either_chain_never_probe_it():
    probes = {path: _probes(ast.parse((ROOT / path).read_text(encoding="utf-8"))) for path in CALLERS}
    assert not any(probes.values()), {p: v for p, v in probes.items() if v}
    # the scan finds what it looks for
    assert len(_probes(ast.parse("hasattr(r, 'x')\ngetattr(trial, 'y', None)\nr.alignment == 'motion'\n"
                                 "isinstance(r, StudyResult)"))) == 4


@pytest.mark.parametrize("kind", list(STUDIES))
def test_contract_results_json_states_format_and_kind(docs, kind):
    doc = docs[kind]
    assert doc["format"] == results.FORMAT and doc["format_version"] == results.FORMAT_VERSION
    assert doc["alignment"] == kind
    table = results.trials_table(doc)
    assert len(table) == len(doc["trials"])  # one row a trial, whichever chain
    assert list(table.columns[:3 + len(TRIAL_KEYS)]) == ["study", "alignment", "trial", *TRIAL_KEYS]


def test_contract_static_results_keep_the_documented_keys(docs):
    # the keys README documented for a one-sensor study before format_version 2 stay
    doc = docs["static_poses"]
    for key in ("study", "study_file", "frames", "imu_units", "sensor", "R_B_S", "R_B_S_predicted_error_deg",
                "lab_up_G", "lab_vertical", "delay_gyro_s", "delay_accel_s", "lever_arm_B_m",
                "lever_arm_source", "marker_cutoff_hz", "trials", "pooled", "warnings", "truth_errors", "goals"):
        assert key in doc, key
    trial = next(iter(doc["trials"].values()))
    for key in ("omega_B_rmse_deg_s", "omega_B_r", "f_com_B_rmse_m_s2", "f_com_B_r", "samples_compared",
                "saturated_samples", "excluded_samples", "omega_B_rmse_xyz_deg_s", "f_com_B_rmse_xyz_m_s2",
                "omega_B_peak_imu_deg_s", "omega_B_peak_markers_deg_s", "duration_s"):
        assert key in trial, key


def test_contract_motion_saturation_unknown_without_rails(docs):
    # BROAD logs SI and its study names no rails: the count is unknown, not a made-up zero
    assert all(t["saturated_samples"] is None for t in docs["motion"]["trials"].values())


def test_contract_cohort_of_both_kinds(docs):
    table = cohort.cohort_table({"twin": docs["static_poses"], "broad": docs["motion"]})
    n_static, n_motion = len(docs["static_poses"]["trials"]), len(docs["motion"]["trials"])
    assert len(table) == n_static + n_motion  # a motion trial's four stages are one trial
    assert (table.groupby("subject", sort=False).size() == [n_static, n_motion]).all()
    unclipped = sum(t["saturated_samples"] in (0, None) for d in docs.values() for t in d["trials"].values())
    assert cohort.bland_altman_peaks(table)["trials"] == unclipped
    subjects = cohort.per_subject(table)
    assert list(subjects.index) == ["twin", "broad"] and np.isnan(subjects.loc["broad", "f_com_B_rmse_m_s2"])
    cohort.outliers(table)  # runs on a mixed table (no COM force for the motion subject)


@pytest.mark.parametrize("kind", list(STUDIES))
def test_contract_runner_writes_the_same_document(tmp_path, docs, kind):
    out = run_study(STUDIES[kind], tmp_path / "run", progress=False, notebooks=False)
    written = json.loads((out / "results.json").read_text(encoding="utf-8"))
    assert written == docs[kind]
    assert (out / "trials.csv").read_text(encoding="utf-8").count("\n") == len(docs[kind]["trials"]) + 1


def _imports(path: Path, modules: set[str]) -> set[str]:
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        names = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [f"{node.module}.{a.name}" for a in node.names]
        for name in names:  # the module itself, or the package it names a function of
            while name and name not in modules:
                name = name.rpartition(".")[0]
            found.add(name)
    return found - {""}


def test_no_import_circle_in_imubio():
    # every import counts, at the top of a module or inside a function
    package = ROOT / "imubio"
    paths = {}
    for path in package.rglob("*.py"):
        parts = path.relative_to(ROOT).with_suffix("").parts
        paths[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    # a package importing its own submodules (its re-exports) is not a circle
    graph = {m: {n for n in _imports(p, set(paths)) if n != m and not n.startswith(m + ".")}
             for m, p in paths.items()}

    def reaches(start, goal, seen):
        for nxt in graph[start]:
            if nxt == goal or (nxt not in seen and (seen.add(nxt) or reaches(nxt, goal, seen))):
                return True
        return False

    circles = [m for m in graph if reaches(m, m, set())]
    assert not circles, f"modules that import themselves back: {circles}"


# imubio's layers, bottom up (the picture in docs/library.md): a module imports from its own
# layer or the ones below, never above. Folders are layers; the flat modules are the base and
# the math, and the command line sits on top.
LAYERS = ["base", "math", "files", "study", "chains", "report", "run", "exports", "twin", "cli"]
# "" is imubio/__init__.py: the version, and the notebooks' modules imported on first use
FLAT = {"base": {"errors", "units", "contract", "suite", "_rows", ""}, "cli": {"__main__", "suite_init"}}


def _layer(module: str) -> str:
    parts = module.split(".")[1:] or [""]
    if parts[0] in LAYERS:
        return parts[0]
    for layer, names in FLAT.items():
        if parts[0] in names:
            return layer
    return "math"


def test_layers_import_only_downwards():
    package = ROOT / "imubio"
    paths = {}
    for path in package.rglob("*.py"):
        parts = path.relative_to(ROOT).with_suffix("").parts
        paths[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    assert {_layer(m) for m in paths} == set(LAYERS), "a layer without modules, or a new one"
    upwards = sorted(f"{m} ({_layer(m)}) imports {n} ({_layer(n)})"
                     for m, p in paths.items() for n in _imports(p, set(paths))
                     if LAYERS.index(_layer(n)) > LAYERS.index(_layer(m)))
    assert not upwards, "imports that climb a layer:\n" + "\n".join(upwards)


def test_gravity_has_one_home():
    # 9.80665 (the unit g) and 9.81 (a lab's default gravity) as numbers in code live in
    # imubio/units.py only; docstrings and doctests may quote them (they are strings to ast)
    homes = []
    for path in (ROOT / "imubio").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Constant) and isinstance(node.value, float) \
                    and node.value in (9.80665, 9.81, 9.80665e3):
                homes.append(f"{path.relative_to(ROOT)}:{node.lineno}")
    assert all(h.startswith("imubio/units.py:") for h in homes), homes
    assert len(homes) == 2, homes


def test_both_chains_answer_up_and_rail_flags(chain_results):
    # the exports and the knee ask these of either chain, never probing which it is
    static, moving = chain_results["static_poses"], chain_results["motion"]
    assert np.allclose(static.up_G, static.segment_cal.up_G)
    assert 0.0 < np.degrees(np.arccos(static.up_G[2])) < 1.0  # the twin's lab tilted by 0.2°
    assert np.array_equal(moving.up_G, moving.study.lab_up)
    for result in (static, moving):
        for name in result.trial_names:
            flags = result.rail_flags(name)
            t, _, omega_S, _ = result.imu_in_si(name)
            assert flags is None or (flags.dtype == bool and flags.shape == t.shape == omega_S[:, 0].shape)
    fast = [n for n in static.trial_names if "fast" in n]
    assert fast and static.rail_flags(fast[0]).any()  # the twin's fast rise clips the gyro


@pytest.mark.parametrize("kind", list(STUDIES))
def test_tables_are_computed_once_and_callers_get_their_own_copy(chain_results, kind):
    import dataclasses
    import pickle

    result = chain_results[kind]
    metrics, figures = result.metrics(), result.trial_figures()
    metrics.loc[:, "rmse"] = -1.0                      # a caller's edits stay with the caller
    next(iter(figures.values()))["omega_B_rmse_deg_s"] = -1.0
    assert (result.metrics()["rmse"] >= 0).all()
    assert all(f["omega_B_rmse_deg_s"] >= 0 for f in result.trial_figures().values())
    # the tables travel with a pickled result (the run's shared chain) and equal the originals
    again = pickle.loads(pickle.dumps(result))
    assert "metrics" in again.__dict__["_memo_values"]
    assert again.metrics().equals(result.metrics()) and again.featured_trials() == result.featured_trials()
    # a result made from this one by dataclasses.replace is another result: nothing carried over
    other = dataclasses.replace(result, comparisons=dict(list(result.comparisons.items())[:1]))
    assert set(other.metrics()["trial"]) == {result.trial_names[0]}


def test_modules_hold_one_job_each():
    # issue 30: no module over about 500 lines, split by job; 550 leaves room for a docstring's
    # growth, not for a second job (docs/library.md names each module's one)
    long = {str(p.relative_to(ROOT)): n for p in (ROOT / "imubio").rglob("*.py")
            if (n := len(p.read_text(encoding="utf-8").splitlines())) > 550}
    assert not long, f"modules over 550 lines (split by job): {long}"
