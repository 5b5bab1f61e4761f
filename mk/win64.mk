# win64 cross build (included by the Makefile): every FMU also carries
# binaries/win64/<Model>.dll, built with Debian's mingw-w64. SUNDIALS for the
# plant is built for win64 from the source package that mk/sundials.mk fetches,
# statically, once; it lives under build/win64/ (git-ignored) and a stamp file
# makes later builds reuse it.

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

$(SUNDIALS_W64_STAMP): $(SUNDIALS_DL_STAMP) | $(APT_STAMP)
	@rm -rf $(WIN64_DIR)/sundials-src $(WIN64_DIR)/sundials-build $(SUNDIALS_W64_PREFIX)
	@mkdir -p $(WIN64_DIR)/sundials-src
	@printf '%s\n' "$$WIN64_TOOLCHAIN_TEXT" >$(WIN64_TOOLCHAIN)
	tar -xf $(firstword $(wildcard $(SUNDIALS_DL)/sundials_*.orig.tar.*)) -C $(WIN64_DIR)/sundials-src --strip-components=1
	@echo "make: building SUNDIALS (CVODE, serial N_Vector, dense) for win64, log in $(WIN64_DIR)/sundials-build.log"
	@cmake -S $(WIN64_DIR)/sundials-src -B $(WIN64_DIR)/sundials-build -DCMAKE_TOOLCHAIN_FILE=$(abspath $(WIN64_TOOLCHAIN)) \
	  -DCMAKE_INSTALL_PREFIX=$(abspath $(SUNDIALS_W64_PREFIX)) $(SUNDIALS_CMAKE_OPTS) \
	  >$(WIN64_DIR)/sundials-build.log 2>&1 \
	  && $(MAKE) --no-print-directory -C $(WIN64_DIR)/sundials-build -j2 install >>$(WIN64_DIR)/sundials-build.log 2>&1 \
	  || { echo "make: the SUNDIALS win64 build failed, see $(WIN64_DIR)/sundials-build.log"; exit 1; }
	@for l in $(SUNDIALS_W64_LIBS); do test -f $$l || { echo "make: $$l was not built"; exit 1; }; done
	@rm -rf $(WIN64_DIR)/sundials-src $(WIN64_DIR)/sundials-build
	@echo "SUNDIALS $(SUNDIALS_VERSION) for win64 (mingw-w64 $$($(WIN64_CC) -dumpversion))" >$@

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
