# win64 cross build (included by the Makefile): every FMU also carries
# binaries/win64/<Model>.dll, built with Debian's mingw-w64. SUNDIALS for the
# plant is built from Debian's source package of the same version as the
# installed libsundials-dev, statically, once; it lives under build/win64/
# (git-ignored) and a stamp file makes later builds reuse it.

WIN64_CC      ?= x86_64-w64-mingw32-gcc
WIN64_OBJDUMP ?= x86_64-w64-mingw32-objdump
WIN64_DIR     := $(BUILD)/win64

# Same warnings as the Linux build. No -fPIC (PE code is relocated by the loader).
# mingw's C99 stdio (%zu, %lld, inf/nan, correctly rounded %g like glibc) instead of
# msvcrt's; it is linked in statically, so the DLL still imports only system DLLs.
CFLAGS_W64  = $(filter-out -fPIC,$(CFLAGS_FMU)) -D__USE_MINGW_ANSI_STDIO=1
# -static: libgcc (and libwinpthread, if pulled in) linked in, no MinGW DLL needed at run time;
# -s: no COFF symbol table (halves the DLL; exports are unaffected).
LDFLAGS_W64 = -shared -s -static -static-libgcc -Wl,--exclude-libs,ALL -Wl,--no-undefined

# ---- SUNDIALS for mingw-w64 -------------------------------------------------
# Recursive: read when a recipe runs, i.e. after the apt step may have installed libsundials-dev.
SUNDIALS_W64_VERSION = $(shell dpkg-query -W -f='$${source:Version}' libsundials-dev 2>/dev/null)
SUNDIALS_W64_PREFIX  := $(WIN64_DIR)/sundials
SUNDIALS_W64_STAMP   := $(SUNDIALS_W64_PREFIX)/.built-cvode-dense
SUNDIALS_W64_LIBS    := $(addprefix $(SUNDIALS_W64_PREFIX)/lib/libsundials_,cvode.a nvecserial.a sunlinsoldense.a sunmatrixdense.a generic.a)
SUNDIALS_W64_CFLAGS  := -I$(SUNDIALS_W64_PREFIX)/include
WIN64_TOOLCHAIN      := $(WIN64_DIR)/mingw-w64.cmake

define WIN64_TOOLCHAIN_TEXT
set(CMAKE_SYSTEM_NAME Windows)
set(CMAKE_SYSTEM_PROCESSOR x86_64)
set(CMAKE_C_COMPILER $(WIN64_CC))
set(CMAKE_AR x86_64-w64-mingw32-ar)
set(CMAKE_RANLIB x86_64-w64-mingw32-ranlib)
set(CMAKE_RC_COMPILER x86_64-w64-mingw32-windres)
set(CMAKE_FIND_ROOT_PATH /usr/x86_64-w64-mingw32)
set(CMAKE_FIND_ROOT_PATH_MODE_PROGRAM NEVER)
set(CMAKE_FIND_ROOT_PATH_MODE_LIBRARY ONLY)
set(CMAKE_FIND_ROOT_PATH_MODE_INCLUDE ONLY)
endef
export WIN64_TOOLCHAIN_TEXT

# A deb-src entry mirroring the Debian entries apt already has (deb822 or one-line).
define WIN64_ADD_DEB_SRC
if [ "$$(id -u)" != 0 ]; then \
  echo "make: apt has no deb-src entry for the SUNDIALS source; as root add one (see mk/win64.mk) and run apt-get update"; exit 1; fi; \
for f in /etc/apt/sources.list.d/*.sources; do [ -f "$$f" ] && awk 'BEGIN{RS="";ORS="\n\n"} /URIs:[^\n]*debian/ && /Types:[^\n]*deb/ && !/deb-src/ {gsub(/Types:[^\n]*/,"Types: deb-src"); print}' "$$f"; done \
  > /etc/apt/sources.list.d/fs-abs-debian-src.sources; \
[ -s /etc/apt/sources.list.d/fs-abs-debian-src.sources ] || rm -f /etc/apt/sources.list.d/fs-abs-debian-src.sources; \
cat /etc/apt/sources.list /etc/apt/sources.list.d/*.list 2>/dev/null | awk '$$1=="deb" && /debian/ {$$1="deb-src"; print}' \
  > /etc/apt/sources.list.d/fs-abs-debian-src.list; \
[ -s /etc/apt/sources.list.d/fs-abs-debian-src.list ] || rm -f /etc/apt/sources.list.d/fs-abs-debian-src.list; \
echo "make: added a deb-src entry for Debian's archive (/etc/apt/sources.list.d/fs-abs-debian-src.*)"; \
apt-get update -qq >>$(WIN64_DIR)/sundials-fetch.log 2>&1
endef

