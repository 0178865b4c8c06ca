# gpnet_ros: the two commands a new user runs. Both set up .venv first (idempotent, seconds
# when nothing changed); see scripts/setup_env.sh.
VENV := $(CURDIR)/.venv
export AMENT_PREFIX_PATH := $(VENV)
export PATH := $(VENV)/bin:$(PATH)

.PHONY: setup demo test bench clean

setup:
	@bash scripts/setup_env.sh

demo: setup
	$(VENV)/bin/gpnet demo

test: setup
	bash scripts/run_tests.sh

clean:
	rm -rf build .venv .pytest_cache
