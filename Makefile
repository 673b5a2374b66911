# Two entry points for a fresh machine: `make demo` and `make test`.
# Both create the project's own environment in .venv on first use.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
OUT    ?= demo-out
# The real captures (psm, rti-lion) the demo's photograph sections use, where a checkout has them beside it;
# linbtf itself reads them only from $LINBTF_DATA (or an argument), never by searching.
LINBTF_DATA ?= $(firstword $(wildcard $(abspath ../shared/data)))
export LINBTF_DATA
STAMP  := $(VENV)/.installed
# The exact versions CI tests; pyproject.toml states only ranges.
CONSTRAINTS := .ci/constraints.txt

.PHONY: demo test fuzz lint venv bench docs doctest clean

$(STAMP): pyproject.toml $(CONSTRAINTS)
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -c $(CONSTRAINTS) -e '.[test,dev]'
	touch $(STAMP)

venv: $(STAMP)

demo: $(STAMP)
	$(BIN)/linbtf demo --out $(OUT)

test: $(STAMP)
	$(BIN)/python -m pytest -q

# The long fuzz suite of the binary readers (10,000 mutated .btf files, 2,000 each of .npz and images;
# about 55 s of CPU: 53 s user measured with /usr/bin/time on the 2-core session machine). .ci/run runs it.
fuzz: $(STAMP)
	$(BIN)/python -m pytest -q -m fuzz tests/test_io_fuzz.py --hypothesis-show-statistics

# The documentation site (docs/_build/html): warnings are errors; the gallery's examples run.
DOCSTAMP := $(VENV)/.installed-docs
$(DOCSTAMP): $(STAMP)
	$(BIN)/python -m pip install --quiet -c $(CONSTRAINTS) -e '.[test,dev,docs]'
	touch $(DOCSTAMP)

docs: $(DOCSTAMP)
	$(BIN)/python -m sphinx -W --keep-going -b html docs docs/_build/html

# The >>> examples of the docstrings, run as doctests.
doctest: $(STAMP)
	$(BIN)/python -m pytest -q -p no:cacheprovider --doctest-modules src/linbtf

# Static checks on the sources: ruff's lint rules, its formatter (check only) and mypy, as configured in
# pyproject.toml. .ci/run runs the same three.
lint: $(STAMP)
	$(BIN)/ruff check src
	$(BIN)/ruff format --check src tests
	$(BIN)/mypy

bench: $(STAMP)
	$(BIN)/python benchmarks/synth.py

clean:
	rm -rf $(VENV) $(OUT) build dist .ci-venvs src/*.egg-info docs/_build docs/_generated docs/auto_examples
