/* The host's version-free infrastructure: statuses, logging, loading symbols, the tracked
 * allocator. */
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "host.h"

#if defined(__SANITIZE_ADDRESS__)
#define HOST_ASAN 1
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
#define HOST_ASAN 1
#endif
#endif
#ifdef HOST_ASAN
#include <sanitizer/asan_interface.h>
#define POISON(p, n) ASAN_POISON_MEMORY_REGION((p), (n))
#define UNPOISON(p, n) ASAN_UNPOISON_MEMORY_REGION((p), (n))
#else
#define POISON(p, n) ((void)(p), (void)(n))
#define UNPOISON(p, n) ((void)(p), (void)(n))
#endif

const char *status_name(int status) {
    switch (status) {
        case ST_OK: return "ok";
        case ST_WARNING: return "warning";
        case ST_DISCARD: return "discard";
        case ST_ERROR: return "error";
        case ST_FATAL: return "fatal";
        case ST_PENDING: return FMI.version == 2 ? "pending" : "other";
        default: return "other";
    }
}

static void *library;
static const char *library_path;

void host_open(const char *path) {
    library = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    library_path = path;
    if (!library) {
        fprintf(stderr, "%s: cannot load %s: %s\n", FMI.host, path, dlerror());
        exit(2);
    }
}

void host_symbol(const char *name, void *dst, size_t size) {
    void *sym = dlsym(library, name);
    if (!sym || size != sizeof sym) {
        fprintf(stderr, "%s: %s does not export %s\n", FMI.host, library_path, name);
        exit(2);
    }
    /* dlsym returns an object pointer; copying its bytes is the portable way to a function
     * pointer (a cast is not ISO C) */
    memcpy(dst, &sym, sizeof sym);
}

void host_close(void) {
    if (library) dlclose(library);
    library = NULL;
}

/* ------------------------------------------------------------------ logging */

long host_logger_calls;

void log_count(LogEnv *e, int status, const char *text) {
    e->messages++;
    if (status >= ST_ERROR) e->errors++;
    if (text) snprintf(e->last, sizeof e->last, "%s", text); /* reads every byte (sanitizers) */
}

void log_show(int status, const char *who, const char *text, int loud) {
    char variable[32];
    snprintf(variable, sizeof variable, "FMI%d_HOST_LOG", FMI.version);
    if ((loud && status >= ST_WARNING) || getenv(variable))
        fprintf(stderr, "  [%s] %s: %s\n", status_name(status), who, text);
}

/* ------------------------------------------------------------------ tracked allocator */

typedef struct {
    void *p;
    size_t size;
    int freed;
} Block;

static Block *blocks;
static long n_blocks, cap_blocks, n_live, n_problems, fail_every, n_calls;
static char last_problem[160];

static void problem(const char *what, const void *p) {
    n_problems++;
    snprintf(last_problem, sizeof last_problem, "%s (%p)", what, p);
}

void alloc_inject_failures(long every) {
    fail_every = every;
    n_calls = 0;
}

void *alloc_tracked(size_t nobj, size_t size) {
    n_calls++;
    if (fail_every > 0 && n_calls % fail_every == 0) return NULL;
    if (nobj && size > (size_t)-1 / nobj) return NULL;
    void *p = calloc(nobj ? nobj : 1, size ? size : 1);
    if (!p) return NULL;
    if (n_blocks == cap_blocks) {
        cap_blocks = cap_blocks ? 2 * cap_blocks : 64;
        Block *grown = (Block *)realloc(blocks, (size_t)cap_blocks * sizeof *blocks);
        if (!grown) {
            fprintf(stderr, "%s: out of memory\n", FMI.host);
            exit(2);
        }
        blocks = grown;
    }
    blocks[n_blocks++] = (Block){p, nobj * size, 0};
    n_live++;
    return p;
}

void alloc_free_tracked(void *p) {
    if (!p) return;
    for (long k = n_blocks - 1; k >= 0; k--)
        if (blocks[k].p == p) {
            if (blocks[k].freed) {
                problem("the FMU freed a block twice", p);
                return;
            }
            blocks[k].freed = 1;
            n_live--;
            memset(p, 0xDD, blocks[k].size);
            POISON(p, blocks[k].size);
            return;
        }
    problem("the FMU freed a pointer it never allocated", p);
}

long alloc_live_blocks(void) { return n_live; }
long alloc_problems(void) { return n_problems; }
const char *alloc_last_problem(void) { return last_problem; }

void alloc_release_all(void) {
    for (long k = 0; k < n_blocks; k++) {
        UNPOISON(blocks[k].p, blocks[k].size);
        free(blocks[k].p);
    }
    n_blocks = 0;
    n_live = 0;
}

/* ------------------------------------------------------------------ kept blocks (threads) */

static pthread_mutex_t keep_lock = PTHREAD_MUTEX_INITIALIZER;
static void **kept;
static size_t n_kept, cap_kept;

void alloc_keep(void *p) {
    if (!p) return;
    pthread_mutex_lock(&keep_lock);
    if (n_kept == cap_kept) {
        cap_kept = cap_kept ? 2 * cap_kept : 256;
        void **grown = (void **)realloc(kept, cap_kept * sizeof *kept);
        if (!grown) abort();
        kept = grown;
    }
    kept[n_kept++] = p;
    pthread_mutex_unlock(&keep_lock);
}

void alloc_release_kept(void) {
    for (size_t n = 0; n < n_kept; n++) free(kept[n]);
    free(kept);
    kept = NULL;
    n_kept = cap_kept = 0;
}
