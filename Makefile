# FS ABS FMI toolchain. `make` sets up what is missing, builds the FMUs and the
# SSP and runs the default job; `make test` runs the whole suite.
SHELL := /bin/bash
.DEFAULT_GOAL := all

PY      := .venv/bin/python
VENV    := .venv/.installed
EDITABLE := .venv/.co_sim-editable
BUILD   := build
APT_PACKAGES := libsundials-dev gcc-mingw-w64-x86-64 cmake xz-utils libtbb12
# fmusim and the FMU Compliance Checker (make importers, mk/importers.mk)
APT_PACKAGES += libxml2-dev libminizip-dev zlib1g-dev pkg-config g++
# what the test suite runs (valgrind, wine64, nm/readelf/objdump, the C compiler, venv), so nothing skips
APT_PACKAGES += valgrind wine64 binutils gcc python3-venv
# the C style check of make test (.clang-format; make format applies it)
APT_PACKAGES += clang-format
# headless Chromium for the sweep report test (tests/co_sim/test_sweep_report.py)
APT_PACKAGES += chromium chromium-driver
# the controller core cross-compiled for a Cortex-M4F and run under QEMU (make ecu, tests/c_units/test_ecu.py)
APT_PACKAGES += gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-system-arm
# The stamp names the package list, so adding a package re-runs the check.
APT_STAMP := $(BUILD)/.apt-ok-$(shell echo $(APT_PACKAGES) | md5sum | cut -c1-8)

# FMI 2.0 headers come from the installed fmpy wheel, never from the repo.
FMI_HEADERS = $(shell $(PY) -c 'import fmpy, os; print(os.path.join(os.path.dirname(fmpy.__file__), "c-code"))')

# CFLAGS_C (standard, optimisation, warnings) is shared with the tests' compile helper.
include mk/cflags.mk
CFLAGS_FMU = $(CFLAGS_C) -g0 -fvisibility=hidden -fPIC -I$(FMI_HEADERS) -Isrc/fmi
LDFLAGS_FMU = -shared -static-libgcc -Wl,--exclude-libs,ALL -Wl,--no-undefined -Wl,-z,defs
# glibc 2.17 (manylinux2014) is enough to load the Linux binaries: the libm functions newer glibc
# re-versioned are bound to their old symbols (src/fmi/compat/glibc_compat.c, tests/fmu/test_binaries.py).
GLIBC_COMPAT := src/fmi/compat/glibc_compat.c
GLIBC_WRAP  := $(foreach f,exp exp2 log log2 pow hypot,-Wl,--wrap=$(f))

# Every C file of ours, but the generated Burckhardt table, in one style (.clang-format).
C_FORMAT_FILES = $(filter-out src/plant_c/burckhardt_table.h,$(shell find src co_sim/csrc tests/c -name '*.[ch]' | sort))

