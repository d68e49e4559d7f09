# parasat: `make test` runs the test suite, `make demo` renders the built-in scene.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
PIP := $(VENV)/bin/pip
STAMP := $(VENV)/.parasat-installed

.PHONY: pin test test-bpy5 demo bench bench-quick bench-viewer bench-crops bench-filters bench-batch addon clean venv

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

# Benchmark (not part of `make test`): `parasat bench` renders the bench scenes with every method
# and setting, against the screen-space truth (supersampled, exact per sub-pixel) and the parallelogram
# truth, OpenImageIO and Cycles on every scene (pip bpy, in a subprocess), sweeps how cost grows, and
# writes bench/results.json, bench/REPORT.md and bench/*.png (well over the 17 minutes the version
# without the screen-space truth took on 2 cores: not measured on a quiet machine yet). `make
# bench-quick`: the smoke subset, written to out/bench-quick (the committed
# report in bench/ stays). `make bench-filters` is the filter-level micro-benchmark against the
# bare-gather bound (random footprints, 1 Mpx). BENCH_ARGS passes more options to parasat bench.
BENCH_ARGS ?=
bench: $(STAMP) $(BPY_STAMP)
	$(VENV)/bin/parasat bench --out bench $(BENCH_ARGS)

bench-quick: $(STAMP) $(BPY_STAMP)
	mkdir -p out
	$(VENV)/bin/parasat bench --quick --out out/bench-quick $(BENCH_ARGS)

# `make bench-viewer`: what the viewer sees, side by side in one run: the previous default (one
# coverage sample and one footprint per pixel) against the new default (exact edges + perspective
# split) at three tolerances, exact, and Cycles, on the built-in scenes at 512 x 384 (no OIIO, no
# sweeps; see parasat.bench.suite.viewer_config), written to bench/viewer/; about 45 minutes on 2 cores.
bench-viewer: $(STAMP) $(BPY_STAMP)
	$(VENV)/bin/parasat bench --viewer --out bench/viewer $(BENCH_ARGS)

# `make bench-crops`: the same comparison, whole 512 x 384 frames judged on crops against a k x k exact
# supersampling of the crops (tests/bench/bench_viewer.py), written to bench/crops/; 27 minutes on
# 2 cores with the truths cached in out/viewer-cache (the first run computes them, not timed here).
bench-crops: $(STAMP) $(BPY_STAMP)
	$(PY) tests/bench/bench_viewer.py --out bench/crops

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
