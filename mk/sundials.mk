# SUNDIALS for the plant (included by the Makefile). apt installs Debian's
# libsundials-dev, which fixes the version; its static libraries, however, are
# compiled without optimisation (-O0: every value goes through the stack), which
# cost the plant about a fifth of its step time. So the build fetches Debian's
# source package of exactly that version (the one the win64 DLLs are built from
# too), builds CVODE, the serial N_Vector and the dense matrix and solver with
# -O2 -fPIC once (about 5 s), and links those statically. build/sundials/
# (git-ignored) holds the result; a stamp file makes later builds reuse it.

SUNDIALS_DIR    := $(BUILD)/sundials
SUNDIALS_DL     := $(BUILD)/sundials-dl
SUNDIALS_DL_STAMP := $(SUNDIALS_DL)/.fetched
SUNDIALS_STAMP  := $(SUNDIALS_DIR)/.built-cvode-dense
SUNDIALS_LIBDIR := $(SUNDIALS_DIR)/lib
SUNDIALS_LIBS   := $(addprefix $(SUNDIALS_LIBDIR)/libsundials_,cvode.a nvecserial.a sunlinsoldense.a sunmatrixdense.a generic.a)
SUNDIALS_CFLAGS := -I$(SUNDIALS_DIR)/include
# Recursive: read when a recipe runs, i.e. after the apt step may have installed libsundials-dev.
SUNDIALS_VERSION = $(shell dpkg-query -W -f='$${source:Version}' libsundials-dev 2>/dev/null)

# Only what the plant links, static, double precision, 64-bit indices; no MPI,
# threads or third-party solvers, so the archives need nothing but libc and libm.
SUNDIALS_CMAKE_OPTS := -DCMAKE_BUILD_TYPE=Release -DCMAKE_C_FLAGS_RELEASE=-O2 \
  -DBUILD_SHARED_LIBS=OFF -DBUILD_STATIC_LIBS=ON -DBUILD_CVODE=ON -DBUILD_ARKODE=OFF -DBUILD_CVODES=OFF \
  -DBUILD_IDA=OFF -DBUILD_IDAS=OFF -DBUILD_KINSOL=OFF -DBUILD_NVECTOR_MANYVECTOR=OFF -DBUILD_FORTRAN_MODULE_INTERFACE=OFF \
  -DENABLE_MPI=OFF -DENABLE_OPENMP=OFF -DENABLE_PTHREAD=OFF -DENABLE_LAPACK=OFF -DENABLE_KLU=OFF \
  -DEXAMPLES_ENABLE_C=OFF -DEXAMPLES_ENABLE_CXX=OFF -DEXAMPLES_INSTALL=OFF -DSUNDIALS_TEST_UNITTESTS=OFF \
  -DSUNDIALS_INDEX_SIZE=64 -DSUNDIALS_PRECISION=double

# A deb-src entry mirroring the Debian entries apt already has (deb822 or one-line).
define SUNDIALS_ADD_DEB_SRC
if [ "$$(id -u)" != 0 ]; then \
  echo "make: apt has no deb-src entry for the SUNDIALS source; as root add one (see mk/sundials.mk) and run apt-get update"; exit 1; fi; \
for f in /etc/apt/sources.list.d/*.sources; do [ -f "$$f" ] && awk 'BEGIN{RS="";ORS="\n\n"} /URIs:[^\n]*debian/ && /Types:[^\n]*deb/ && !/deb-src/ {gsub(/Types:[^\n]*/,"Types: deb-src"); print}' "$$f"; done \
  > /etc/apt/sources.list.d/fs-abs-debian-src.sources; \
[ -s /etc/apt/sources.list.d/fs-abs-debian-src.sources ] || rm -f /etc/apt/sources.list.d/fs-abs-debian-src.sources; \
cat /etc/apt/sources.list /etc/apt/sources.list.d/*.list 2>/dev/null | awk '$$1=="deb" && /debian/ {$$1="deb-src"; print}' \
  > /etc/apt/sources.list.d/fs-abs-debian-src.list; \
[ -s /etc/apt/sources.list.d/fs-abs-debian-src.list ] || rm -f /etc/apt/sources.list.d/fs-abs-debian-src.list; \
echo "make: added a deb-src entry for Debian's archive (/etc/apt/sources.list.d/fs-abs-debian-src.*)"; \
apt-get update -qq >>$(SUNDIALS_DL)/fetch.log 2>&1
endef

$(SUNDIALS_DL_STAMP): | $(APT_STAMP)
	@test -n "$(SUNDIALS_VERSION)" || { echo "make: libsundials-dev is not installed"; exit 1; }
	@mkdir -p $(@D) && rm -f $(@D)/*.tar.*
	@echo "make: fetching the SUNDIALS $(SUNDIALS_VERSION) source package from Debian"
	@cd $(@D) && apt-get source --download-only -qq sundials=$(SUNDIALS_VERSION) >fetch.log 2>&1 \
	  || { cd $(CURDIR) && $(SUNDIALS_ADD_DEB_SRC) && cd $(@D) && \
	       apt-get source --download-only -qq sundials=$(SUNDIALS_VERSION) >>fetch.log 2>&1; } \
	  || { echo "make: apt-get source sundials=$(SUNDIALS_VERSION) failed, see $(SUNDIALS_DL)/fetch.log"; exit 1; }
	@ls $(@D)/sundials_*.orig.tar.* >/dev/null 2>&1 || { echo "make: no SUNDIALS orig tarball in $(@D)"; exit 1; }
	@touch $@

$(SUNDIALS_STAMP): $(SUNDIALS_DL_STAMP) | $(APT_STAMP)
	@rm -rf $(SUNDIALS_DIR) $(BUILD)/sundials-src $(BUILD)/sundials-build
	@mkdir -p $(BUILD)/sundials-src
	tar -xf $(firstword $(wildcard $(SUNDIALS_DL)/sundials_*.orig.tar.*)) -C $(BUILD)/sundials-src --strip-components=1
	@echo "make: building SUNDIALS $(SUNDIALS_VERSION) (CVODE, serial N_Vector, dense) with -O2, log in $(BUILD)/sundials-build.log"
	@cmake -S $(BUILD)/sundials-src -B $(BUILD)/sundials-build -DCMAKE_INSTALL_PREFIX=$(abspath $(SUNDIALS_DIR)) \
	  -DCMAKE_POSITION_INDEPENDENT_CODE=ON $(SUNDIALS_CMAKE_OPTS) >$(BUILD)/sundials-build.log 2>&1 \
	  && $(MAKE) --no-print-directory -C $(BUILD)/sundials-build -j2 install >>$(BUILD)/sundials-build.log 2>&1 \
	  || { echo "make: the SUNDIALS build failed, see $(BUILD)/sundials-build.log"; exit 1; }
	@for l in $(SUNDIALS_LIBS); do test -f $$l || { echo "make: $$l was not built"; exit 1; }; done
	@rm -rf $(BUILD)/sundials-src $(BUILD)/sundials-build
	@echo "SUNDIALS $(SUNDIALS_VERSION), -O2 -fPIC (gcc $$(gcc -dumpversion))" >$@

.PHONY: sundials
sundials: $(SUNDIALS_STAMP)

# Helpers for FMU_template, from a model's link libraries $(1): the headers and
# the stamp of the SUNDIALS build when the model links SUNDIALS.
sundials_cflags = $(if $(findstring libsundials_,$(1)),$(SUNDIALS_CFLAGS))
sundials_deps   = $(if $(findstring libsundials_,$(1)),$(SUNDIALS_STAMP))
