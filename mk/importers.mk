# Independent importers (included by the Makefile): `make importers` builds the Modelica
# Association's fmusim (Reference-FMUs) and the FMU Compliance Checker with the FMI Library from the
# source archives in $(IMPORTERS_SRC) (see its README.md), once, under build/importers/, and runs both
# on every FMU (tests/importer_tools.py). `make test` calls it when that folder exists. Third-party
# code: unpacked and built under build/, never copied into the project.

IMPORTERS_SRC ?= ../shared/importers
IMP_DIR       := $(BUILD)/importers
REFFMUS_TGZ   := $(firstword $(wildcard $(IMPORTERS_SRC)/Reference-FMUs-*.tar.gz))
CHECKER_TGZ   := $(firstword $(wildcard $(IMPORTERS_SRC)/FMUComplianceChecker-*.tar.gz))
FMIL_TGZ      := $(firstword $(wildcard $(IMPORTERS_SRC)/fmi-library-*.tar.gz))
FMUSIM        := $(IMP_DIR)/fmusim
FMUCHECK      := $(IMP_DIR)/fmuCheck.linux64

# fmusim's CMake build would download zlib, libxml2 and CVODE; Debian's packages serve instead, and
# one compiler call builds it (-DSUN_COMM_NULL=NULL bridges its SUNDIALS 7 code to Debian's 6.4.1).
$(FMUSIM): $(REFFMUS_TGZ) | $(APT_STAMP)
	@test -f "$(REFFMUS_TGZ)" || { echo "make: no Reference-FMUs-*.tar.gz in $(IMPORTERS_SRC)"; exit 1; }
	@rm -rf $(IMP_DIR)/reference-fmus && mkdir -p $(IMP_DIR)/reference-fmus
	tar -xzf $(REFFMUS_TGZ) -C $(IMP_DIR)/reference-fmus --strip-components=1
	cd $(IMP_DIR)/reference-fmus/fmusim && gcc -O2 -w -I. -I../include $$(pkg-config --cflags libxml-2.0 minizip) \
	  '-DFMUSIM_VERSION="$(patsubst Reference-FMUs-%.tar.gz,%,$(notdir $(REFFMUS_TGZ)))"' -DSUN_COMM_NULL=NULL \
	  -o $(abspath $@).tmp *.c ../src/FMI.c ../src/FMI1.c ../src/FMI2.c ../src/FMI3.c \
	  ../src/structured_variable_name.yy.c ../src/structured_variable_name.tab.c \
	  $$(pkg-config --libs libxml-2.0 minizip) -lz -lsundials_cvode -lsundials_nvecserial \
	  -lsundials_sunlinsoldense -lsundials_sunmatrixdense -ldl -lm
	@mv $@.tmp $@

# The Checker's CMakeLists fetches FMIL with git in an ExternalProject: FMIL goes where that project
# expects its source (FMIL/), and the download and update steps are switched off; FMIL's tests are not built.
$(FMUCHECK): $(CHECKER_TGZ) $(FMIL_TGZ) | $(APT_STAMP)
	@test -f "$(CHECKER_TGZ)" -a -f "$(FMIL_TGZ)" || { echo "make: no FMUComplianceChecker-*.tar.gz or fmi-library-*.tar.gz in $(IMPORTERS_SRC)"; exit 1; }
	@rm -rf $(IMP_DIR)/checker && mkdir -p $(IMP_DIR)/checker/FMIL $(IMP_DIR)/checker/build
	tar -xzf $(CHECKER_TGZ) -C $(IMP_DIR)/checker --strip-components=1
	tar -xzf $(FMIL_TGZ) -C $(IMP_DIR)/checker/FMIL --strip-components=1
	sed -i -e 's|^\(\s*\)GIT_REPOSITORY .*|\1DOWNLOAD_COMMAND ""|' -e 's|^\(\s*\)GIT_TAG .*|\1UPDATE_COMMAND ""|' \
	  -e 's|-DFMILIB_BUILD_TESTS:BOOLEAN=ON|-DFMILIB_BUILD_TESTS:BOOLEAN=OFF|' $(IMP_DIR)/checker/CMakeLists.txt
	@echo "make: building the FMU Compliance Checker and FMIL (about 2 min, once), log in $(IMP_DIR)/checker-build.log"
	@cd $(IMP_DIR)/checker/build && { cmake .. -DCMAKE_BUILD_TYPE=Release && $(MAKE) -j2; } >$(abspath $(IMP_DIR))/checker-build.log 2>&1 \
	  || { echo "make: the Compliance Checker build failed, see $(IMP_DIR)/checker-build.log"; exit 1; }
	cp $(IMP_DIR)/checker/build/fmuCheck.linux64 $@

importers: fmus $(FMUSIM) $(FMUCHECK)
	$(PY) tests/importer_tools.py --fmusim $(FMUSIM) --fmucheck $(FMUCHECK) --fmus fmus --work $(IMP_DIR)/runs
