/* The host's command line (fmi2_host, fmi3_host: one source, the version is the adapter's).
 *
 *   fmiN_host LIBRARY fuzz SEED CASES [FIRST_CASE] [trace]
 *   fmiN_host LIBRARY run STEPS REPEAT
 *   fmiN_host LIBRARY registry
 *   fmi2_host LIBRARY threads THREADS LOOPS
 *   fmiN_host LIBRARY selftest-asan | selftest-ubsan
 *
 * LIBRARY is the FMU's binaries/<platform>/CablePlatform.so; the host is compiled against the
 * variables.h / variables.c of the same build. Each mode prints one JSON line on stdout; the
 * exit code is 0 when every check passed. The selftests commit a heap overflow / a signed
 * overflow on purpose, so a test can see that the sanitizers are really on. */
#define _POSIX_C_SOURCE 200809L
#include <errno.h>
#include <limits.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "host.h"

static long number(const char *text, const char *what) {
    char *end = NULL;
    errno = 0;
    const long long v = strtoll(text, &end, 10);
    if (errno || !end || *end || v < 0 || v > LONG_MAX) {
        fprintf(stderr, "%s: %s must be a non-negative integer, not '%s'\n", FMI.host, what,
                text);
        exit(2);
    }
    return (long)v;
}

static int usage(void) {
    const char *h = FMI.host;
    fprintf(stderr,
            "usage: %s LIBRARY fuzz SEED CASES [FIRST_CASE] [trace]\n"
            "       %s LIBRARY run STEPS REPEAT\n"
            "       %s LIBRARY registry\n"
            "%s%s%s"
            "       %s LIBRARY selftest-asan|selftest-ubsan\n",
            h, h, h, FMI.tracks_memory ? "       " : "", FMI.tracks_memory ? h : "",
            FMI.tracks_memory ? " LIBRARY threads THREADS LOOPS\n" : "", h);
    return 2;
}

static int selftest(const char *which) {
    volatile int index = 16;
    if (strcmp(which, "selftest-asan") == 0) {
        volatile size_t size = 16; /* unknown to the compiler: AddressSanitizer must catch it */
        char *p = (char *)malloc(size);
        if (!p) return 2;
        p[index] = 1; /* one past the end */
        printf("{\"mode\": \"selftest-asan\", \"value\": %d}\n", p[index]);
        free(p);
        return 0;
    }
    volatile int big = INT_MAX;
    const int sum = big + index; /* signed overflow */
    printf("{\"mode\": \"selftest-ubsan\", \"value\": %d}\n", sum);
    return 0;
}

int main(int argc, char **argv) {
    if (argc < 3) return usage();
    const char *mode = argv[2];
    if (strncmp(mode, "selftest-", 9) == 0) return selftest(mode);
    int rc;
    if (strcmp(mode, "fuzz") == 0 && (argc == 5 || argc == 6 || argc == 7)) {
        const long seed = number(argv[3], "SEED"), cases = number(argv[4], "CASES");
        const long first = argc >= 6 ? number(argv[5], "FIRST_CASE") : 0;
        const int trace = argc == 7 && strcmp(argv[6], "trace") == 0;
        fmi_load(argv[1]);
        rc = mode_fuzz((uint64_t)seed, first, cases, trace);
    } else if (strcmp(mode, "run") == 0 && argc == 5) {
        const long steps = number(argv[3], "STEPS"), repeat = number(argv[4], "REPEAT");
        fmi_load(argv[1]);
        rc = mode_run(steps, repeat);
    } else if (strcmp(mode, "registry") == 0 && argc == 3) {
        fmi_load(argv[1]);
        rc = mode_registry();
    } else if (strcmp(mode, "threads") == 0 && argc == 5 && FMI.tracks_memory) {
        const long threads = number(argv[3], "THREADS"), loops = number(argv[4], "LOOPS");
        fmi_load(argv[1]);
        rc = mode_threads((int)(threads > 64 ? 65 : threads), loops);
    } else {
        return usage();
    }
    fflush(stdout);
    host_close();
    return rc;
}
