# imubio — the two commands: `make reproduce` and `make test` (and `make lab`, `make book`).
# Each builds .venv from environment.txt when it is missing or older than the file.

PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: reproduce test test-slow test-cpus lint test-browser lab book bench wheel clean-venv

$(STAMP): environment.txt pyproject.toml
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -r environment.txt
	@touch $(STAMP)

reproduce: $(STAMP)
	$(BIN)/python -m imubio reproduce
	$(BIN)/python -m imubio.report.headline

# Unit tests, doctests and nbval over every notebook (strict); the slow ones apart (below).
test: lint
	$(BIN)/python -m pytest -m "not slow"

# What `make test` leaves out (pytest -m slow): end-to-end runs, the twin regenerated, `imubio init`,
# the wheel in a fresh venv, OpenSim's reader and IK on the export. .ci/run runs it after `make test`.
test-slow: $(STAMP)
	$(BIN)/python -m pytest -m slow

# Another CPU (docs/testing.md): the regeneration, results and nbval tests again under OpenBLAS's
# Haswell kernels, then Zen's with numpy's AVX2/AVX-512 loops off; then `make reproduce` under
# each, after which `git status` must be clean (nothing committed changes on another CPU).
NO_SIMD    := X86_V3 X86_V4 AVX512_ICL AVX512_SPR
REGEN      := tests/test_twin.py -m "slow or not slow" -k "regenerat or matches_committed"
test-cpus: $(STAMP)
	OPENBLAS_CORETYPE=Haswell $(BIN)/python -m pytest -q $(REGEN)
	OPENBLAS_CORETYPE=Haswell $(BIN)/python -m pytest -q tests/test_results.py notebooks
	OPENBLAS_CORETYPE=Zen NPY_DISABLE_CPU_FEATURES="$(NO_SIMD)" $(BIN)/python -m pytest -q $(REGEN)
	OPENBLAS_CORETYPE=Zen NPY_DISABLE_CPU_FEATURES="$(NO_SIMD)" $(BIN)/python -m pytest -q tests/test_results.py notebooks
	OPENBLAS_CORETYPE=Haswell $(MAKE) --no-print-directory reproduce
	@test -z "$$(git status --porcelain)" || { git status --porcelain; \
		echo "make reproduce under Haswell's kernels changed the checkout (docs/testing.md)"; exit 1; }
	OPENBLAS_CORETYPE=Zen NPY_DISABLE_CPU_FEATURES="$(NO_SIMD)" $(MAKE) --no-print-directory reproduce
	@test -z "$$(git status --porcelain)" || { git status --porcelain; \
		echo "make reproduce under Zen's kernels without AVX2/AVX-512 changed the checkout (docs/testing.md)"; exit 1; }

# ruff over the library, tests, benchmarks and notebooks (rules in pyproject.toml); part of `make test`.
lint: $(STAMP)
	$(BIN)/ruff check .

# Headless Chromium: JupyterLab (each notebook, Run All, figures, errors) and the built book
# (every page, equations, figures, console; run `make book` first).
test-browser: $(STAMP)
	IMUBIO_BROWSER=1 $(BIN)/python -m pytest tests/browser -v -p no:cacheprovider

# The notebooks (stored outputs, not executed) and docs/ as a static site in build/book/, offline.
book: $(STAMP)
	rm -rf build/book build/.book
	$(BIN)/jupyter-book build . --config book/_config.yml --toc book/_toc.yml --path-output build/.book \
		--warningiserror --keep-going --quiet
	mv build/.book/_build/html build/book
	rm -rf build/.book
	@echo "book: build/book/index.html"

lab: $(STAMP)
	$(BIN)/jupyter lab notebooks/

# The wheel into dist/, built with the pinned setuptools of .venv (no download); `pip install
# dist/imubio-*.whl` then `imubio init DIR` outside the clone (docs/package.md).
wheel: $(STAMP)
	$(BIN)/python -m pip wheel --no-deps --no-build-isolation --disable-pip-version-check -q -w dist .

bench: $(STAMP)
	@for b in benchmarks/*.py; do echo "== $$b"; $(BIN)/python $$b || exit 1; done

clean-venv:
	rm -rf $(VENV)
