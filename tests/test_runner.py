"""``python -m imubio run STUDY --out DIR``: the folder it writes, all-or-nothing, one at a time."""

from __future__ import annotations

import hashlib
import subprocess
import sys
from pathlib import Path

import nbformat
import pandas as pd
import pytest

from imubio.errors import ImubioError, StudyError
from imubio.run import discovery, kernels, results, runner
from imubio.study import load_study
from tests._small_study import small_study

ROOT = Path(__file__).resolve().parents[1]


def _repo_state() -> dict[str, str]:
    files = sorted((ROOT / "notebooks").glob("*.ipynb")) + sorted((ROOT / "figures").rglob("*"))
    return {str(p.relative_to(ROOT)): hashlib.sha256(p.read_bytes()).hexdigest() for p in files if p.is_file()}


@pytest.fixture(scope="module")
def study(tmp_path_factory) -> Path:
    return small_study(tmp_path_factory.mktemp("lab"), foreign=True)


@pytest.fixture(scope="module")
def run_dir(study, tmp_path_factory):
    before = _repo_state()
    out = tmp_path_factory.mktemp("runs") / "run"
    runner.run_study(study, out, jobs=2, progress=False)
    return out, before


@pytest.mark.slow
def test_run_writes_every_part_and_leaves_repo_untouched(run_dir):
    out, before = run_dir
    names = [p.name for p in discovery.study_notebooks(load_study())]
    assert names and {"01_sensor_characterisation.ipynb", "04_sit_to_stand_comparison.ipynb"} <= set(names)
    for name in names:
        nb = nbformat.read(out / name, as_version=4)
        assert any(c.get("outputs") for c in nb.cells if c.cell_type == "code"), name
        assert (out / name).with_suffix(".html").stat().st_size > 10_000
    assert {"fig_char_recording.png", "fig3b_sts_fast_1.png"} <= {p.name for p in (out / "figures").iterdir()}
    assert not list((out / "figures").glob("*.pdf"))      # a user's run: PNG unless asked (--figure-formats)
    assert (out / "results.json").is_file() and (out / "trials.csv").is_file()
    assert not list(out.parent.glob(".run.partial-*"))
    assert _repo_state() == before, "imubio run changed notebooks/ or figures/ of the repository"


@pytest.mark.slow
def test_run_notebooks_read_the_given_study(run_dir, study):
    out, _ = run_dir
    nb = nbformat.read(out / "01_sensor_characterisation.ipynb", as_version=4)
    text = "".join(o.get("text", "") for c in nb.cells if c.cell_type == "code" for o in c.outputs)
    name = next(ln for ln in study.read_text().splitlines() if ln.startswith("name"))
    assert f"study: {name.split('=', 1)[1].strip().strip(chr(34))}" in text
    assert "ground truth: none" in text


@pytest.mark.slow
def test_run_rerun_gives_byte_identical_results(run_dir, study):
    out, before = run_dir
    first = (out / "results.json").read_bytes()
    runner.run_study(study, out, jobs=2, progress=False)  # replaces the earlier run
    assert (out / "results.json").read_bytes() == first
    assert str(study.parent) not in first.decode()  # no absolute paths
    assert _repo_state() == before


@pytest.mark.slow
def test_run_failing_study_leaves_no_folder_and_one_paragraph(study, tmp_path):
    bad = study.with_name("bad_label.toml")
    text = study.read_text()
    assert text.count('"LTHD"') == 1
    bad.write_text(text.replace('"LTHD"', '"LTH_D"'))
    out = tmp_path / "bad_run"
    proc = subprocess.run([sys.executable, "-m", "imubio", "run", str(bad), "--out", str(out), "--quiet"],
                          capture_output=True, text=True, cwd=ROOT, timeout=600)
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr and "\n\n" not in proc.stderr.strip(), proc.stderr
    assert "notebook 0" in proc.stderr and "code cell" in proc.stderr, proc.stderr
    assert "'LTH_D'" in proc.stderr, proc.stderr  # the cause, as the library words it
    assert not out.exists() and not list(tmp_path.glob(".bad_run*"))


