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

# Blender as a Python module for tests/addon (bpy 4.5 is built against numpy 1.x).
BPY_STAMP := $(VENV)/.bpy-installed
$(BPY_STAMP): $(STAMP)
	$(PIP) install -q bpy==4.5.4 "numpy<2"
	touch $(BPY_STAMP)
test: $(BPY_STAMP)

# Benchmarks (not part of `make test`): filters on random footprints, then parasat against Cycles
# side by side (pip bpy, in-process; several minutes). BENCH_CYCLES_ARGS=--quick for a smoke run.
BENCH_CYCLES_ARGS ?=
bench: $(STAMP) $(BPY_STAMP)
	$(PY) tests/bench/bench_filters.py
	$(PY) tests/bench/bench_vs_cycles.py $(BENCH_CYCLES_ARGS)

demo: $(STAMP)
	mkdir -p out
	$(VENV)/bin/parasat render --scene checker-plane --filter msat --out out/demo.exr --png out/demo.png

# Installable add-on: dist/parasat_addon-<version>.zip (core bundled as a wheel in addon/wheels/).
addon: $(STAMP)
	$(PY) addon/build_addon.py

clean:
	rm -rf $(VENV) out build dist
