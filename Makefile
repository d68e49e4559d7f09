# parasat: `make test` runs the test suite, `make demo` renders the built-in scene.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
PIP := $(VENV)/bin/pip
STAMP := $(VENV)/.parasat-installed

.PHONY: pin test test-bpy5 demo bench bench-quick bench-suite bench-filters bench-batch addon clean venv

venv: $(STAMP)

$(STAMP): core/pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PIP) install -q --upgrade pip
	$(PIP) install -q "numpy<2" -e "core[test,exr,progress,images,plot,bench,distributed]"
	touch $(STAMP)

test: $(STAMP)
	$(PY) -m pytest -q tests

# Blender as a Python module for tests/addon (bpy 4.5 is built against numpy 1.x).
BPY_STAMP := $(VENV)/.bpy-installed
$(BPY_STAMP): $(STAMP)
	$(PIP) install -q bpy==4.5.4 "numpy<2"
	touch $(BPY_STAMP)
test: $(BPY_STAMP)

# The add-on tests again under Blender 5.0 (pip bpy 5.0.1, whose dependencies are bpy 4.5.4's, already
# in the venv): bpy 5.0.1 alone goes into .venv-bpy5 and comes first on PYTHONPATH. All of tests/addon
# (about 75 s on 2 cores).
BPY5 := .venv-bpy5
BPY5_STAMP := $(BPY5)/.bpy-installed
BPY5_TESTS := tests/addon
$(BPY5_STAMP): $(BPY_STAMP)
	$(PIP) install -q --no-deps --upgrade --target $(BPY5) bpy==5.0.1
	touch $(BPY5_STAMP)

test-bpy5: $(BPY5_STAMP)
	PYTHONPATH=$(BPY5) $(PY) -c "import bpy; assert bpy.app.version[:2] == (5, 0), bpy.app.version"
	PYTHONPATH=$(BPY5) $(PY) -m pytest -q $(BPY5_TESTS)
test: test-bpy5

# Benchmark (not part of `make test`): `make bench` writes the one current report, bench/REPORT.md
# (with bench/report.json and bench/report-pareto.png): whole 512 x 384 frames of the five built-in
# scenes (checker-plane, wood-cylinder, rock-terrain, torus-knot, dense-knot), parasat's previous
# default, default and the accuracy knob's sweep, Cycles 4.5 on both cores (plain and adaptive
# sampling), judged on crops against the screen-space truth (k x k exact supersampling, its residual
# stated), equal-error speed-ups at 4e-3, 1e-3 and 5e-4, stage times and peak memory
# (tests/bench/bench_viewer.py; truths cached in out/viewer-cache). `make bench-quick`: the same
# pipeline on frames scaled to 128 x 96 with a coarse truth and Cycles at 1 and 4 spp, written to
# out/bench-quick (a smoke run, not a measurement). `make bench-suite` is the filter-level suite
# (`parasat bench`: every method and msat setting on the bench scenes, OIIO, cost sweeps), written to
# out/bench-suite. BENCH_ARGS passes more options.
BENCH_ARGS ?=
bench: $(STAMP) $(BPY_STAMP)
	$(PY) tests/bench/bench_viewer.py --out bench $(BENCH_ARGS)

bench-quick: $(STAMP) $(BPY_STAMP)
	$(PY) tests/bench/bench_viewer.py --quick --out out/bench-quick $(BENCH_ARGS)

bench-suite: $(STAMP) $(BPY_STAMP)
	mkdir -p out
	$(VENV)/bin/parasat bench --out out/bench-suite $(BENCH_ARGS)

bench-filters: $(STAMP)
	$(PY) tests/bench/bench_filters.py

# render-batch throughput (frames per minute) on local clusters of 1 and 2 worker processes
# against a sequential loop; about 2 minutes. BATCH_ARGS passes options (--frames, --res, --workers).
BATCH_ARGS ?=
bench-batch: $(STAMP)
	$(PY) tests/bench/bench_batch.py $(BATCH_ARGS)

# `make pin`: re-record the pinned images' references (tests/render/pinned_images.npz) after a
# deliberate change of a filter's or the renderer's output; the commit says why.
pin: $(STAMP)
	$(PY) tests/render/pinned_images.py

demo: $(STAMP)
	mkdir -p out
	$(VENV)/bin/parasat render --scene checker-plane --filter msat --out out/demo.exr --png out/demo.png

# Installable add-on: dist/parasat_addon-<version>.zip (core bundled as a wheel in addon/wheels/).
addon:
	$(PYTHON) addon/build_addon.py

clean:
	rm -rf $(VENV) $(BPY5) out build dist