def test_run_figure_formats_are_checked_before_anything_runs(tmp_path, capsys):
    from imubio.__main__ import main

    code = main(["run", str(ROOT / "data" / "study.toml"), "--out", str(tmp_path / "r"), "--figure-formats", "png,gif"])
    err = capsys.readouterr().err
    assert code == 2 and "figure format(s) gif: use png, pdf or svg" in err and "Traceback" not in err
    assert not (tmp_path / "r").exists()


def test_figures_write_the_formats_a_run_asks_for(tmp_path, monkeypatch):
    import matplotlib.pyplot as plt

    from imubio.report import figures

    fig, ax = plt.subplots()
    ax.plot([0, 1], [0, 1])
    monkeypatch.setenv(figures.FORMATS_ENV, "png")
    assert [p.name for p in figures.save(fig, "a", folder=tmp_path, close=False)] == ["a.png"]
    monkeypatch.setenv(figures.FORMATS_ENV, "png,svg")
    assert [p.name for p in figures.save(fig, "b", folder=tmp_path)] == ["b.png", "b.svg"]


def test_run_missing_study_stops_before_any_kernel(tmp_path):
    with pytest.raises(StudyError):
        runner.run_study(tmp_path / "nope.toml", tmp_path / "out", progress=False)
    assert not (tmp_path / "out").exists()


def test_run_refuses_a_concurrent_run(study, tmp_path):
    out = tmp_path / "busy"
    with runner.target_lock(out, "give another --out"):
        with pytest.raises(runner.RunError, match="another imubio run"):
            runner.run_study(study, out, progress=False, notebooks=False)
    assert not out.exists()


def test_run_refuses_a_folder_of_other_files(study, tmp_path):
    (tmp_path / "mine.txt").write_text("keep me")
    with pytest.raises(runner.RunError, match=r"imubio run did not write: .mine\.txt."):
        runner.run_study(study, tmp_path, progress=False, notebooks=False)
    assert (tmp_path / "mine.txt").read_text() == "keep me"


def test_run_refuses_an_earlier_run_whose_files_a_study_reads(study, tmp_path):
    # a run is swapped in whole: an earlier run's folder whose files a study now reads (its time
    # series, say) would take them with it; a folder of the user's own is refused as before
    from imubio.files.run_folders import check_target, write_manifest

    earlier = tmp_path / "earlier"
    (earlier / "timeseries").mkdir(parents=True)
    (earlier / "timeseries" / "trial_imu.csv").write_text("time_s\n0.0\n")
    write_manifest(earlier, "run")
    check_target(earlier, "run")  # the run's own folder, unchanged: may be replaced
    with pytest.raises(runner.RunError, match="the study's own files are there"):
        check_target(earlier, "run", [earlier / "timeseries" / "trial_imu.csv"])
    folder = Path(study).parent
    before = sorted(p.name for p in folder.iterdir())
    with pytest.raises(runner.RunError, match="did not write"):
        runner.run_study(study, folder, progress=False, notebooks=False)
    assert sorted(p.name for p in folder.iterdir()) == before


def test_notebook_kind_marker_then_parameters_cell():
    nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell("table_path = None")])
    nb.cells[0].metadata["tags"] = ["parameters"]
    assert discovery.notebook_kind(nb) == "cohort"
    nb.metadata["imubio"] = {"runs_on": "fixed"}
    assert discovery.notebook_kind(nb) == "fixed"
    nb.metadata["imubio"] = {"runs_on": "subjects"}
    with pytest.raises(ImubioError, match="runs_on"):
        discovery.notebook_kind(nb)
    kinds = {p.name: discovery.notebook_kind(nbformat.read(p, as_version=4)) for p in discovery.notebook_paths()}
    assert kinds["06_cohort.ipynb"] == "cohort" and kinds["07_outlook_imu_only.ipynb"] == "study"


