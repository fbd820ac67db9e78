"""The package as a user installs it: the wheel outside the clone, ``imubio init``, the version,
the licences, CITATION.cff, CHANGELOG.md, and a command line that ends quietly on a closed pipe.

The wheel test (``test_wheel_installed_outside_the_checkout_runs_a_twin_study``) builds the wheel
from a copy of the sources with the environment's pinned setuptools (no build isolation, so
nothing is downloaded), installs it with ``--no-deps`` into a fresh virtual environment whose
only link to this one is a ``.pth`` line naming this environment's site-packages (so the
dependencies are found without installing them again, and this checkout is not), and runs a
small twin study through the installed ``imubio`` from a folder outside the checkout.
"""

from __future__ import annotations

import ast
import importlib.metadata
import json
import os
import re
import shutil
import subprocess
import sys
import sysconfig
import tomllib
import zipfile
from pathlib import Path

import nbformat
import pytest
import yaml

import imubio
from imubio import suite, suite_init
from imubio.__main__ import main as cli_main
from imubio.run import runner
from imubio.study import load_study
from imubio.twin import TwinConfig

ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
#: A small twin the study notebooks accept (five poses; see tests/_small_study.py).
SMALL = dict(n_poses=5, turn_rest_s=2.0)


# ------------------------------------------------------------------------ version
def test_version_lives_in_one_place_and_the_cli_prints_it(capsys):
    project = PYPROJECT["project"]
    assert "version" not in project and "version" in project["dynamic"]
    assert PYPROJECT["tool"]["setuptools"]["dynamic"]["version"] == {"attr": "imubio.__version__"}
    from packaging.version import Version

    version = Version(imubio.__version__)  # PEP 440, or setuptools refuses it
    with pytest.raises(SystemExit) as done:
        cli_main(["--version"])
    assert done.value.code == 0
    assert capsys.readouterr().out.strip() == f"imubio {imubio.__version__}"
    proc = subprocess.run([sys.executable, "-m", "imubio", "--version"], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0 and proc.stdout.strip() == f"imubio {imubio.__version__}", proc.stderr
    # The changelog's newest entry is this version's release (0.2.0 for 0.2.0.dev0).
    headings = re.findall(r"^## (.+)$", (ROOT / "CHANGELOG.md").read_text(encoding="utf-8"), re.M)
    assert headings[0].split()[0] == version.base_version, headings[:2]
    assert "version" not in yaml.safe_load((ROOT / "CITATION.cff").read_text(encoding="utf-8"))


# ------------------------------------------------------------------------ SIGPIPE
def _inspect_into_closed_pipe(args: list[str]) -> subprocess.CompletedProcess:
    """Run the CLI with stdout a pipe whose reader is already gone: its first write fails."""
    read_end, write_end = os.pipe()
    os.close(read_end)
    try:
        return subprocess.run([sys.executable, "-m", "imubio", *args], stdout=write_end,
                              stderr=subprocess.PIPE, text=True, timeout=120, cwd=ROOT)
    finally:
        os.close(write_end)


def test_cli_ends_quietly_when_its_reader_goes_away():
    proc = _inspect_into_closed_pipe(["inspect", str(ROOT / "data" / "pose_1.c3d")])
    assert proc.returncode == 141, proc.stderr  # 128 + SIGPIPE, as the shell reports it
    assert proc.stderr == "", proc.stderr  # no traceback, no "Exception ignored ... BrokenPipeError"


def test_cli_inspect_piped_to_head_prints_the_first_line_only():
    full = subprocess.run([sys.executable, "-m", "imubio", "inspect", "data/pose_1.c3d"],
                          capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert full.returncode == 0, full.stderr
    proc = subprocess.run(f"{sys.executable} -m imubio inspect data/pose_1.c3d | head -1", shell=True,
                          capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert proc.returncode == 0 and proc.stdout == full.stdout.splitlines(keepends=True)[0]
    assert "Traceback" not in proc.stderr and "BrokenPipe" not in proc.stderr, proc.stderr


# ------------------------------------------------------------------------ licences, citation
def test_licence_mit_at_the_root_and_each_data_set_keeps_its_own():
    text = (ROOT / "LICENSE").read_text(encoding="utf-8")
    assert text.startswith("MIT License") and "Copyright (c) 2026 the imubio authors" in text
    assert "THE SOFTWARE IS PROVIDED \"AS IS\"" in text
    project = PYPROJECT["project"]
    assert isinstance(project["license"], str)  # an SPDX expression, not the deprecated table
    assert set(re.findall(r"[A-Za-z0-9.-]+", project["license"])) - {"AND"} == {"MIT", "CC-BY-4.0"}
    assert not any(c.startswith("License ::") for c in project.get("classifiers", []))
    matched = {p.relative_to(ROOT).as_posix() for pattern in project["license-files"] for p in ROOT.glob(pattern)}
    sets = sorted(p for p in (ROOT / "data" / "real").iterdir() if p.is_dir() and p.name != "__pycache__")
    assert sets, "no data sets in data/real"
    for folder in sets:  # every real data set carries its licence, and the wheel's metadata names it
        licences = sorted(folder.glob("LICENSE*"))
        assert licences, f"{folder.relative_to(ROOT)} has no LICENSE* file beside its data"
        assert {p.relative_to(ROOT).as_posix() for p in licences} <= matched
    build = PYPROJECT["build-system"]["requires"]
    assert build == ["setuptools>=77.0.3"]  # the first setuptools reading license = "SPDX" (PEP 639)
    from packaging.version import Version

    assert Version(importlib.metadata.version("setuptools")) >= Version("77.0.3")


#: CFF 1.2.0 (citation-file-format.github.io/1.2.0/schema): the keys this file may use and
#: their types. A key outside these lists is a typo or a key CFF does not know.
_CFF_TOP = {"cff-version": str, "message": str, "type": str, "title": str, "abstract": str, "authors": list,
            "license": (str, list), "keywords": list, "references": list, "doi": str, "version": (str, int, float),
            "date-released": str, "repository-code": str, "url": str, "preferred-citation": dict,
            "identifiers": list, "contact": list, "commit": str, "license-url": str, "repository": str,
            "repository-artifact": str}
_CFF_REFERENCE = {"type": str, "title": str, "authors": list, "journal": str, "volume": int, "issue": (str, int),
                  "year": int, "month": int, "start": int, "end": int, "doi": str, "license": (str, list),
                  "notes": str, "url": str, "publisher": dict, "repository-code": str, "abstract": str,
                  "keywords": list, "version": (str, int, float), "date-published": str, "identifiers": list}
_CFF_PERSON = {"family-names", "given-names", "name-particle", "name-suffix", "affiliation", "orcid", "email",
               "alias", "website", "address", "city", "country", "post-code", "region", "tel", "fax"}
_CFF_REFERENCE_TYPES = {"article", "book", "conference-paper", "data", "database", "generic", "manual",
                        "proceedings", "report", "software", "software-code", "thesis", "website"}
_DOI = re.compile(r"^10\.\d{4,9}(\.\d+)?/[A-Za-z0-9:/_;\-\.\(\)\[\]\\]+$")


def _check_cff_authors(authors, where):
    assert isinstance(authors, list) and authors, f"{where}: authors must be a non-empty list"
    for a in authors:
        assert isinstance(a, dict), f"{where}: author {a!r} is not a mapping"
        if "name" in a:  # an entity
            assert isinstance(a["name"], str) and a["name"], where
        else:
            assert set(a) <= _CFF_PERSON, f"{where}: unknown person keys {set(a) - _CFF_PERSON}"
            assert a.get("family-names") or a.get("given-names"), f"{where}: a person without a name"
        assert all(isinstance(v, str) and v for v in a.values()), f"{where}: {a}"


def _check_cff_keys(entry, allowed, where):
    unknown = set(entry) - set(allowed)
    assert not unknown, f"{where}: keys CFF 1.2.0 does not have here: {sorted(unknown)}"
    for key, value in entry.items():
        assert isinstance(value, allowed[key]) and not isinstance(value, bool), f"{where}.{key}: {value!r}"
    if "doi" in entry:
        assert _DOI.match(entry["doi"]), f"{where}.doi {entry['doi']!r} is not a bare DOI"
    if isinstance(entry.get("license"), str):
        assert re.fullmatch(r"[A-Za-z0-9.+-]+", entry["license"]), f"{where}.license: one SPDX identifier"


def test_citation_cff_is_valid_1_2_0_with_the_paper_and_every_shipped_data_set():
    text = (ROOT / "CITATION.cff").read_text(encoding="utf-8")
    cff = yaml.safe_load(text)
    for key in ("cff-version", "message", "title", "authors"):  # required by CFF 1.2.0
        assert key in cff, f"CITATION.cff lacks {key!r}"
    assert cff["cff-version"] == "1.2.0" and cff["type"] == "software"
    _check_cff_keys(cff, _CFF_TOP, "CITATION.cff")
    _check_cff_authors(cff["authors"], "CITATION.cff")
    assert cff["license"] == "MIT"
    refs = cff["references"]
    for i, ref in enumerate(refs):
        where = f"references[{i}] ({ref.get('title', '?')[:40]})"
        for key in ("type", "title", "authors"):  # required of a reference
            assert key in ref, f"{where} lacks {key!r}"
        assert ref["type"] in _CFF_REFERENCE_TYPES, where
        _check_cff_keys(ref, _CFF_REFERENCE, where)
        _check_cff_authors(ref["authors"], where)
    # The paper, with the title and the five authors of the copy in ../shared/paper.
    paper = next(r for r in refs if r["type"] == "article")
    assert paper["title"].lower() == "design of inertial motion sensor and its usage in biomechanical analysis"
    assert [a["family-names"] for a in paper["authors"]] == ["Kamnik", "Musić", "Burger", "Munih", "Bajd"]
    broad = next(r for r in refs if r.get("doi") == "10.3390/data6070072")
    assert (broad["journal"], broad["volume"], broad["issue"], broad["year"]) == ("Data", 6, "7", 2021)
    assert [a["family-names"] for a in broad["authors"]] == ["Laidig", "Caruso", "Cereatti", "Seel"]
    # Every data set shipped in data/real/ is cited (a new one needs its reference).
    for folder in sorted(p.name for p in (ROOT / "data" / "real").iterdir() if p.is_dir()):
        if folder != "__pycache__":
            assert any(f"data/real/{folder}/" in r.get("notes", "") for r in refs), f"data/real/{folder} not cited"


# ------------------------------------------------------------------------ what the wheel needs
def _imported_distributions() -> dict[str, str]:
    """Every third-party module the package imports (also inside functions) -> its distribution."""
    names = set()
    for path in (ROOT / "imubio").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                names |= {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names.add(node.module.split(".")[0])
    names -= set(sys.stdlib_module_names) | {"imubio"}
    dists = importlib.metadata.packages_distributions()
    missing = sorted(n for n in names if n not in dists)
    assert not missing, f"imported but not installed: {missing}"
    return {n: dists[n][0] for n in sorted(names)}


def _norm(name: str) -> str:
    return re.sub(r"[-_.]+", "-", re.split(r"[<>=!~;\[ ]", name, maxsplit=1)[0]).lower()


def _top_level_imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    names = set()
    for node in tree.body:
        if isinstance(node, ast.Import):
            names |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.split(".")[0])
    return names


def test_dependencies_cover_every_import_and_the_kernels():
    declared = {_norm(d) for d in PYPROJECT["project"]["dependencies"]}
    needed = {_norm(d) for d in _imported_distributions().values()}
    # an extra's package (opensim: the session export's model) may be imported, inside a function only
    extras = {_norm(d) for ds in PYPROJECT["project"].get("optional-dependencies", {}).values() for d in ds}
    optional = (needed - declared) & extras
    assert needed - declared - optional == set(), \
        f"imported by imubio but not in [project] dependencies: {needed - declared - optional}"
    at_top = set().union(*(_top_level_imports(p) for p in (ROOT / "imubio").rglob("*.py")))
    assert not {_norm(n) for n in at_top} & optional, "an optional package is imported at a module's top"
    # Not imported, but run: the notebook kernels (ipykernel) and the Dask workers (distributed).
    assert {"ipykernel", "distributed"} <= declared


def test_shipped_data_globs_match_pyproject_package_data():
    package_data = PYPROJECT["tool"]["setuptools"]["package-data"]
    assert package_data["imubio.notebooks"] == [suite.SHIPPED_NOTEBOOKS]
    # *.py files below data/ ship as modules of the mapped package, not as package data.
    assert package_data["imubio.data"] == [g for g in suite.SHIPPED_DATA if not g.endswith(".py")]
    files = suite.shipped_files(suite.Suite(ROOT, "checkout"))
    assert {f for f in files if f.startswith("notebooks/")} == \
        {p.relative_to(ROOT).as_posix() for p in (ROOT / "notebooks").glob("[0-9][0-9]_*.ipynb")}
    assert not [f for f in files if f.startswith("data/") and f.count("/") == 1], "the twin's own files ship"


# ------------------------------------------------------------------------ finding the suite
def test_find_suite_from_an_init_folder_its_notebooks_and_elsewhere(tmp_path):
    folder = tmp_path / "suite"
    (folder / "notebooks").mkdir(parents=True)
    (folder / suite.MARKER).write_text("{}\n")
    for where in (folder, folder / "notebooks"):
        found = suite.find(where)
        assert (found.root, found.kind, found.writable) == (folder.resolve(), "folder", True)
        assert found.default_study == folder.resolve() / "data" / "study.toml"
    elsewhere = suite.find(tmp_path)  # no marker up the tree: the clone this package is in
    assert (elsewhere.root, elsewhere.kind) == (ROOT, "checkout")
    assert suite.current().kind == "checkout" and runner.NOTEBOOKS == ROOT / "notebooks"


def test_reproduce_refuses_the_installed_copy_and_a_missing_twin(monkeypatch, tmp_path):
    installed = suite.Suite(suite.PACKAGE, "installed")
    monkeypatch.setattr(suite, "current", lambda: installed)
    monkeypatch.delenv("IMUBIO_STUDY", raising=False)
    with pytest.raises(runner.RunError, match=r"imubio init DIR"):
        runner.reproduce(progress=False)
    empty = suite.Suite(tmp_path, "folder")
    monkeypatch.setattr(suite, "current", lambda: empty)
    with pytest.raises(runner.RunError, match=re.escape(f"imubio generate --out {tmp_path / 'data'}")):
        runner.reproduce(progress=False)
    assert list(tmp_path.iterdir()) == []  # refused before anything was written


# ------------------------------------------------------------------------ init
@pytest.mark.slow
def test_init_writes_the_suite_and_refuses_a_folder_with_files(tmp_path):
    out = suite_init.init(tmp_path / "suite", config=TwinConfig.small(), progress=False)
    found = suite.find(out / "notebooks")
    assert (found.root, found.kind) == (out.resolve(), "folder")
    for rel in suite.shipped_files():  # byte for byte what ships
        assert (out / rel).read_bytes() == (ROOT / rel).read_bytes(), rel
    assert found.default_study.is_file() and (out / "data" / "twin_manifest.json").is_file()
    assert (out / "figures").is_dir() and not list((out / "figures").iterdir())
    assert json.loads((out / suite.MARKER).read_text())["imubio"] == imubio.__version__
    assert not list(tmp_path.glob(".suite.init-*"))
    # The twin can be regenerated in place: the shipped data sets are kept beside it.
    from imubio.study.session import load_session
    from imubio.twin import generate
    from imubio.twin.folder import other_datasets

    assert load_session(out / "data" / "knee" / "study_knee.toml").sensors == ("thigh", "shank")
    assert other_datasets(out / "data") == ["cohort", "knee", "real"]
    generate(out / "data", TwinConfig.small(seed=99), progress=False)
    assert (out / "data" / "real" / "README.md").read_bytes() == (ROOT / "data/real/README.md").read_bytes()
    # Nothing is overwritten: a folder with files, or a file, is refused and left as it was.
    before = sorted(p.relative_to(out).as_posix() for p in out.rglob("*"))
    for target in (out, out / suite.MARKER):
        with pytest.raises(suite.SuiteError, match="new or empty folder"):
            suite_init.init(target, progress=False)
    assert sorted(p.relative_to(out).as_posix() for p in out.rglob("*")) == before


# ------------------------------------------------------------------------ the wheel
def _copy_sources(dest: Path) -> Path:
    """What a source tree holds for the build (so the build cannot lean on anything else)."""
    ignore = shutil.ignore_patterns("__pycache__", "*.egg-info", ".ipynb_checkpoints", "build")
    dest.mkdir()
    for name in ("pyproject.toml", "setup.py", "README.md", "LICENSE"):
        shutil.copy2(ROOT / name, dest / name)
    for name in ("imubio", "notebooks", "data"):
        shutil.copytree(ROOT / name, dest / name, ignore=ignore)
    return dest


def _venv_with_shared_site(venv: Path) -> Path:
    """A fresh virtual environment that sees this one's packages through one .pth line."""
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True, timeout=120)
    python = venv / "bin" / "python"
    site = subprocess.run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                          capture_output=True, text=True, check=True, timeout=60).stdout.strip()
    # A plain path line: this environment's own .pth files (among them the editable install of
    # the checkout) are not run, so the checkout's imubio is not importable from the new one.
    (Path(site) / "shared-environment.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    return python


@pytest.mark.slow
def test_wheel_installed_outside_the_checkout_runs_a_twin_study(tmp_path):
    src = _copy_sources(tmp_path / "src")
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "--no-index",
                    "--disable-pip-version-check", "-q", "-w", str(tmp_path / "dist"), str(src)],
                   check=True, capture_output=True, timeout=300)
    (wheel,) = (tmp_path / "dist").glob("*.whl")
    assert wheel.name == f"imubio-{imubio.__version__}-py3-none-any.whl"
    with zipfile.ZipFile(wheel) as whl:
        names = set(whl.namelist())
        meta = whl.read(f"imubio-{imubio.__version__}.dist-info/METADATA").decode()
    shipped = {f"imubio/{rel}" for rel in suite.shipped_files(suite.Suite(ROOT, "checkout"))}
    assert shipped <= names, f"missing from the wheel: {sorted(shipped - names)[:5]}"
    assert not [n for n in names if n.startswith("imubio/data/") and n.count("/") == 2], "twin files in the wheel"
    for pkg in sorted({p.parent for p in (ROOT / "imubio").rglob("__init__.py")}):
        assert f"{pkg.relative_to(ROOT).as_posix()}/__init__.py" in names, f"{pkg.name} not in the wheel"
    assert "License-Expression: MIT AND CC-BY-4.0" in meta
    assert {f"imubio-{imubio.__version__}.dist-info/licenses/{p.relative_to(ROOT).as_posix()}"
            for p in [ROOT / "LICENSE", *ROOT.glob("data/real/*/LICENSE*")]} <= names

    python = _venv_with_shared_site(tmp_path / "venv")
    subprocess.run([str(python), "-m", "pip", "install", "--no-deps", "--no-index", "--ignore-installed",
                    "--disable-pip-version-check", "-q", str(wheel)], check=True, capture_output=True, timeout=300)
    bindir = python.parent
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "IMUBIO_STUDY", "IMUBIO_FIGURES")}
    env["PATH"] = f"{bindir}{os.pathsep}{env.get('PATH', '')}"  # as an activated environment
    user = tmp_path / "user"  # a folder of the user's, outside the checkout
    user.mkdir()

    def imubio_cmd(*args, timeout=120):
        return subprocess.run([str(bindir / "imubio"), *args], capture_output=True, text=True, env=env, cwd=user,
                              timeout=timeout)

    where = subprocess.run([str(python), "-c", "import imubio, imubio.suite as s; print(imubio.__file__); "
                            "print(s.current().kind)"], capture_output=True, text=True, env=env, cwd=user,
                           timeout=120, check=True).stdout.split()
    assert Path(where[0]).is_relative_to(tmp_path / "venv") and where[1] == "installed", where
    version = imubio_cmd("--version")
    assert version.returncode == 0 and version.stdout.strip() == f"imubio {imubio.__version__}"
    refused = imubio_cmd("reproduce")  # the installed copy is not the user's to rewrite
    assert refused.returncode == 2 and "imubio init DIR" in refused.stderr and "Traceback" not in refused.stderr
    (user / "notes.txt").write_text("mine\n")
    refused = imubio_cmd("init", ".")
    assert refused.returncode == 2 and "never overwrites" in refused.stderr
    assert [p.name for p in user.iterdir()] == ["notes.txt"]

    # A small twin study, written by the installed package and, like a lab's own study, without
    # the twin's ground truth (tests/_small_study.py), run by the installed command.
    script = ("from pathlib import Path\n"
              "from imubio.twin import TwinConfig, generate\n"
              f"generate('lab', TwinConfig.small(**{SMALL!r}), progress=False)\n"
              "text = Path('lab/study.toml').read_text()\n"
              "Path('lab/lab_study.toml').write_text(''.join(ln for ln in text.splitlines(keepends=True)\n"
              "                                              if not ln.startswith('ground_truth')))\n")
    subprocess.run([str(python), "-c", script], env=env, cwd=user, check=True, timeout=300)
    run = imubio_cmd("run", "lab/lab_study.toml", "--out", "run", "--no-html", "--quiet", "--jobs", "2",
                     timeout=900)
    assert run.returncode == 0, run.stderr[-2000:]
    study_notebooks = runner.study_notebooks(load_study(user / "lab" / "lab_study.toml"))
    assert sorted(p.name for p in (user / "run").glob("*.ipynb")) == [p.name for p in study_notebooks]
    nb = nbformat.read(user / "run" / "07_outlook_imu_only.ipynb", as_version=4)  # runs on the lab study
    assert not [o for c in nb.cells for o in c.get("outputs", []) if o.get("output_type") == "error"]
    results = json.loads((user / "run" / "results.json").read_text())
    shown = {p.name for p in (user / "run" / "figures").iterdir()}
    assert results["trials"] and "fig3b_sts_fast_1.png" in shown
    assert "outlook_broad_07.png" not in shown       # 07's BROAD part is the suite's own run's
    head = subprocess.run(f"{bindir / 'imubio'} inspect lab/pose_1.c3d | head -1", shell=True, capture_output=True,
                          text=True, env=env, cwd=user, timeout=120)
    assert head.stdout.startswith("File:") and head.stderr == "", head.stderr
