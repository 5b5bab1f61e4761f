/* Linux x86_64 only: binds the libm functions that newer glibc versions
 * re-versioned (exp, log, pow and friends 2.29, hypot 2.35) to their original
 * GLIBC_2.2.5 symbols, so that the FMU loads on glibc 2.17 (the manylinux2014
 * baseline: RHEL 7, Ubuntu 20.04 and later). The link wraps every reference,
 * also those inside the static SUNDIALS libraries (-Wl,--wrap=NAME, see the
 * Makefile's GLIBC_WRAP); each __wrap_NAME calls NAME@GLIBC_2.2.5, which on
 * newer glibc is the same implementation behind the old errno wrapper. */
#if defined(__linux__) && defined(__x86_64__)
#include <math.h>

#define OLD_LIBM(name, proto, call)                     \
    __asm__(".symver " #name "," #name "@GLIBC_2.2.5"); \
    double __wrap_##name proto;                         \
    double __wrap_##name proto { return name call; }

OLD_LIBM(exp, (double x), (x))
OLD_LIBM(exp2, (double x), (x))
OLD_LIBM(log, (double x), (x))
OLD_LIBM(log2, (double x), (x))
OLD_LIBM(pow, (double x, double y), (x, y))
OLD_LIBM(hypot, (double x, double y), (x, y))
#else
typedef int glibc_compat_unused; /* not a glibc x86_64 build: nothing to bind */
#endif