def test_notebook_warnings_keep_category_and_message_only():
    nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell("x")])
    nb.cells[0].outputs = [nbformat.v4.new_output(
        "stream", name="stderr",
        text="/home/me/imubio/sensor.py:88: SaturationWarning: gyro z at its rail in 12 samples\n"
             "  warnings.warn(msg, SaturationWarning)\n")]
    assert kernels.notebook_warnings(nb) == ["SaturationWarning: gyro z at its rail in 12 samples"]


def test_run_on_a_study_aligned_from_motion_writes_its_results(tmp_path):
    # BROAD 24 (rigid body, no static sets), results only: the same bytes on a rerun, one
    # trials.csv row for the trial (its four stages stay in results.json).
    study = Path(__file__).resolve().parents[1] / "data" / "real" / "broad" / "study_24.toml"
    first = runner.run_study(study, tmp_path / "a", progress=False, notebooks=False)
    second = runner.run_study(study, tmp_path / "b", progress=False, notebooks=False)
    assert (first / "results.json").read_bytes() == (second / "results.json").read_bytes()
    doc = results.load(first / "results.json")
    assert doc["alignment"] == "motion" and not list(first.glob("*.ipynb"))
    assert not (first / "figures").exists()  # no empty folder where the notebooks' figures would be
    trial = doc["trials"]["24_disturbed_tapping_A"]
    assert 4.0e-3 < trial["lag_s"] < 4.4e-3  # BROAD's unstated lag (tests/test_real_recordings.py)
    assert list(trial["stages"]) == ["as shipped", "aligned", "bias removed", "low-pass"]
    table = pd.read_csv(first / "trials.csv")
    assert table["trial"].tolist() == ["24_disturbed_tapping_A"] and table["alignment"].tolist() == ["motion"]


@pytest.mark.slow
def test_run_on_a_study_aligned_from_motion_writes_its_report(tmp_path):
    # BROAD's shipped excerpt has no static poses: the run executes the report (08), not the
    # paper's notebooks, and its figures folder holds the featured trial's figure.
    study = Path(__file__).resolve().parents[1] / "data" / "real" / "broad" / "study_24.toml"
    out = runner.run_study(study, tmp_path / "run", jobs=1, progress=False)
    assert sorted(p.name for p in out.glob("*.ipynb")) == ["08_motion_report.ipynb"]
    assert (out / "08_motion_report.html").stat().st_size > 10_000
    assert [p.name for p in (out / "figures").glob("*.png")] == ["motion_24_disturbed_tapping_A_omega.png"]
    nb = nbformat.read(out / "08_motion_report.ipynb", as_version=4)
    shown = "".join(o.get("text", "") for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", []))
    assert "alignment: motion; 1 trial(s)" in shown


def test_study_notebooks_are_what_the_study_supports():
    import dataclasses

    data = Path(__file__).resolve().parents[1] / "data"
    stems = lambda study: [p.stem[:2] for p in discovery.study_notebooks(study)]  # noqa: E731
    assert stems(load_study()) == ["01", "02", "03", "04", "07"]
    motion = load_study(data / "real" / "broad" / "study_24.toml")
    assert stems(motion) == ["08"]
    assert stems(load_study(data / "real" / "imucal" / "study.toml")) == ["01"]
    empty = dataclasses.replace(motion, sit_to_stand=())
    fits_none = r"no notebook fits .*08_motion_report needs \[sit_to_stand\] with motion"
    with pytest.raises(runner.RunError, match=fits_none):
        discovery.study_notebooks(empty)


@pytest.mark.slow
def test_executed_notebook_is_byte_identical_across_runs(tmp_path):
    # One cell's printed text reaches the client as two stream messages (a flush and a pause
    # between the prints), as kernel output batching does at random; the injected
    # parameters cell gets a fresh random id from papermill on every run. Both are made
    # stable before the notebook is stored (issue 23.6).
    params = nbformat.v4.new_code_cell("study_path = None")
    params.metadata["tags"] = ["parameters"]
    nb = nbformat.v4.new_notebook(cells=[params, nbformat.v4.new_code_cell(
        "import sys, time\nprint('first line')\nsys.stdout.flush()\ntime.sleep(0.5)\n"
        "print('second line', study_path)")])
    texts = []
    for _ in range(2):
        done = kernels.execute(nb, "t.ipynb", tmp_path, parameters={"study_path": "s.toml"})
        outputs = done.cells[-1].outputs
        assert [o.output_type for o in outputs] == ["stream"], outputs
        assert outputs[0].text == "first line\nsecond line s.toml\n"
        injected = [c for c in done.cells if "injected-parameters" in c.metadata.get("tags", [])]
        assert len(injected) == 1 and injected[0].id == kernels.INJECTED_ID
        texts.append(nbformat.writes(done))
    assert texts[0] == texts[1]


def test_a_kernel_that_dies_is_a_run_error_not_a_hang(tmp_path):
    """A cell that kills its kernel (a crash in compiled code, os._exit) ends the run with one
    line, rather than leaving it waiting for a reply that never comes."""
    import threading

    nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell("print('before')"),
                                         nbformat.v4.new_code_cell("import os\nos._exit(3)"),
                                         nbformat.v4.new_code_cell("print('never')")])
    outcome = {}

    def run():
        try:
            kernels.execute(nb, "dies.ipynb", tmp_path, timeout_s=600)
        except Exception as err:  # noqa: BLE001 - what the run raised is the outcome
            outcome["error"] = err

    worker = threading.Thread(target=run, daemon=True)
    worker.start()
    worker.join(timeout=120)  # nbclient checks the kernel once a second; 120 s is only a guard
    assert not worker.is_alive(), "kernels.execute still waits on a dead kernel"
    assert isinstance(outcome.get("error"), runner.RunError), outcome
    assert "dies.ipynb: its kernel died" in str(outcome["error"])


