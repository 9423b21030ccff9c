# saddle: the two commands (`make all`, `make test`) and a few helpers.
# The pipeline DAG itself is pipeline/Makefile; this file only sets up,
# builds, and delegates.

SANITIZE ?= 0
ifeq ($(SANITIZE),1)
BUILD ?= build-sanitize
CMAKE_FLAGS += -DSADDLE_SANITIZE=ON
else
BUILD ?= build
endif
JOBS ?= 2
export ASAN_OPTIONS ?= detect_leaks=1:abort_on_error=0
export UBSAN_OPTIONS ?= print_stacktrace=1:halt_on_error=1

.PHONY: all test bench build deps clean status fuzz

all: build
	@$(MAKE) --no-print-directory -f pipeline/Makefile BIN=$(abspath $(BUILD))/bin all

test: build
	@cd $(BUILD) && ctest --output-on-failure -j $(JOBS) --timeout 600

bench: build
	@scripts/bench $(BUILD)

status:
	@$(MAKE) --no-print-directory -f pipeline/Makefile BIN=$(abspath $(BUILD))/bin status

fuzz: deps
	@scripts/fuzz $(FUZZ_SECONDS)

build: deps
	@mkdir -p $(BUILD) && cmake -S . -B $(BUILD) -DCMAKE_BUILD_TYPE=RelWithDebInfo $(CMAKE_FLAGS) > $(BUILD)/configure.log 2>&1 || { cat $(BUILD)/configure.log; exit 1; }
	@cmake --build $(BUILD) -j $(JOBS) -- --no-print-directory

deps:
	@scripts/install-deps

clean:
	rm -rf build build-sanitize out/bench.json
