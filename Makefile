# The two commands a new user runs: `make demo` and `make test`. Both install what they need.
SHELL := /bin/bash
VENV := .venv
PY := $(VENV)/bin/python
CARGO ?= cargo
# Every crate under fmu/models/ is one FMU; its directory name is its crate name.
FMU_CRATES := $(notdir $(wildcard fmu/models/*))
APT_PACKAGES := pkg-config libfontconfig1-dev libfreetype6-dev gcc fonts-dejavu-core
# Only `make bench` needs these: SUNDIALS CVODE, the reference integrator of cvode-bench.
BENCH_APT_PACKAGES := libsundials-dev

.PHONY: all deps venv build fmus python-package test test-rust test-python demo bench bench-deps fuzz clean

all: fmus

# Debian packages the build and the tests need; installed only when missing.
deps:
	@missing=""; for p in $(APT_PACKAGES); do dpkg -s $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	if [ -n "$$missing" ]; then \
	  echo "installing Debian packages:$$missing"; \
	  SUDO=$$( [ "$$(id -u)" = 0 ] || echo sudo ); \
	  $$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq $$missing; \
	fi

venv: $(VENV)/.installed
$(VENV)/.installed: tests/requirements.txt
	python3 -m venv $(VENV)
	$(VENV)/bin/pip install -q --upgrade pip
	$(VENV)/bin/pip install -q -r tests/requirements.txt
	touch $@

build: deps
	$(CARGO) build --release --workspace

# Builds every FMU in release and writes target/fmu/<ModelIdentifier>.fmu.
fmus: deps
	# --all-targets resolves the dependencies' features as `cargo test` does (with the
	# dev-dependencies), so make test compiles them once, not twice.
	$(CARGO) build --release --workspace --all-targets
	target/release/fmu-pack --output target/fmu $(foreach c,$(FMU_CRATES),target/release/lib$(c).so)

test-rust: deps
	$(CARGO) test --release --workspace

# The `cosim` Python package (fmu/cosim_py: PyO3 and maturin), built and installed into the venv.
python-package: venv fmus
	$(VENV)/bin/maturin build --release --quiet -m fmu/cosim_py/Cargo.toml -o target/wheels
	$(VENV)/bin/pip install -q --force-reinstall --no-deps target/wheels/cosim-*.whl

test-python: venv fmus python-package
	$(PY) -m pytest -q tests

test: test-rust test-python

demo: venv fmus python-package
	mkdir -p results
	$(PY) examples/demo.py --output results

# Debian packages only the benchmarks need; installed only when missing.
bench-deps:
	@missing=""; for p in $(BENCH_APT_PACKAGES); do dpkg -s $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	if [ -n "$$missing" ]; then \
	  echo "installing Debian packages:$$missing"; \
	  SUDO=$$( [ "$$(id -u)" = 0 ] || echo sudo ); \
	  $$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq $$missing; \
	fi

bench: venv fmus python-package bench-deps
	$(CARGO) bench --workspace
	$(CARGO) run --release -p cvode-bench
	$(PY) tests/bench/elbow_scipy.py --no-cargo
	$(PY) tests/bench/bench_chain.py
	$(PY) tests/bench/elbow_loop.py --no-cargo
	$(PY) tests/bench/elbow_jumping.py
	$(PY) tests/bench/allocation_vs_opensim.py --no-cargo
	$(PY) tests/bench/sweep_vs_fmpy.py
	$(PY) tests/bench/allocator_dostep.py
	$(PY) tests/bench/arm_plant_vs_opensim.py
	$(PY) tests/bench/closed_loop_vs_cmc.py
	$(MAKE) fuzz

# Random calls into every FMU's C ABI (tests/fuzz/fmi2_fuzz.c: 1e6 per FMU, each FMU in a child
# process; FUZZ_ARGS="--seed N" repeats a run), then a valgrind memcheck of 3000 calls per FMU.
fuzz: fmus
	@missing=""; for p in valgrind unzip; do dpkg -s $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	if [ -n "$$missing" ]; then \
	  echo "installing Debian packages:$$missing"; \
	  SUDO=$$( [ "$$(id -u)" = 0 ] || echo sudo ); \
	  $$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq $$missing; \
	fi
	mkdir -p target/fuzz
	gcc -std=gnu11 -O2 -g -Wall -Wextra -Werror -Wno-format-truncation -o target/fuzz/fmi2_fuzz tests/fuzz/fmi2_fuzz.c -ldl -lm
	target/fuzz/fmi2_fuzz --calls 1000000 $(FUZZ_ARGS) target/fmu/*.fmu
	for f in target/fmu/*.fmu; do \
	  valgrind -q --error-exitcode=1 --leak-check=full \
	    target/fuzz/fmi2_fuzz --in-process --calls 3000 $(FUZZ_ARGS) $$f || exit 1; \
	done

clean:
	$(CARGO) clean
	rm -rf results $(VENV)