def _text_outputs(nb) -> list:
    """Each code cell's execution count and text outputs (streams, plain-text results, errors)."""
    def text(out):
        if out.output_type == "stream":
            return out.name, out.text
        if out.output_type == "error":
            return "error", out.ename, out.evalue
        return out.output_type, out.get("data", {}).get("text/plain"), out.get("execution_count")
    return [(c.execution_count, [text(o) for o in c.outputs]) for c in nb.cells if c.cell_type == "code"]


def test_a_reused_kernel_runs_a_notebook_as_a_fresh_one_does(tmp_path):
    """A run's pool kernel executes notebooks in turn: the second sees none of what the first left
    (names, a warning already shown from the same place, filters, figures, rcParams, NumPy's
    print options, the environment, the working folder, the execution counter) and prints what
    it prints in a fresh kernel."""
    (tmp_path / "elsewhere").mkdir()
    first = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell(
        "import os, warnings\nimport numpy as np, matplotlib, matplotlib.pyplot as plt\n"
        "left = 1\nnp.mean([])\nwarnings.simplefilter('ignore')\nos.environ['IMUBIO_LEFT'] = 'yes'\n"
        "os.chdir('elsewhere')\nnp.set_printoptions(precision=2)\nmatplotlib.rcParams['lines.linewidth'] = 7\n"
        "plt.figure()\n2 + 2")])
    second = nbformat.v4.new_notebook(cells=[
        nbformat.v4.new_code_cell("import os, warnings\nimport numpy as np, matplotlib, matplotlib.pyplot as plt\n"
                                  "np.mean([])  # warns, as it did in the first notebook"),
        nbformat.v4.new_code_cell("here = os.path.basename(os.getcwd())\n"
                                  "print('left' in globals(), os.environ.get('IMUBIO_LEFT'), here)\n"
                                  "print(np.array([1 / 3]), matplotlib.rcParams['lines.linewidth'], plt.get_fignums())\n"  # noqa: E501
                                  "print(len(In), [k for k in globals() if k.startswith('_i') and k[2:].isdigit()])\n"
                                  "1 + 1")])
    kernel = kernels._PoolKernel(tmp_path, None, None)
    try:
        reused = [kernels.prepared(nb) for nb in (first, second)]
        for nb, name in zip(reused, ("first.ipynb", "second.ipynb"), strict=True):
            kernel.run(nb, name, tmp_path)
    finally:
        kernel.close()
    fresh = kernels.execute(second, "second.ipynb", tmp_path)
    again = _text_outputs(kernels._finished(reused[1]))
    assert again == _text_outputs(fresh)
    assert "Mean of empty slice" in again[0][1][0][1]  # the warning is shown in both
    assert again[1][1][0][1] == f"False None {tmp_path.name}\n[0.33333333] 1.5 []\n3 ['_i1', '_i2']\n"
    assert [count for count, _ in again] == [1, 2]  # no count left over from the first notebook


