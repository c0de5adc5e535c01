/* The floor for benchmarks/master_overhead.py: a bare C co-simulation loop over one FMI 2.0
 * Co-Simulation FMU, no master at all. It dlopens the binary, instantiates, sets one Integer
 * and some Reals, initializes and calls fmi2DoStep STEPS times, reading some Reals after each
 * step (as the other cases read the platform position). It prints the wall and CPU seconds
 * from fmi2SetupExperiment to the last step (the FMU's initialization counts, as in the others).
 *
 * usage: bare_loop LIBRARY GUID STEPS H INT_VR INT_VALUE "REAL_VR=VALUE ..." "READ_VR ..." */
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "fmi2Functions.h"

#define MAX_VARS 64

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                   fmi2String category, fmi2String message, ...) {
    (void)env;
    (void)category;
    if (status >= fmi2Warning) fprintf(stderr, "bare_loop: %s: %s\n", name, message);
}

static void *symbol(void *lib, const char *name) {
    void *f = dlsym(lib, name);
    if (!f) {
        fprintf(stderr, "bare_loop: %s missing\n", name);
        exit(2);
    }
    return f;
}

static double seconds(struct timespec a, struct timespec b) {
    return (double)(b.tv_sec - a.tv_sec) + 1e-9 * (double)(b.tv_nsec - a.tv_nsec);
}

static size_t parse_list(const char *text, fmi2ValueReference *vr, double *value) {
    size_t n = 0;
    char *copy = strdup(text), *save = NULL;
    for (char *tok = strtok_r(copy, " ", &save); tok && n < MAX_VARS;
         tok = strtok_r(NULL, " ", &save), n++) {
        char *eq = strchr(tok, '=');
        vr[n] = (fmi2ValueReference)strtoul(tok, NULL, 10);
        if (value) value[n] = eq ? strtod(eq + 1, NULL) : 0.0;
    }
    free(copy);
    return n;
}

int main(int argc, char **argv) {
    if (argc != 9) {
        fprintf(stderr, "usage: bare_loop LIBRARY GUID STEPS H INT_VR INT_VALUE "
                        "\"REAL_VR=VALUE ...\" \"READ_VR ...\"\n");
        return 2;
    }
    void *lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        fprintf(stderr, "bare_loop: %s\n", dlerror());
        return 2;
    }
    fmi2InstantiateTYPE *instantiate = (fmi2InstantiateTYPE *)symbol(lib, "fmi2Instantiate");
    fmi2SetupExperimentTYPE *setup = (fmi2SetupExperimentTYPE *)symbol(lib, "fmi2SetupExperiment");
    fmi2EnterInitializationModeTYPE *enter =
        (fmi2EnterInitializationModeTYPE *)symbol(lib, "fmi2EnterInitializationMode");
    fmi2ExitInitializationModeTYPE *leave =
        (fmi2ExitInitializationModeTYPE *)symbol(lib, "fmi2ExitInitializationMode");
    fmi2SetIntegerTYPE *set_int = (fmi2SetIntegerTYPE *)symbol(lib, "fmi2SetInteger");
    fmi2SetRealTYPE *set_real = (fmi2SetRealTYPE *)symbol(lib, "fmi2SetReal");
    fmi2GetRealTYPE *get_real = (fmi2GetRealTYPE *)symbol(lib, "fmi2GetReal");
    fmi2DoStepTYPE *do_step = (fmi2DoStepTYPE *)symbol(lib, "fmi2DoStep");
    fmi2TerminateTYPE *terminate = (fmi2TerminateTYPE *)symbol(lib, "fmi2Terminate");
    fmi2FreeInstanceTYPE *free_instance = (fmi2FreeInstanceTYPE *)symbol(lib, "fmi2FreeInstance");

    long steps = strtol(argv[3], NULL, 10);
    double h = strtod(argv[4], NULL);
    fmi2ValueReference int_vr = (fmi2ValueReference)strtoul(argv[5], NULL, 10);
    fmi2Integer int_value = (fmi2Integer)strtol(argv[6], NULL, 10);
    fmi2ValueReference set_vr[MAX_VARS], read_vr[MAX_VARS];
    double set_value[MAX_VARS], read_value[MAX_VARS];
    size_t n_set = parse_list(argv[7], set_vr, set_value);
    size_t n_read = parse_list(argv[8], read_vr, NULL);

    const fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2Component c = instantiate("plant", fmi2CoSimulation, argv[2], "file:///nowhere/", &cb,
                                  fmi2False, fmi2False);
    if (!c) {
        fprintf(stderr, "bare_loop: fmi2Instantiate failed\n");
        return 1;
    }
    struct timespec t0, t1, c0, c1;
    clock_gettime(CLOCK_MONOTONIC, &t0);
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &c0);
    int bad = setup(c, fmi2False, 0.0, 0.0, fmi2True, (double)steps * h) > fmi2Warning ||
              set_int(c, &int_vr, 1, &int_value) > fmi2Warning ||
              set_real(c, set_vr, n_set, set_value) > fmi2Warning ||
              enter(c) > fmi2Warning || leave(c) > fmi2Warning;
    for (long k = 0; k < steps && !bad; k++) {
        bad = do_step(c, (double)k * h, h, fmi2True) > fmi2Warning ||
              get_real(c, read_vr, n_read, read_value) > fmi2Warning;
    }
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &c1);
    clock_gettime(CLOCK_MONOTONIC, &t1);
    if (bad) {
        fprintf(stderr, "bare_loop: an FMI call failed\n");
        return 1;
    }
    terminate(c);
    free_instance(c);
    printf("{\"seconds\": %.9f, \"cpu\": %.9f}\n", seconds(t0, t1), seconds(c0, c1));
    return 0;
}
