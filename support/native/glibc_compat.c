/*
 * Linked into every compiled binary the project ships (FMUs, kernels), so that it needs no
 * glibc symbol version above GLIBC_2.28: the manylinux_2_28 baseline, i.e. it loads on any
 * Linux with glibc 2.28 or newer, whatever glibc it was built on.
 *
 * A newer glibc gave these functions new default versions (exp, log, pow in 2.29, hypot in
 * 2.35; pthread_once moved into libc in 2.34; arc4random is new in 2.36, used by a static
 * libstdc++'s std::random_device; __libc_single_threaded is new in 2.32, read by libstdc++'s
 * reference counts). Each is defined here, hidden, so that the binary's own references - and
 * those of a statically linked libstdc++ - bind to it instead of the new version; it calls the
 * old version (same implementation: the versions differ in error reporting only).
 * support/toolchain.py links this file; tests/test_portable.py checks the result.
 */
#include <limits.h> /* defines __GLIBC__ on glibc */

#if defined(__x86_64__) && defined(__GLIBC__) /* the versions below are x86_64's */

#include <pthread.h>
#include <sys/random.h>

#define HIDDEN __attribute__((visibility("hidden")))
#define OLD_VERSION(symbol, version) __asm__(".symver " #symbol "_old, " #symbol "@" version)

double exp_old(double);
double log_old(double);
double pow_old(double, double);
double hypot_old(double, double);
int pthread_once_old(pthread_once_t *, void (*)(void));
OLD_VERSION(exp, "GLIBC_2.2.5");
OLD_VERSION(log, "GLIBC_2.2.5");
OLD_VERSION(pow, "GLIBC_2.2.5");
OLD_VERSION(hypot, "GLIBC_2.2.5");
OLD_VERSION(pthread_once, "GLIBC_2.2.5");

HIDDEN double exp(double x) { return exp_old(x); }
HIDDEN double log(double x) { return log_old(x); }
HIDDEN double pow(double x, double y) { return pow_old(x, y); }
HIDDEN double hypot(double x, double y) { return hypot_old(x, y); }
HIDDEN int pthread_once(pthread_once_t *once, void (*init)(void))
{
    return pthread_once_old(once, init);
}

/* 0: "not known to be single-threaded", so reference counts always use atomics (correct in
 * every host) */
HIDDEN char __libc_single_threaded = 0;

HIDDEN unsigned int arc4random(void)
{
    unsigned int value = 0;
    if (getrandom(&value, sizeof value, 0) != (long)sizeof value) value = 0;
    return value;
}

#endif
