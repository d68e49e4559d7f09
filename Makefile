# parasat: `make test` runs the test suite, `make demo` renders the built-in scene.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
PIP := $(VENV)/bin/pip
STAMP := $(VENV)/.parasat-installed

.PHONY: test demo bench addon clean venv

venv: $(STAMP)

$(STAMP): core/pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PIP) install -q --upgrade pip
	$(PIP) install -q "numpy<2" -e "core[test,exr,progress,images]"
	touch $(STAMP)

test: $(STAMP)
	$(PY) -m pytest -q tests

bench: $(STAMP)
	$(PY) tests/bench/bench_filters.py

demo: $(STAMP)
	mkdir -p out
	$(VENV)/bin/parasat render --scene checker-plane --filter msat --out out/demo.exr --png out/demo.png

clean:
	rm -rf $(VENV) out build dist
