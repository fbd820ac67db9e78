"""``imubio export``'s folder, written as a run's is: an edited file refused by name, Ctrl-C
leaving the earlier export whole, two exports at once refused. (OpenSim reading the export and
running IK on it: tests/test_opensim.py, slow.)"""

from __future__ import annotations

import warnings
from pathlib import Path

import pytest

from imubio.chains import pipeline
from imubio.exports import opensim_export
from imubio.exports.opensim_export import MANIFEST, export_opensim
from imubio.files.run_folders import RUN_MANIFEST, RunError, target_lock
from imubio.study import load_study

DATA = Path(__file__).resolve().parents[1] / "data"


@pytest.fixture(scope="module")
def chain():
    study = load_study(DATA / "study.toml")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return study, pipeline.run(study)


def _tree(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def test_export_writes_its_files_and_their_hashes(chain, tmp_path):
    study, result = chain
    written = export_opensim(study, tmp_path / "exp", result=result)
    names = sorted(p.name for p in (tmp_path / "exp").iterdir())
    assert names == sorted(p.name for p in written)
    assert MANIFEST in names and RUN_MANIFEST in names
    assert str(study.path.parent) not in (tmp_path / "exp" / "sts_natural_1_orientations.sto").read_text()
    # the same export again replaces it: nothing of the user's is there
    export_opensim(study, tmp_path / "exp", result=result)


def test_export_refuses_to_replace_an_edited_file(chain, tmp_path):
    study, result = chain
    out = tmp_path / "exp"
    export_opensim(study, out, result=result)
    trc = out / "sts_natural_1.trc"
    trc.write_text(trc.read_text().replace("imubio export", "fixed in Mokka"))
    edited = trc.read_bytes()
    with pytest.raises(RunError, match="'sts_natural_1.trc', which was changed after imubio export wrote it"):
        export_opensim(study, out, result=result)
    assert trc.read_bytes() == edited


def test_export_interrupted_leaves_the_earlier_export_whole(chain, tmp_path, monkeypatch):
    study, result = chain
    out = tmp_path / "exp"
    export_opensim(study, out, result=result)
    before = _tree(out)
    calls = []

    def interrupted(*args, **kwargs):       # Ctrl-C after two files of the new export
        calls.append(1)
        if len(calls) > 2:
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    real = opensim_export.write_orientations_sto
    monkeypatch.setattr(opensim_export, "write_orientations_sto", interrupted)
    with pytest.raises(KeyboardInterrupt):
        export_opensim(study, out, result=result)
    assert _tree(out) == before
    assert not list(tmp_path.glob(".exp.partial-*"))       # the work folder is gone too
    # into a new folder: nothing is left, and the rerun is not refused
    calls.clear()
    with pytest.raises(KeyboardInterrupt):
        export_opensim(study, tmp_path / "new", result=result)
    assert not (tmp_path / "new").exists()
    monkeypatch.setattr(opensim_export, "write_orientations_sto", real)
    export_opensim(study, tmp_path / "new", result=result)


def test_two_exports_into_one_folder_at_once_are_refused(chain, tmp_path):
    study, result = chain
    out = tmp_path / "exp"
    with target_lock(out, "wait"):
        with pytest.raises(RunError, match="is writing"):
            export_opensim(study, out, result=result)
    assert not out.exists()