def test_a_pool_kernel_that_dies_names_the_notebook(tmp_path):
    """A pool kernel that dies in a notebook, or between two (killed from outside), ends the
    run with the notebook it was to run named, not a hang."""
    ok = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell("print('fine')")])
    dies = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell("import os\nos._exit(3)")])
    kernel = kernels._PoolKernel(tmp_path, None, None, timeout_s=600)
    try:
        kernel.run(kernels.prepared(ok), "ok.ipynb", tmp_path)
        with pytest.raises(runner.RunError, match="dies.ipynb: its kernel died"):
            kernel.run(kernels.prepared(dies), "dies.ipynb", tmp_path)
    finally:
        kernel.close()
    kernel = kernels._PoolKernel(tmp_path, None, None, timeout_s=600)
    try:
        kernel.run(kernels.prepared(ok), "ok.ipynb", tmp_path)
        kernel.km.provisioner.process.kill()
        with pytest.raises(runner.RunError, match="next.ipynb: its kernel died"):
            kernel.run(kernels.prepared(ok), "next.ipynb", tmp_path)
    finally:
        kernel.close()


@pytest.mark.slow
def test_suite_notebooks_in_a_reused_kernel_print_what_a_fresh_one_does(tmp_path):
    """Notebook 02 executed after 01 in one pool kernel, against 02 in a fresh kernel, on the
    twin's study: the same text outputs (every number printed, every table)."""
    paths = {p.name[:2]: p for p in discovery.notebook_paths()}
    env = {"IMUBIO_FIGURES": str(tmp_path)}
    kernel = kernels._PoolKernel(paths["02"].parent, env, None)
    try:
        reused = [kernels.prepared(nbformat.read(paths[k], as_version=4)) for k in ("01", "02")]
        for nb, k in zip(reused, ("01", "02"), strict=True):
            kernel.run(nb, paths[k].name, paths[k].parent)
    finally:
        kernel.close()
    fresh = kernels.execute(nbformat.read(paths["02"], as_version=4), paths["02"].name, paths["02"].parent, env=env)
    assert _text_outputs(kernels._finished(reused[1])) == _text_outputs(fresh)


def test_nbformat_does_not_load_the_iri_grammar_until_an_iri_is_checked():
    """The run's process imports nbformat without compiling rfc3987_syntax's grammars (1.2-1.7 s);
    an IRI format check, if one is made, answers as the real module does."""
    code = """
import sys
import imubio.run.runner, nbformat
assert sys.modules["rfc3987_syntax"].__doc__.startswith("stand-in"), "the grammars were loaded with nbformat"
from jsonschema import FormatChecker
texts = ["http://example.org/a b", "http://example.org/\u00e4", "ht tp://x", "urn:isbn:0451450523", ""]
answers = [FormatChecker().conforms(t, "iri") for t in texts]
import rfc3987_syntax
assert not rfc3987_syntax.__doc__ or not rfc3987_syntax.__doc__.startswith("stand-in")
assert answers == [rfc3987_syntax.is_valid_syntax("iri", t) for t in texts], answers
assert answers.count(True) not in (0, len(texts)), answers
"""
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert done.returncode == 0, done.stderr


