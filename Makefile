# Vasculab — the README's commands. Works on a fresh Debian 12 machine with git, make and a
# compiler: `make deps` installs whatever Debian packages are missing.
SHELL := /bin/bash
JOBS ?= 2
BUILD ?= build
CMAKE_FLAGS ?=

# Debian 12 packages the build, the tests and the demo need.
DEB_PACKAGES := build-essential cmake ccache pkg-config xvfb xauth \
  libvtk9-dev libinsighttoolkit5-dev libgdcm-dev libcgal-dev libtet1.5-dev libeigen3-dev \
  libhidapi-dev libusb-1.0-0-dev libglfw3-dev libgtest-dev libgmock-dev libbenchmark-dev \
  nlohmann-json3-dev libcli11-dev zlib1g-dev libsqlite3-dev clang umockdev libumockdev-dev libx11-dev libxtst6 libgl-dev plastimatch

SUDO := $(shell [ "$$(id -u)" = 0 ] || echo sudo)

.PHONY: all deps configure build test demo demo-modeller asan tsan bench soak fuzz clean

all: build

deps:
	@missing=$$(for p in $(DEB_PACKAGES); do \
	    dpkg-query -W -f='$${Status}\n' $$p 2>/dev/null | grep -q 'install ok installed' || echo $$p; done); \
	if [ -n "$$missing" ]; then \
	  echo "make deps: installing missing Debian packages:" $$missing; \
	  $(SUDO) apt-get update -q && \
	  DEBIAN_FRONTEND=noninteractive $(SUDO) apt-get install -y -q $$missing; \
	else echo "make deps: all Debian packages present"; fi

$(BUILD)/CMakeCache.txt:
	cmake -S . -B $(BUILD) -DCMAKE_BUILD_TYPE=Release $(CMAKE_FLAGS)

configure: deps $(BUILD)/CMakeCache.txt

build: configure
	cmake --build $(BUILD) -j$(JOBS)

test: build
	cd $(BUILD) && ctest --output-on-failure -j$(JOBS) -LE soak

# the main job on the built-in phantom (issue 11): the phantom-renal scenario's bundle built (cached
# in the build folder), a headless scripted session taking the Cobra over the angled wire from the
# right femoral access into the left renal artery with contrast on the way, recorded, with its
# fluoroscopy frames, metrics and report in demo-output/.
demo: build
	rm -rf demo-output && mkdir -p demo-output
	$(BUILD)/bin/vasculab scenario validate scenarios/phantom-renal --cache $(BUILD)/cache
	$(BUILD)/bin/vasculab run scenarios/phantom-renal --headless --script scenarios/phantom-renal/script.json \
	  --record demo-output/session.vjl --frames demo-output/frames --fps 4 --frame-pixels 512 \
	  --metrics demo-output/metrics.json --db demo-output/results.sqlite --trainee demo --cache $(BUILD)/cache
	$(BUILD)/bin/vasculab report demo-output/session.vjl -o demo-output/report.html --cache $(BUILD)/cache
	@echo "demo: $$(ls demo-output/frames | wc -l) fluoroscopy frames in demo-output/frames, metrics in demo-output/metrics.json"
	@echo "demo: the report is $(CURDIR)/demo-output/report.html"

# the modeller's chain on the built-in phantom: generated, its centreline, meshes, tetrahedra, a
# picture, and the bundle built from its recipe and validated
demo-modeller: build
	$(BUILD)/bin/vasculab phantom --out $(BUILD)/demo/phantom
	$(BUILD)/bin/vasculab info $(BUILD)/demo/phantom/ct.mha
	$(BUILD)/bin/vasculab info $(BUILD)/demo/phantom/lumen.mha
	$(BUILD)/bin/vasculab info $(BUILD)/demo/phantom/centreline.vtp
	$(BUILD)/bin/vasculab centreline -i $(BUILD)/demo/phantom/lumen.mha -o $(BUILD)/demo/centreline.vtp
	$(BUILD)/bin/vasculab centreline info $(BUILD)/demo/centreline.vtp
	$(BUILD)/bin/vasculab mesh contour -i $(BUILD)/demo/phantom/lumen.mha -o $(BUILD)/demo/lumen.vtp
	$(BUILD)/bin/vasculab mesh decimate -i $(BUILD)/demo/lumen.vtp -o $(BUILD)/demo/lumen_decimated.vtp --reduction 0.9 --preserve-topology
	$(BUILD)/bin/vasculab compare $(BUILD)/demo/lumen.vtp $(BUILD)/demo/lumen_decimated.vtp
	$(BUILD)/bin/vasculab mesh clip-ends -i $(BUILD)/demo/lumen.vtp --centreline $(BUILD)/demo/phantom/centreline.vtp --all-ends -o $(BUILD)/demo/lumen_open.vtp
	$(BUILD)/bin/vasculab mesh tetra -i $(BUILD)/demo/lumen.vtp -o $(BUILD)/demo/lumen_tets.vtu
	$(BUILD)/bin/vasculab mesh tetra -i $(BUILD)/demo/lumen_open.vtp --wall 1 -o $(BUILD)/demo/wall_tets.vtu
	$(BUILD)/bin/vasculab snapshot $(BUILD)/demo/lumen_open.vtp $(BUILD)/demo/centreline.vtp --view front -o $(BUILD)/demo/preview.png
	$(BUILD)/bin/vasculab build scenarios/recipes/phantom.json -o $(BUILD)/demo/bundle --cache $(BUILD)/demo/cache
	$(BUILD)/bin/vasculab bundle validate $(BUILD)/demo/bundle

asan:
	$(MAKE) test BUILD=build-asan CMAKE_FLAGS="-DVASCULAB_SANITIZE=address -DCMAKE_BUILD_TYPE=RelWithDebInfo -DVASCULAB_BENCH=OFF"

tsan:
	TSAN_OPTIONS="suppressions=$(CURDIR)/tests/tsan.supp $$TSAN_OPTIONS" $(MAKE) test BUILD=build-tsan CMAKE_FLAGS="-DVASCULAB_SANITIZE=thread -DCMAKE_BUILD_TYPE=RelWithDebInfo -DVASCULAB_BENCH=OFF"

bench: build
	$(BUILD)/bin/vasculab_bench

# the 10-minute random-input soaks in the phantom (a guidewire alone, then a wire inside a catheter), then any test labelled soak
soak: build
	VASCULAB_SOAK_SECONDS=600 $(BUILD)/bin/simulator_tests --gtest_filter='Navigation.RandomInputSoak*:Navigation.CoaxialRandomInputSoak*'
	cd $(BUILD) && ctest --output-on-failure -L soak

# the device protocol codec under libFuzzer with ASan and UBSan: a million inputs from a fixed seed
FUZZ_FLAGS := -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=undefined -g -O1 -std=c++17 \
  -Wall -Wextra -Werror -Idevices/include -Icommon/include
$(BUILD)/fuzz/protocol_fuzz: fuzz/protocol_fuzz.cpp devices/src/protocol.cpp devices/include/vasculab/devices/protocol.h
	@mkdir -p $(BUILD)/fuzz
	clang++ $(FUZZ_FLAGS) fuzz/protocol_fuzz.cpp devices/src/protocol.cpp -o $@

fuzz: deps $(BUILD)/fuzz/protocol_fuzz
	$(BUILD)/fuzz/protocol_fuzz -runs=1000000 -seed=1 -max_len=512 -print_final_stats=1

clean:
	rm -rf build build-asan build-tsan
