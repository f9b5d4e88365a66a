# PinvIK build/test entry points. Every target runs tools/setup.sh first
# (Debian packages + .venv from requirements.txt), so a fresh checkout just works.

VENV   := .venv
PY     := $(VENV)/bin/python
CMAKE  := $(VENV)/bin/cmake
NINJA  := $(abspath $(VENV)/bin/ninja)
JOBS   := -j2
CONFIG  = $(CMAKE) -S . -G Ninja -DCMAKE_MAKE_PROGRAM=$(NINJA) -Wno-dev --log-level=WARNING

export PIP_DISABLE_PIP_VERSION_CHECK := 1

# Every source of the module: a change rebuilds its wheels (tools/build_module.sh keeps its own hash too).
MODULE_STAMP := $(VENV)/.pinvik_core.built
MODULE_DEPS  := CMakeLists.txt pyproject.toml $(wildcard .venv*/.requirements.stamp) \
                $(wildcard native/src native/python native/include/pinvik \
                           native/src/* native/python/* native/include/pinvik/*)

# The Blenders as Python modules: VERSION -> environment (tools/bpy.sh runs them).
BPY_VERSIONS := 4.5 5.0 5.3

.PHONY: setup build fuzz test test-native test-sanitize test-python test-blender test-gui test-cli bench demo demo-native package clean distclean
.NOTPARALLEL:

setup:
	@tools/setup.sh

# One pinvik_core wheel per Python (cp311, cp313) in build/wheels, installed into .venv, .venv-5.0 and
# .venv-5.3, so `.venv/bin/python -c "import pinvik_core"` works; incremental in build/py-cp3XX.
build: setup
	@$(MAKE) --no-print-directory -s $(MODULE_STAMP)

$(MODULE_STAMP): $(MODULE_DEPS)
	@tools/build_module.sh
	@touch $@

test: test-native test-sanitize test-blender test-gui test-cli test-python

test-native: setup
	@$(CONFIG) -B build/native -DCMAKE_BUILD_TYPE=Release \
	    -DPINVIK_TESTS=ON -DPINVIK_PYTHON=OFF -DPINVIK_SANITIZE=OFF
	@$(CMAKE) --build build/native $(JOBS)
	build/native/pinvik_tests

# Debug (Eigen assertions on) at -O1 so ASan/UBSan runs stay quick.
test-sanitize: setup
	@$(CONFIG) -B build/asan -DCMAKE_BUILD_TYPE=Debug -DCMAKE_CXX_FLAGS_DEBUG="-g -O1" \
	    -DPINVIK_TESTS=ON -DPINVIK_PYTHON=OFF -DPINVIK_SANITIZE=ON
	@$(CMAKE) --build build/asan $(JOBS)
	ASAN_OPTIONS=detect_leaks=1:halt_on_error=1:abort_on_error=1 \
	UBSAN_OPTIONS=halt_on_error=1:print_stacktrace=1 \
	    build/asan/pinvik_tests

test-python: build
	$(PY) -m pytest tests/python

# A real Blender 3.4 window under Xvfb with the PinvIK tab open; screenshots in build/artefacts/gui/.
test-gui: build
	@tools/blender_path.sh >/dev/null
	$(PY) -m pytest tests/gui

# The headless command line under Debian's Blender 3.4: exit codes, messages, report against the keys.
test-cli: build
	@tools/blender_path.sh >/dev/null
	$(PY) -m pytest tests/cli

# The add-on's Blender-side tests, the same files under bpy 4.5, 5.0 and 5.3 (tools/bpy.sh; slotted
# actions, bone selection on pose bones from 5.0, Python 3.13 in 5.3) and under Debian's Blender 3.4
# (legacy actions, pytest from python3-pytest); each prints its own summary line. Without a Python 3.13
# (tools/setup.sh said so) 5.3 is skipped with that reason, except in CI, which must run it.
test-blender: build
	@tools/blender_path.sh >/dev/null
	@set -e; for v in $(BPY_VERSIONS); do \
	    if tools/bpy.sh $$v -c "" 2>/dev/null; then echo "== tests/blender under bpy $$v"; \
	        tools/bpy.sh $$v -m pytest -p no:cacheprovider tests/blender; \
	    elif [ -n "$$CI" ]; then echo "== bpy $$v: its environment is missing, and CI must run it" >&2; exit 1; \
	    else echo "== tests/blender under bpy $$v: SKIPPED, its environment is missing (see tools/setup.sh)"; fi; done
	@echo "== tests/blender under Blender 3.4 (blender -b)"
	blender -b --factory-startup --python-exit-code 1 \
	    --python tests/blender/run_in_blender34.py -- tests/blender

bench: build
	@$(CONFIG) -B build/bench -DCMAKE_BUILD_TYPE=Release \
	    -DPINVIK_BENCH=ON -DPINVIK_PYTHON=OFF -DPINVIK_TESTS=OFF -DPINVIK_SANITIZE=OFF
	@$(CMAKE) --build build/bench $(JOBS)
	@set -e; n=0; for b in build/bench/bin/*; do [ -x "$$b" ] || continue; \
	    echo "== $$b"; "$$b"; n=$$((n+1)); done; echo "bench: ran $$n native benchmark(s)"
	@echo "== bench/tree_solve.py (the native core on a 300-bone tree, 40 rotation targets)"
	@$(VENV)/bin/python bench/tree_solve.py
	@echo "== bench/group_split.py (the native core: independent groups solved apart, or as one system)"
	@$(VENV)/bin/python bench/group_split.py
	@tools/blender_path.sh >/dev/null
	@if tools/bpy.sh 5.3 -c "" 2>/dev/null; then \
	    echo "== bench/bake_vs_blender.py (Blender 5.3 as a module: nla.bake against pinvik.api.bake)"; \
	    tools/bpy.sh 5.3 bench/bake_vs_blender.py; \
	    echo "== bench/multi_target.py (Blender 5.3: overlapping targets on the animal metarigs)"; \
	    tools/bpy.sh 5.3 bench/multi_target.py; \
	    echo "== bench/rigify_bake.py (Blender 5.3: the generated Rigify rig, nla.bake against pinvik.api.bake)"; \
	    tools/bpy.sh 5.3 bench/rigify_bake.py; \
	    echo "== bench/drag_speed.py (Blender 5.3: one mouse move of a drag, pins held)"; \
	    tools/bpy.sh 5.3 bench/drag_speed.py; \
	else echo "== bench/bake_vs_blender.py under Blender 5.3: SKIPPED, no .venv-5.3 (see tools/setup.sh)"; fi
	@echo "== bench/bake_vs_blender.py (Blender 3.4: nla.bake against pinvik.api.bake)"
	@tools/blender.sh -b --factory-startup --python-exit-code 1 --python bench/bake_vs_blender.py
	@echo "== bench/rigify_bake.py (Blender 3.4: the generated Rigify rig)"
	@tools/blender.sh -b --factory-startup --python-exit-code 1 --python bench/rigify_bake.py
	@echo "== bench/drag_speed.py (Blender 4.5: one mouse move of a drag, pins held)"
	@tools/bpy.sh 4.5 bench/drag_speed.py

# The fuzzers at length (tests/python/test_fuzz.py runs 2,000 seeded cases in make test):
# 200,000 seeded random cases of the Python harness in subprocesses (FUZZ_SEED=N starts elsewhere),
# then the coverage-guided libFuzzer target native/fuzz/fuzz_solve.cpp under ASan/UBSan for
# FUZZ_SECONDS (default 300), its corpus kept in build/fuzz/corpus; clang comes from Debian.
FUZZ_SECONDS ?= 300
fuzz: build
	$(PY) tests/fuzz/fuzz_core.py --batches 200 --cases 1000 --seed $${FUZZ_SEED:-1000}
	@PINVIK_SETUP_FUZZ=1 tools/setup.sh
	@$(CONFIG) -B build/fuzz -DCMAKE_CXX_COMPILER=clang++-14 -DCMAKE_BUILD_TYPE=Debug -DCMAKE_CXX_FLAGS_DEBUG="-g -O1" \
	    -DPINVIK_FUZZ=ON -DPINVIK_PYTHON=OFF -DPINVIK_TESTS=OFF
	@$(CMAKE) --build build/fuzz $(JOBS)
	@mkdir -p build/fuzz/corpus
	UBSAN_OPTIONS=halt_on_error=1:print_stacktrace=1 build/fuzz/pinvik_fuzz -max_total_time=$(FUZZ_SECONDS) \
	    -max_len=2048 -artifact_prefix=build/fuzz/ build/fuzz/corpus

# The main job: build the bundled scene (a body whose feet walk and hands reach), bake it headless
# through the command line, leave out/demo_baked.blend, out/report.json, out/report.svg.
demo: build
	@tools/blender_path.sh >/dev/null
	@tools/blender.sh -b --factory-startup --python-exit-code 1 --python tools/demo_scene.py \
	    -- out/demo_scene.blend 1000 2>&1 | grep '^demo_scene:'
	@tools/blender.sh -b out/demo_scene.blend --python-exit-code 1 --python addon/cli.py -- --armature Body \
	    --output out/demo_baked.blend --report out/report.json --plot out/report.svg
	@echo "demo: wrote out/demo_baked.blend, out/report.json, out/report.svg"

# The same body solved by the native module alone, without Blender.
demo-native: build
	$(PY) tools/demo_sequence.py

# A Blender 4.2+ extension zip with the pinvik_core wheel: dist/pinvik-<version>.zip.
package: build
	@tools/package_extension.sh

clean:
	rm -rf build .venv*/.pinvik_core.*

distclean: clean
	rm -rf $(VENV) .venv-5.0 .venv-5.3
