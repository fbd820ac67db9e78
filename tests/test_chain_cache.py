"""The chain once per run (imubio.chains.chain_cache): a stored result is used only for its own study,
recordings and library; anything else is computed afresh."""

import dataclasses
import json
from pathlib import Path

import pytest

from imubio.chains import chain_cache
from imubio.run import results
from imubio.run.runner import run_study
from imubio.study import load_study
from tests._small_study import small_study


@pytest.fixture(scope="module")
def lab(tmp_path_factory):
    return small_study(tmp_path_factory.mktemp("cache_lab"), imu_source="csv")


def _edit_one_gyro_sample(study_path, volts=0.05):
    """Add ``volts`` to one gyro sample in the middle of the first trial's IMU CSV."""
    rec = load_study(study_path).sit_to_stand[0]
    lines = rec.csv.read_text(encoding="utf-8").splitlines(keepends=True)
    header = lines[0].rstrip("\n").split(",")
    col = header.index(load_study(study_path).imu.gyro_channels[0])
    row = len(lines) // 2
    cells = lines[row].rstrip("\n").split(",")
    cells[col] = repr(float(cells[col]) + volts)
    lines[row] = ",".join(cells) + "\n"
    rec.csv.write_text("".join(lines), encoding="utf-8")
    return rec.name


def _doc(result):
    return json.loads(results.dumps(results.study_results(result)))


def test_chain_cache_hit_is_the_computed_result(lab, tmp_path):
    study = load_study(lab)
    computed = chain_cache.compute(study, tmp_path / "chain.pickle")
    loaded = chain_cache.load(load_study(lab), tmp_path / "chain.pickle")
    assert loaded is not None and _doc(loaded) == _doc(computed)


def test_chain_cache_refuses_another_study_and_library(lab, tmp_path, monkeypatch):
    path = tmp_path / "chain.pickle"
    chain_cache.compute(load_study(lab), path)
    other = small_study(tmp_path / "other", seed=5151, imu_source="csv")
    assert chain_cache.load(load_study(other), path) is None
    monkeypatch.setattr(chain_cache, "_library_digest", lambda: b"another library")
    assert chain_cache.load(load_study(lab), path) is None
    # no cache named at all: nothing to use
    monkeypatch.delenv(chain_cache.ENV, raising=False)
    assert chain_cache.load(load_study(lab)) is None


def test_chain_cache_refuses_an_edited_recording(tmp_path):
    lab = small_study(tmp_path / "lab", imu_source="csv")
    path = tmp_path / "chain.pickle"
    before = chain_cache.compute(load_study(lab), path)
    trial = _edit_one_gyro_sample(lab)
    assert chain_cache.load(load_study(lab), path) is None
    after = chain_cache.chain_result(load_study(lab))
    # one gyro sample 0.05 V off (about 4 °/s at the ADXRS150's 12.5 mV/°/s) changes that trial
    a, b = _doc(before)["trials"][trial], _doc(after)["trials"][trial]
    assert a["omega_B_rmse_deg_s"] != b["omega_B_rmse_deg_s"]


@pytest.mark.slow
def test_run_twice_after_editing_a_sample_gives_new_numbers(tmp_path):
    lab = small_study(tmp_path / "lab", imu_source="csv")
    out = tmp_path / "run"
    first = json.loads((run_study(lab, out, progress=False, html=False) / "results.json").read_text())
    assert not (out / ".chain.pickle").exists()  # the run's own cache never lands in the results
    trial = _edit_one_gyro_sample(lab)
    second = json.loads((run_study(lab, out, progress=False, html=False) / "results.json").read_text())
    assert first["trials"][trial]["omega_B_rmse_deg_s"] != second["trials"][trial]["omega_B_rmse_deg_s"]


def _files_by_kind(study):
    """One file of each kind the study names, as a lab's study file lists them."""
    trial = study.sit_to_stand[0]
    return {"study file": Path(study.path), "characterisation": study.characterisation[0].csv,
            "static pose": study.poses[0].c3d, "trial's IMU": trial.csv, "trial's markers": trial.c3d}


def test_chain_cache_key_covers_every_kind_of_input(tmp_path):
    # each kind of file the chain reads, edited once (one byte appended), gives another key,
    # so a run's stored chain is never served for it; the same edit undone gives the old key back
    lab = small_study(tmp_path / "lab", imu_source="csv")
    study = load_study(lab)
    before = chain_cache.study_key(study)
    for kind, path in _files_by_kind(study).items():
        assert path is not None and path.is_file(), kind
        original = path.read_bytes()
        path.write_bytes(original + b"\n")
        assert chain_cache.study_key(load_study(lab)) != before, kind
        path.write_bytes(original)
    assert chain_cache.study_key(load_study(lab)) == before
    # a key of the study in memory (another cut-off, say) differs too
    edited = dataclasses.replace(study, max_gap_s=study.max_gap_s * 2)
    assert chain_cache.study_key(edited) != before