def test_a_failed_cell_is_named_as_a_reader_knows_it():
    # by its first comment, else the heading above it, never by "import pandas as pd"
    err = type("CellError", (Exception,), {"ename": "ValueError", "evalue": "bad"})()
    fail = [nbformat.v4.new_output("error", ename="ValueError", evalue="bad", traceback=[])]
    cells = [nbformat.v4.new_markdown_cell("## Orientation from the calibrated IMU\n\ntext"),
             nbformat.v4.new_code_cell("import pandas as pd\nx = 1", outputs=fail)]
    msg = kernels._cell_failure(nbformat.v4.new_notebook(cells=cells), "07.ipynb", err)
    assert "failed in code cell 1 of 1 (under 'Orientation from the calibrated IMU')" in msg
    cells[1].source = "import pandas as pd\n# The COM's rise by strapdown\nx = 1"
    msg = kernels._cell_failure(nbformat.v4.new_notebook(cells=cells), "07.ipynb", err)
    assert "('The COM's rise by strapdown')" in msg


def test_goal_miss_says_what_to_do():
    """A missed goal stops ``imubio run`` with the way out: --record-goals, or no ground_truth."""
    nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell("validation.require(goals)", outputs=[
        nbformat.v4.new_output("error", ename="AssertionError", evalue="goals missed: delay_error_ms", traceback=[])])])
    err = type("CellError", (Exception,), {"ename": "AssertionError", "evalue": "goals missed: delay_error_ms"})()
    msg = kernels._cell_failure(nb, "04_x.ipynb", err)
    assert msg.startswith("notebook 04_x.ipynb failed in code cell 1 of 1 (`validation.require(goals)`)")
    assert "goals missed: delay_error_ms" in msg and "--record-goals" in msg and "ground_truth" in msg
    other = type("CellError", (Exception,), {"ename": "KeyError", "evalue": "'x'"})()
    assert "--record-goals" not in kernels._cell_failure(nb, "04_x.ipynb", other)


def test_record_goals_flag_runs_without_asserting(monkeypatch, tmp_path):
    """``imubio run --record-goals`` runs the study with the goals recorded, not asserted."""
    from imubio.__main__ import main

    seen = {}

    def fake_run_study(study, out, **kw):
        seen.update(kw)
        return Path(out)

    monkeypatch.setattr(runner, "run_study", fake_run_study)
    assert main(["run", "s.toml", "--out", str(tmp_path / "r"), "--quiet", "--record-goals"]) == 0
    assert seen["assert_goals"] is False
    assert main(["run", "s.toml", "--out", str(tmp_path / "r"), "--quiet"]) == 0
    assert seen["assert_goals"] is True


def test_run_prints_the_warnings_it_kept(monkeypatch, tmp_path, capsys):
    """A run that warns (a mirrored segment frame) says so on the terminal, not only in results.json."""
    import json

    from imubio.__main__ import main

    def fake_run_study(study, out, **kw):
        Path(out).mkdir()
        (Path(out) / "results.json").write_text(json.dumps({"warnings": ["the segment frame is mirrored"]}))
        return Path(out)

    monkeypatch.setattr(runner, "run_study", fake_run_study)
    assert main(["run", "s.toml", "--out", str(tmp_path / "r"), "--quiet"]) == 0
    err = capsys.readouterr().err
    assert "imubio run: warning: the segment frame is mirrored" in err and "1 warning(s), kept in" in err
    monkeypatch.setattr(runner, "run_study", lambda study, out, **kw: Path(out))  # no results.json: nothing said
    assert main(["run", "s.toml", "--out", str(tmp_path / "q"), "--quiet"]) == 0
    assert "warning" not in capsys.readouterr().err
