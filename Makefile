# The two commands of the README: `make demo` and `make test`.
# Both install what is missing (deploy/install-deps.sh), then build.
BUILD      ?= build
ASAN_BUILD ?= build-asan
FUZZ_BUILD ?= build-fuzz
FUZZ_SECONDS ?= 300
JOBS       ?= $(shell nproc)
GENERATOR  := $(shell command -v ninja >/dev/null 2>&1 && echo "-G Ninja")
CTEST_ARGS ?= --output-on-failure -j $(JOBS) --timeout 900

.PHONY: all deps build build-asan build-fuzz demo test test-release test-asan test-fuzz fuzz bench report clean

all: build

deps:
	@bash deploy/install-deps.sh

$(BUILD)/build.ninja $(BUILD)/Makefile: | deps
	cmake -S . -B $(BUILD) $(GENERATOR) -DCMAKE_BUILD_TYPE=RelWithAsserts

build: deps $(BUILD)/build.ninja
	cmake --build $(BUILD) -j $(JOBS)

# -g1: the line tables a sanitizer's stack trace needs, without the full
# debug information (a fifth less compile time). RelWithAsserts (the release
# and fuzz builds) is -O2 -g1 already.
build-asan: deps
	cmake -S . -B $(ASAN_BUILD) $(GENERATOR) -DCMAKE_BUILD_TYPE=Debug -DSONOMAP_SANITIZE=ON -DSONOMAP_WEB=OFF \
	  -DCMAKE_CXX_FLAGS_DEBUG="-O1 -g1"
	cmake --build $(ASAN_BUILD) -j $(JOBS)

# The main job on its embedded defaults: a server, the agent on the simulated
# corridor streaming to it, the session read back over REST (deploy/demo.sh).
demo: build
	bash deploy/demo.sh $(BUILD)

test-release: build
	cd $(BUILD) && ctest $(CTEST_ARGS)

test-asan: build-asan
	cd $(ASAN_BUILD) && ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1 \
	  ctest $(CTEST_ARGS) -LE slow

# The fuzz targets (tests/fuzz/), built with clang: 30 s each in `make test`,
# FUZZ_SECONDS each in `make fuzz`.
build-fuzz: deps
	CC=clang CXX=clang++ cmake -S . -B $(FUZZ_BUILD) $(GENERATOR) -DCMAKE_BUILD_TYPE=RelWithAsserts -DSONOMAP_FUZZ=ON \
	  -DSONOMAP_WEB=OFF
	cmake --build $(FUZZ_BUILD) -j $(JOBS) --target fuzz_all

test-fuzz: build-fuzz
	cd $(FUZZ_BUILD) && ctest --output-on-failure -L fuzz -j $(JOBS)

fuzz: build-fuzz
	cd $(FUZZ_BUILD) && SONOMAP_FUZZ_SECONDS=$(FUZZ_SECONDS) ctest --output-on-failure -L fuzz -j $(JOBS) --timeout 100000

# All three builds and their tests, the sanitizer and fuzz builds beside the
# release tests (tests/run-all.sh says why and how).
test: deps
	bash tests/run-all.sh $(BUILD) $(ASAN_BUILD) $(FUZZ_BUILD) $(JOBS) $(CTEST_ARGS)

bench: build
	$(BUILD)/bin/sonomap-bench-sim
	$(BUILD)/bin/sonomap-bench-doa
	$(BUILD)/bin/sonomap-bench-localization
	$(BUILD)/bin/sonomap-bench-mapping
	$(BUILD)/bin/sonomap-bench-ingest
	/usr/bin/python3 tests/bench/live_bench.py --build $(BUILD)
	node tests/browser/viewer_test.mjs --build $(BUILD)
	node tests/browser/readable_test.mjs --build $(BUILD)

# The accuracy and performance report (report/accuracy.md, .json, renders):
# every shipped world, every method, three seeds; every engine on 40 worlds
# drawn at random (report/generated.md); then the benchmarks, and the
# viewer's figures and a screenshot of each view (report/viewer/). Minutes;
# not part of `make test`, which runs a fast subset against the issues' bars.
report: build
	/usr/bin/python3 tests/accuracy/run_accuracy.py --build $(BUILD) --scenarios all --seeds 3 --out report
	/usr/bin/python3 tests/accuracy/generated.py --build $(BUILD) --worlds 40 --pairs 40 --out report
	/usr/bin/python3 tests/accuracy/performance.py --build $(BUILD) --out report
	node tests/browser/viewer_test.mjs --build $(BUILD) --out report/viewer
	node tests/browser/readable_test.mjs --build $(BUILD) --out report/viewer

clean:
	rm -rf $(BUILD) $(ASAN_BUILD) $(FUZZ_BUILD)
