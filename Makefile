# Two commands do all set-up on a fresh machine: `make demo` and `make test`.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin

.PHONY: demo test test-fast bench accuracy clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)

$(VENV)/.installed: pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e .
	touch $@

$(VENV)/.installed-test: pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e '.[test,truth,dist,gl]'
	touch $@

demo: $(VENV)/.installed  ## render the built-in default scene into out/render/
	$(BIN)/hybridocc render --out out/render

test: $(VENV)/.installed-test  ## the whole suite, slow checks included, and the OpenGL client's tests
	$(BIN)/python -m pytest
	$(BIN)/python -m pytest examples/opengl

test-fast: $(VENV)/.installed-test  ## the suite without the slow checks
	$(BIN)/python -m pytest -m "not slow"
	$(BIN)/python -m pytest examples/opengl

BENCH_BASELINE ?= 1f02ffb
bench: $(VENV)/.installed  ## frame (before/after BENCH_BASELINE), profile, llvmpipe, scaling, compile, raster, animation into benchmarks/results/
	$(BIN)/python -m pip install --quiet -e '.[bench]' || echo "moderngl not installed: the llvmpipe column will be skipped"
	$(BIN)/python benchmarks/bench_frame.py --baseline $(BENCH_BASELINE)
	$(BIN)/python benchmarks/profile_shadow.py
	$(BIN)/python benchmarks/bench_llvmpipe.py
	$(BIN)/python benchmarks/bench_scaling.py
	$(BIN)/python benchmarks/bench_compile.py --baseline $(BENCH_BASELINE) --cold-runs 3
	$(BIN)/python benchmarks/bench_raster.py
	$(BIN)/python benchmarks/bench_animation.py

accuracy: $(VENV)/.installed-test  ## error against ray-cast ground truth (about 4-8 minutes)
	$(BIN)/python benchmarks/accuracy.py

clean:
	rm -rf $(VENV) out .pytest_cache
