# One-command entry points. `make demo` runs the main job, `make test` the test suite.
PY ?= python3
VENV ?= .venv
BIN := $(VENV)/bin

.PHONY: venv demo test bench bench-long bench-docs lint clean

$(BIN)/workbench: pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -e ".[test]"
	touch $(BIN)/workbench

venv: $(BIN)/workbench

demo: venv
	$(BIN)/workbench run studies/paper_nominal.toml --out demo/paper_nominal

# the suite on every core (pytest-xdist); TEST_JOBS=0 runs it in one process
TEST_JOBS ?= auto
test: venv
	$(BIN)/python -m pytest -q -n $(TEST_JOBS)

# the benchmarks: each writes benchmarks/results/NAME.json, then docs/benchmarks.md is generated
# from those files (benchmarks/render.py; docs/benchmarks.md lists these commands from here)
bench: venv
	$(BIN)/python benchmarks/bench_plugins.py
	taskset -c 0 $(BIN)/python benchmarks/bench_walk.py --cold
	$(BIN)/python benchmarks/bench_codegen.py --designs C,D,Dh
	$(BIN)/python benchmarks/bench_codegen.py --designs C,CL,D,DL --solvers daqp --json benchmarks/results/bench_codegen_location.json
	taskset -c 0 $(BIN)/python benchmarks/bench_loop_step.py
	taskset -c 0 $(BIN)/python benchmarks/bench_fullbody.py
	$(BIN)/python benchmarks/bench_runner.py
	$(BIN)/python benchmarks/render.py

# the long ones (tens of minutes): push ladders and bisections, every robot
bench-long: venv
	$(BIN)/python benchmarks/bench_robots.py
	$(BIN)/python benchmarks/bench_adapt.py
	$(BIN)/python benchmarks/bench_adapt_ladder.py
	$(BIN)/python benchmarks/bench_adapt_fullbody.py
	$(BIN)/python benchmarks/render.py

# docs/benchmarks.md from benchmarks/template.md and the stored benchmarks/results/*.json
bench-docs:
	$(PY) benchmarks/render.py

lint: venv
	$(BIN)/pip install -q ruff
	$(BIN)/ruff check workbench tests benchmarks

clean:
	rm -rf build dist *.egg-info .pytest_cache
