# Everyday commands. Each runs the project's own .venv (`make setup` creates it), so the tools are
# the versions pinned in pyproject.toml's dev extra; `make ci` is exactly what CI runs (.ci/run).
BIN := .venv/bin
PY := $(BIN)/python
# e.g. make bench BENCH_ARGS=--quick
BENCH_ARGS ?=

.PHONY: setup lint format typecheck imports test test-fast bench leaderboard ci

setup:  # .venv with softland and every extra (CPU torch); idempotent
	bash scripts/setup.sh

lint:  # ruff's rules and the formatter's check, as CI runs them
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

format:  # rewrites files: ruff's safe fixes, then the formatter
	$(BIN)/ruff check --fix .
	$(BIN)/ruff format .

typecheck:  # mypy on softland_env ([tool.mypy] in pyproject.toml)
	$(BIN)/mypy

imports:  # the layers: softland > agents > baselines > softland_env
	$(BIN)/lint-imports

test:  # the whole suite, slow training runs included (the README's command)
	$(PY) -m pytest -q -n 2 tests

test-fast:  # without the real training runs
	$(PY) -m pytest -q -n 2 tests -m "not slow"

bench:  # throughput figures (a few minutes; BENCH_ARGS=--quick for a short run)
	$(PY) benchmarks/bench_throughput.py $(BENCH_ARGS)

leaderboard:  # every shipped policy, written to results/
	$(BIN)/softland leaderboard

ci:  # setup, imports, lint, typecheck, test: .ci/run
	bash .ci/run