$(WIN64_DIR)/dl/.fetched: | $(APT_STAMP)
	@test -n "$(SUNDIALS_W64_VERSION)" || { echo "make: libsundials-dev is not installed"; exit 1; }
	@mkdir -p $(@D) && rm -f $(@D)/*.tar.*
	@echo "make: fetching the SUNDIALS $(SUNDIALS_W64_VERSION) source package from Debian"
	@cd $(@D) && apt-get source --download-only -qq sundials=$(SUNDIALS_W64_VERSION) >../sundials-fetch.log 2>&1 \
	  || { cd $(CURDIR) && $(WIN64_ADD_DEB_SRC) && cd $(@D) && \
	       apt-get source --download-only -qq sundials=$(SUNDIALS_W64_VERSION) >>../sundials-fetch.log 2>&1; } \
	  || { echo "make: apt-get source sundials=$(SUNDIALS_W64_VERSION) failed, see $(WIN64_DIR)/sundials-fetch.log"; exit 1; }
	@ls $(@D)/sundials_*.orig.tar.* >/dev/null 2>&1 || { echo "make: no SUNDIALS orig tarball in $(@D)"; exit 1; }
	@touch $@

$(SUNDIALS_W64_STAMP): $(WIN64_DIR)/dl/.fetched | $(APT_STAMP)
	@rm -rf $(WIN64_DIR)/sundials-src $(WIN64_DIR)/sundials-build $(SUNDIALS_W64_PREFIX)
	@mkdir -p $(WIN64_DIR)/sundials-src
	@printf '%s\n' "$$WIN64_TOOLCHAIN_TEXT" >$(WIN64_TOOLCHAIN)
	tar -xf $(firstword $(wildcard $(WIN64_DIR)/dl/sundials_*.orig.tar.*)) -C $(WIN64_DIR)/sundials-src --strip-components=1
	@echo "make: building SUNDIALS (CVODE, serial N_Vector, dense) for win64, log in $(WIN64_DIR)/sundials-build.log"
	@cmake -S $(WIN64_DIR)/sundials-src -B $(WIN64_DIR)/sundials-build -DCMAKE_TOOLCHAIN_FILE=$(abspath $(WIN64_TOOLCHAIN)) \
	  -DCMAKE_INSTALL_PREFIX=$(abspath $(SUNDIALS_W64_PREFIX)) -DCMAKE_BUILD_TYPE=Release -DCMAKE_C_FLAGS_RELEASE=-O2 \
	  -DBUILD_SHARED_LIBS=OFF -DBUILD_STATIC_LIBS=ON -DBUILD_CVODE=ON -DBUILD_ARKODE=OFF -DBUILD_CVODES=OFF \
	  -DBUILD_IDA=OFF -DBUILD_IDAS=OFF -DBUILD_KINSOL=OFF -DBUILD_NVECTOR_MANYVECTOR=OFF -DBUILD_FORTRAN_MODULE_INTERFACE=OFF \
	  -DENABLE_MPI=OFF -DENABLE_OPENMP=OFF -DENABLE_PTHREAD=OFF -DENABLE_LAPACK=OFF -DENABLE_KLU=OFF \
	  -DEXAMPLES_ENABLE_C=OFF -DEXAMPLES_ENABLE_CXX=OFF -DEXAMPLES_INSTALL=OFF -DSUNDIALS_TEST_UNITTESTS=OFF \
	  -DSUNDIALS_INDEX_SIZE=64 -DSUNDIALS_PRECISION=double >$(WIN64_DIR)/sundials-build.log 2>&1 \
	  && $(MAKE) --no-print-directory -C $(WIN64_DIR)/sundials-build -j2 install >>$(WIN64_DIR)/sundials-build.log 2>&1 \
	  || { echo "make: the SUNDIALS win64 build failed, see $(WIN64_DIR)/sundials-build.log"; exit 1; }
	@for l in $(SUNDIALS_W64_LIBS); do test -f $$l || { echo "make: $$l was not built"; exit 1; }; done
	@rm -rf $(WIN64_DIR)/sundials-src $(WIN64_DIR)/sundials-build
	@echo "SUNDIALS $(SUNDIALS_W64_VERSION) for win64 (mingw-w64 $$($(WIN64_CC) -dumpversion))" >$@

.PHONY: sundials-win64 win64-apt-recheck
win64-apt-recheck: ;
sundials-win64: $(SUNDIALS_W64_STAMP)

# Helpers for FMU_template, from a model's Linux link libraries $(1): the same
# SUNDIALS libraries built for win64, their headers, and the stamp they need.
win64_libs   = $(subst $(SUNDIALS_LIBDIR)/libsundials_,$(SUNDIALS_W64_PREFIX)/lib/libsundials_,$(1))
win64_cflags = $(if $(findstring libsundials_,$(1)),$(SUNDIALS_W64_CFLAGS))
win64_deps   = $(if $(findstring libsundials_,$(1)),$(SUNDIALS_W64_STAMP))

# A tree whose apt stamp predates the win64 build: check the package list again.
ifeq ($(shell command -v $(WIN64_CC) 2>/dev/null),)
$(APT_STAMP): win64-apt-recheck
endif
