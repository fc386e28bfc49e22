# The two commands a user needs: `make test` and `make demo`. Both set up first.
SHELL := /bin/bash
ROOT := $(abspath .)
VENV := $(ROOT)/.venv
BUILD_STAMP := ros2_ws/install/.ipcs-build-done
BUILD_INPUTS := $(shell find ros2_ws/src -name package.xml -o -name setup.py -o -name setup.cfg \
	-o -name CMakeLists.txt -o -name '*.msg' -o -name '*.srv' -o -path '*/config/*.yaml' -o -path '*/launch/*.py') \
	tools/cmake/drop_missing_include_dirs.cmake
ENV := source tools/env.sh &&

.PHONY: setup build test lint unit integration demo bench clean

setup:
	@tools/setup.sh

$(BUILD_STAMP): $(BUILD_INPUTS) requirements.txt constraints.txt
	@tools/setup.sh
	@echo "[build] colcon build" >&2
	@start=$$(date +%s); cd ros2_ws && source ../.venv/local_setup.bash && COLCON_PREFIX_PATH=$(VENV) \
	  colcon --log-level error build --symlink-install --parallel-workers 2 \
	    --event-handlers console_cohesion- status- summary+ \
	    --cmake-args -DCMAKE_PROJECT_INCLUDE=$(ROOT)/tools/cmake/drop_missing_include_dirs.cmake \
	    -DBUILD_TESTING=OFF -Wno-dev > /tmp/ipcs-colcon-$$$$.log 2>&1 \
	  || { tail -40 /tmp/ipcs-colcon-$$$$.log; exit 1; }; \
	  echo "[build] done in $$(( $$(date +%s) - start )) s" >&2
	@touch $@

build: $(BUILD_STAMP)

lint: build
	@$(ENV) ruff check .
	@$(ENV) mypy

test: build lint
	@$(ENV) tools/run_tests.sh $(PYTEST_ARGS)

unit: build
	@$(ENV) python -m pytest ros2_ws/src -q $(PYTEST_ARGS)

integration: build
	@$(ENV) python -m pytest tests/integration -q $(PYTEST_ARGS)

demo: build
	@$(ENV) ros2 run ipcs_experiments demo

bench: build
	@$(ENV) python bench/run_all.py

clean:
	rm -rf ros2_ws/build ros2_ws/install ros2_ws/log
