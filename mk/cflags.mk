# The C flags every build shares: the FMUs, gen_md and the compiled master loop (Makefile) and every
# program or library the tests compile (tests/support/fmu_build.py reads them with
# `make -s -f mk/cflags.mk print-CFLAGS_C`).
# -fno-math-errno: nothing reads errno after a libm call, and without it every sqrt carries
# a branch to the library for errno's sake (a few per cent of the plant's step time).
CFLAGS_C = -std=c99 -O2 -fno-math-errno -Wall -Wextra -Wpedantic -Werror

# the controller core compiles for a single-precision ECU too (make ecu): no silent float/double mixing
# (Linux build; mingw-w64's isfinite macro trips -Wfloat-conversion in the framework)
CFLAGS_AbsController := -Wdouble-promotion -Wfloat-conversion

# `make print-VAR` prints a variable's value (the tests read flags this way).
print-%:
	@echo '$($*)'