FRAMEWORK_SRC := $(wildcard src/fmi/*.c)
FRAMEWORK_HDR := $(wildcard src/fmi/*.h)

.PHONY: all setup venv apt fmus ssp cloop default test lint format bench targets fuzz memcheck cross-check importers clean tire-compare

all: $(EDITABLE) fmus ssp cloop default

setup: venv apt

venv: $(VENV) $(EDITABLE)
$(VENV): requirements.txt
	@command -v python3 >/dev/null || { echo "make: python3 is missing: install python3 and python3-venv"; exit 1; }
	@test -x $(PY) || python3 -m venv .venv || { echo "make: cannot create .venv: install python3-venv"; exit 1; }
	$(PY) -m pip install --disable-pip-version-check -q -r requirements.txt
	@touch $@

# co_sim in editable mode, so that `python -m co_sim` works from any folder (a stamp of its own: an edit of
# pyproject.toml does not rebuild the FMUs)
$(EDITABLE): pyproject.toml $(VENV)
	$(PY) -m pip install --disable-pip-version-check -q --no-deps -e .
	@touch $@

apt: $(APT_STAMP)
$(APT_STAMP):
	@mkdir -p $(BUILD)
	@missing=""; for p in $(APT_PACKAGES); do dpkg -s $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	if [ -n "$$missing" ]; then \
	  if [ "$$(id -u)" = 0 ]; then \
	    echo "make: installing$$missing with apt-get"; \
	    (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $$missing) >$(BUILD)/apt.log 2>&1 \
	      || { echo "make: apt-get install$$missing failed, see $(BUILD)/apt.log"; exit 1; }; \
	  else echo "make: missing system packages:$$missing (run: sudo apt-get install$$missing)"; exit 1; fi; \
	fi
	@touch $@

include mk/sundials.mk
include mk/win64.mk
include mk/importers.mk

# ---- FMUs: one template, one instance per model ----------------------------
# $(1) model identifier, $(2) source folder, $(3) extra libraries, $(4) ship sources (yes/no)
define FMU_template
$(1)_SRC := $$(wildcard $(2)/*.c)
$(1)_HDR := $$(wildcard $(2)/*.h)
$(1)_RES := $$(wildcard $(2)/resources/*)
$(1)_DIR := $(BUILD)/$(1)/fmu

$(BUILD)/$(1)/$(1).so: $$($(1)_SRC) $$($(1)_HDR) $(FRAMEWORK_SRC) $(FRAMEWORK_HDR) $(GLIBC_COMPAT) $(VENV) $(APT_STAMP) $(call sundials_deps,$(3))
	@mkdir -p $$(@D)
	gcc $$(CFLAGS_FMU) $$(CFLAGS_$(1)) $(call sundials_cflags,$(3)) -I$(2) -o $$@ $(FRAMEWORK_SRC) $$($(1)_SRC) $(GLIBC_COMPAT) $(LDFLAGS_FMU) $(GLIBC_WRAP) $(3) -lm

$(BUILD)/$(1)/gen_md: $$($(1)_SRC) $$($(1)_HDR) $(FRAMEWORK_SRC) $(FRAMEWORK_HDR) src/fmi/tools/gen_md.c $(VENV) $(APT_STAMP) $(call sundials_deps,$(3))
	@mkdir -p $$(@D)
	gcc $$(filter-out -fvisibility=hidden,$$(CFLAGS_FMU)) $$(CFLAGS_$(1)) $(call sundials_cflags,$(3)) -I$(2) -o $$@ src/fmi/tools/gen_md.c $(FRAMEWORK_SRC) $$($(1)_SRC) $(3) -lm

$(BUILD)/$(1)/$(1).dll: $$($(1)_SRC) $$($(1)_HDR) $(FRAMEWORK_SRC) $(FRAMEWORK_HDR) $(VENV) $(APT_STAMP) $(call win64_deps,$(3))
	@mkdir -p $$(@D)
	$(WIN64_CC) $$(CFLAGS_W64) $(call win64_cflags,$(3)) -I$(2) -o $$@ $(FRAMEWORK_SRC) $$($(1)_SRC) $(LDFLAGS_W64) $(call win64_libs,$(3)) -lm

fmus/$(1).fmu: $(BUILD)/$(1)/$(1).so $(BUILD)/$(1)/$(1).dll $(BUILD)/$(1)/gen_md $$($(1)_RES) $$(wildcard src/fmi/tools/*.py) $$(wildcard $(2)/doc/*) co_sim/slave.py | $(EDITABLE)
	@rm -rf $$($(1)_DIR) && mkdir -p $$($(1)_DIR)/binaries/linux64 $$($(1)_DIR)/binaries/win64 fmus
	$(BUILD)/$(1)/gen_md $$($(1)_DIR)/modelDescription.xml
	cp $(BUILD)/$(1)/$(1).so $$($(1)_DIR)/binaries/linux64/
	cp $(BUILD)/$(1)/$(1).dll $$($(1)_DIR)/binaries/win64/
	@if [ -n "$$($(1)_RES)" ]; then mkdir -p $$($(1)_DIR)/resources && cp $$($(1)_RES) $$($(1)_DIR)/resources/; fi
	@if [ "$(4)" = yes ]; then mkdir -p $$($(1)_DIR)/sources && cp $(FRAMEWORK_SRC) $(FRAMEWORK_HDR) $$($(1)_SRC) $$($(1)_HDR) $$($(1)_DIR)/sources/; fi
	$(PY) src/fmi/tools/package_extras.py $(1) $$($(1)_DIR)
	$(PY) -m zipfile -c $$@.tmp $$($(1)_DIR)/* && mv $$@.tmp $$@
	@echo "built $$@"
endef

# CFLAGS_<model>: a model's own flags on top of CFLAGS_FMU (mk/cflags.mk)

# The Burckhardt surfaces: one CSV, shipped in the plant FMU's resources; the plant's C table and co_sim's
# are generated from it (committed: C builds need no Python, sweep workers no CSV; tests/co_sim/test_surfaces.py).
src/plant_c/burckhardt_table.h co_sim/burckhardt_table.py &: src/plant_c/resources/burckhardt_surfaces.csv \
  co_sim/surfaces.py | $(VENV)
	$(PY) -m co_sim.surfaces --c-header src/plant_c/burckhardt_table.h --py-module co_sim/burckhardt_table.py

$(eval $(call FMU_template,VehiclePlant,src/plant_c,$(SUNDIALS_LIBS),no))
$(eval $(call FMU_template,AbsController,src/controller_c,,yes))
$(eval $(call FMU_template,Driver,src/driver_c,,no))

FMUS := fmus/VehiclePlant.fmu fmus/AbsController.fmu fmus/Driver.fmu

fmus: $(FMUS)

# co_sim's compiled stepping loop, called through ctypes on the FMI functions fmpy loaded;
# no FP contraction, so that it computes exactly what the Python reference loop computes.
CLOOP := $(BUILD)/co_sim/libstep_loop.so
cloop: $(CLOOP)
$(CLOOP): $(wildcard co_sim/csrc/*.c) $(wildcard co_sim/csrc/*.h) $(VENV)
	@mkdir -p $(@D)
	gcc $(CFLAGS_FMU) -ffp-contract=off -o $@ $(filter %.c,$^) $(LDFLAGS_FMU) -lm

ssp: fmus/AbsSystem.ssp
fmus/AbsSystem.ssp: $(FMUS) $(wildcard co_sim/*.py) $(VENV)
	$(PY) -m co_sim build-ssp --out $@

default: fmus ssp cloop
	$(PY) -m co_sim default

test: $(EDITABLE) fmus ssp cloop
	$(PY) -m ruff check co_sim tests scenarios/tracks src/fmi/tools examples
	clang-format --dry-run --Werror $(C_FORMAT_FILES)
	$(PY) -m pytest -q tests
	@if [ -d $(IMPORTERS_SRC) ]; then $(MAKE) --no-print-directory importers; \
	else echo "make test: $(IMPORTERS_SRC) not found: fmusim and the FMU Compliance Checker not run (make importers)"; fi

lint: $(VENV) $(APT_STAMP)
	$(PY) -m ruff check co_sim tests scenarios/tracks src/fmi/tools examples
	clang-format --dry-run --Werror $(C_FORMAT_FILES)

# Rewrites the C files in the project's style (.clang-format).
format: $(APT_STAMP)
	clang-format -i $(C_FORMAT_FILES)

# issue 17: the float core for a Cortex-M4F: no double helpers, size, RAM, stack, QEMU replay against double
.PHONY: ecu
ecu: $(EDITABLE) fmus ssp cloop
	$(PY) tests/support/ecu_target.py --out $(BUILD)/ecu
	$(PY) tests/support/ecu_fmu.py

bench: fmus ssp cloop
	$(PY) -m co_sim.bench
	$(PY) tests/support/plant_bench.py --append-md BENCHMARKS.md
	$(PY) -m co_sim.bench_master

# The tyre models compared: MF 6.1, Burckhardt and NN fitted to synthetic TTC-layout runs of the R25B, each in the
# default stop and a dry->snow jump; table in out/tire_compare/compare.md.
TIRE_REF := src/plant_c/resources/Hoosier_18x7.5-10_R25B.tir
tire-compare: fmus ssp
	$(PY) -m co_sim tire synth --tir $(TIRE_REF) --out out/tire_compare/runs
	$(PY) -m co_sim tire compare out/tire_compare/runs/*.dat --out out/tire_compare --reference $(TIRE_REF)

# The FMUs in the layout of the fmi-cross-check rules, validated by fmpy.
cross-check: fmus
	$(PY) src/fmi/tools/package_extras.py cross-check --fmus fmus --out $(BUILD)/cross-check
	$(PY) -c 'import sys; from fmpy.cross_check.validate_vendor_repo import validate_test_fmu as v; import glob; \
	  p = [x for d in glob.glob("$(BUILD)/cross-check/fmus/2.0/cs/linux64/*/*/*") for x in v(d)]; print("\n".join(p) or "cross-check layout: no problems"); sys.exit(bool(p))'

# Long checks, not part of `make test`.
# The off-straight-line targets on the stability matrix; the table replaces the section "## Off the straight line (issue 10
# targets)" of BENCHMARKS.md (written also when a target is missed; then make reports the failure).
targets: fmus ssp cloop
	$(PY) -m co_sim targets --workers 2 --out out/targets --benchmarks BENCHMARKS.md

fuzz: fmus
	$(PY) tests/support/fuzz_run.py --sequences 10000
	$(PY) tests/support/file_fuzz.py --copies 10000

memcheck: fmus
	$(PY) tests/support/lifecycle.py --cycles 1000

clean:
	rm -rf $(BUILD) fmus/*.fmu fmus/*.ssp out
