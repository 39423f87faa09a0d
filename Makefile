# sdt-pipeline: `make demo` and `make test` are all a new user needs; both set up first.
SHELL := /bin/bash
VENV ?= .venv
PY := $(VENV)/bin/python
# Extras installed into the venv; `make setup EXTRAS=dev` skips the DOLFINx wheel
# (for a conda-installed DOLFINx, see README).
EXTRAS ?= fem,dev
comma := ,
STAMP := $(VENV)/.installed-$(subst $(comma),-,$(EXTRAS))
PYTEST_ARGS ?=

.PHONY: setup test demo bench lint clean table help docs

help:
	@echo "make demo   set up, then analyse the shipped sample_frames/"
	@echo "make test   set up, then run the test suite"
	@echo "make bench  run the benchmarks and print their figures"
	@echo "make lint   ruff check and format check"
	@echo "make docs   build the documentation site into docs/_build/html/"

# The venv is rebuilt only when pyproject.toml changes (or the stamp is missing).
# pip's one line per package about a configured index folder that is not there (a machine's
# pip.conf) is left out of the first screen; every other message of pip's is shown.
PIP_NOISE := grep -v "^WARNING: Location '.*' is ignored: it is neither a file nor a directory"
# The editable install compiles none of the source tree: it is compiled once here, as a normal
# install is (where PYTHONDONTWRITEBYTECODE is set, every run would compile it again).
setup: $(STAMP)

$(STAMP): pyproject.toml
	@set -e; \
	if [ ! -x "$(PY)" ]; then \
	  base=$$(tools/find-python) || exit 1; \
	  sysflag=""; \
	  if "$$base" -c 'import dolfinx' >/dev/null 2>&1; then sysflag="--system-site-packages"; fi; \
	  echo "setup: creating $(VENV) with $$base $$sysflag"; \
	  "$$base" -m venv $$sysflag "$(VENV)"; \
	fi; \
	extras="$(EXTRAS)"; \
	if "$(PY)" -c 'import dolfinx' >/dev/null 2>&1 && ! "$(PY)" -m pip show -q dolfinx-solver-real >/dev/null 2>&1; then \
	  extras=$$(echo "$$extras" | tr ',' '\n' | grep -vx fem | paste -sd, -); \
	  echo "setup: using the DOLFINx already importable in $(VENV) (not installing the fem wheel)"; \
	fi; \
	"$(PY)" -m pip install -q --disable-pip-version-check --upgrade pip >/dev/null 2> >($(PIP_NOISE) >&2); \
	"$(PY)" -m pip install -q --disable-pip-version-check -e ".[$$extras]" 2> >($(PIP_NOISE) >&2); \
	"$(PY)" -m compileall -q sdt_pipeline solver >/dev/null; \
	rm -f $(VENV)/.installed-*; touch "$(STAMP)"; \
	echo "setup: done ($(VENV), extras: $$extras)"

test: setup
	$(PY) -m pytest $(PYTEST_ARGS)

# Results go to sample_frames/sdt_results/ (git-ignored); a rerun reuses them (cached).
demo: setup
	$(VENV)/bin/sdt-analyze sample_frames/
	@echo "demo: reports: $$(ls sample_frames/sdt_results/*/report.html | tr '\n' ' ')"
	@echo "demo: summary: sample_frames/sdt_results/summary.csv"

bench: setup
	$(PY) benchmarks/run_all.py

lint: setup
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

# The site (Sphinx, numpydoc, myst-parser: the dev extra); warnings fail the build. Its tutorial
# analyses a copy of sample_frames/ (cached in docs/_build/tutorial-run/).
docs: setup
	$(PY) -m sphinx -W --keep-going -q -b html docs docs/_build/html
	@echo "docs: docs/_build/html/index.html"

# `make table LAW=gent NP=2`: the model table of a law, built by NP MPI ranks.
LAW ?= neo-hookean
NP ?= 2
table: setup
	$(VENV)/bin/mpirun -n $(NP) $(VENV)/bin/sdt-model table --law $(LAW)

clean:
	rm -rf $(VENV) .pytest_cache build *.egg-info docs/_build docs/_generated
