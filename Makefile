# One-command entry points for a fresh machine (see README.md).
#   make run    - create .venv, install hrnav with its extras, run the main job (train.py:
#                 PPO naive + risk-aware, then the evaluation report; ~10 min on 2 cores)
#   make test   - create .venv, install hrnav with its extras, run ruff and the test suite
#   make demo   - the paper's scenario by every estimation method (seconds)
#   make paper  - regenerate the paper's Tables 1-3 and Figures 8-14 into docs/paper
#                 (report.md beside the paper's numbers; about a minute)
#   make calibration - the calibration study of the risk cost into docs/calibration
#                 (300 held-out episodes per condition, with the fits; about 6 minutes on 2 cores) and of
#                 HRCrowd-v0's combined cost, with its tracker fit, into docs/calibration/crowd
#                 (~3 minutes)
#   make eval   - evaluate the shipped pretrained models (README table)
#   make bench  - run the speed benchmarks
#   make benchmark - the seeds x variants x envs benchmark into runs/benchmark (defaults:
#                 5 seeds, 1M PPO steps per model; resumable; ARGS="--budget 0.5" etc.)
# The CPU build of torch is installed before anything else so that the `train`
# extra never resolves a multi-GB CUDA wheel. Override TORCH_SPEC / PIP_TORCH_ARGS
# on machines where another CPU wheel (or a CPU package index) is wanted.
PYTHON      ?= python3
VENV        ?= .venv
TORCH_SPEC  ?= torch==2.13.0
PIP_TORCH_ARGS ?=
BIN         := $(VENV)/bin
STAMP       := $(VENV)/.hrnav-installed

.PHONY: run demo paper calibration eval test lint bench benchmark clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet $(PIP_TORCH_ARGS) "$(TORCH_SPEC)"
	$(BIN)/python -m pip install --quiet -e ".[train,render,paper,dev,orca]"
	touch $(STAMP)

run: $(STAMP)
	$(BIN)/python train.py $(ARGS)

demo: $(STAMP)
	$(BIN)/python -m hrnav_env.demo

paper: $(STAMP)
	$(BIN)/python -m hrnav_env.paper --out docs/paper --json > /dev/null
	@echo "wrote docs/paper/report.md"

calibration: $(STAMP)
	$(BIN)/python -m hrnav_env.calibration --episodes 300 --out docs/calibration --json --fit
	$(BIN)/python -m hrnav_env.calibration.crowd --episodes 300 \
		--scenarios circle_crossing,square_crossing,random --out docs/calibration/crowd --fit

eval: $(STAMP)
	$(BIN)/python -m agents.evaluate --models agents/pretrained --episodes 500 --out runs/eval

test: $(STAMP)
	$(BIN)/ruff check .
	SDL_VIDEODRIVER=dummy SDL_AUDIODRIVER=dummy $(BIN)/python -m pytest -q; \
	rc=$$?; if [ $$rc -eq 5 ]; then echo "pytest collected no tests"; exit 0; fi; exit $$rc

lint: $(STAMP)
	$(BIN)/ruff check .

benchmark: $(STAMP)
	$(BIN)/python -m agents.benchmark --out runs/benchmark --workers 2 $(ARGS)

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_core.py
	$(BIN)/python benchmarks/bench_env.py
	$(BIN)/python benchmarks/bench_world.py
	$(BIN)/python benchmarks/bench_batch_world.py
	$(BIN)/python benchmarks/bench_vector_env.py
	$(BIN)/python benchmarks/bench_crowd.py
	$(BIN)/python benchmarks/bench_training.py
	$(BIN)/python benchmarks/bench_targets.py

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache .hypothesis
