/* A minimal FMI 2.0 co-simulation master, the same source for Linux (dlopen) and Windows
 * (LoadLibrary; compiled with mingw-w64 and run under Wine by tests/fmu_windows.rs):
 *
 *   fmu_host LIBRARY RESOURCE_URI GUID STEP_S INPUTS.csv OUTPUTS.csv OUT...
 *
 * INPUTS.csv: a header `t_s,<k><vr>,...` (k: r Real, i Integer, b Boolean; vr: the value
 * reference) and one row per step. Each row's inputs are set, then fmi2DoStep(t_s, STEP_S);
 * the outputs named by OUT... (as `r40`, `i52`) are written to OUTPUTS.csv, one row per step.
 * Every Real (STEP_S, t_s, the values) is the 16 hex digits of its IEEE 754 bits: no decimal
 * conversion of either C library stands between the two builds' numbers. */

#include <inttypes.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#ifdef _WIN32
#include <windows.h>
typedef HMODULE Library;
static Library open_library(const char *path) { return LoadLibraryA(path); }
static void *symbol(Library l, const char *name) { return (void *)GetProcAddress(l, name); }
static void close_library(Library l) { FreeLibrary(l); }
static void print_load_error(void) { fprintf(stderr, " (error %lu)", GetLastError()); }
#else
#include <dlfcn.h>
typedef void *Library;
static Library open_library(const char *path) { return dlopen(path, RTLD_NOW | RTLD_LOCAL); }
static void *symbol(Library l, const char *name) { return dlsym(l, name); }
static void close_library(Library l) { dlclose(l); }
static void print_load_error(void) { fprintf(stderr, " (%s)", dlerror()); }
#endif

#define MAX_VARS 128
#define MAX_LINE 16384

typedef void *Component;
typedef int Status;
typedef void (*Logger)(void *, const char *, Status, const char *, const char *, ...);
typedef struct {
    Logger logger;
    void *(*allocate)(size_t, size_t);
    void (*release)(void *);
    void (*step_finished)(void *, Status);
    void *environment;
} Callbacks;

typedef Component (*InstantiateFn)(const char *, int, const char *, const char *,
                                   const Callbacks *, int, int);
typedef Status (*SetupFn)(Component, int, double, double, int, double);
typedef Status (*ModeFn)(Component);
typedef Status (*DoStepFn)(Component, double, double, int);
typedef void (*FreeFn)(Component);
typedef Status (*RealFn)(Component, const unsigned *, size_t, double *);
typedef Status (*IntFn)(Component, const unsigned *, size_t, int *);

static void logger(void *env, const char *name, Status status, const char *category,
                   const char *format, ...) {
    va_list args;
    (void)env;
    fprintf(stderr, "[%s %d %s] ", name, status, category);
    va_start(args, format);
    vfprintf(stderr, format, args);
    va_end(args);
    fputc('\n', stderr);
}

/* A double from the hex digits of its bits, and back. */
static double real_of(const char *hex) {
    uint64_t bits = strtoull(hex, NULL, 16);
    double x;
    memcpy(&x, &bits, sizeof x);
    return x;
}

static void write_real(FILE *f, const char *sep, double x) {
    uint64_t bits;
    memcpy(&bits, &x, sizeof bits);
    fprintf(f, "%s%016" PRIx64, sep, bits);
}

typedef struct {
    char kind;
    unsigned vr;
} Var;

/* `r12` as (Real, 12); 0 on anything else. */
static int parse_var(const char *text, Var *v) {
    char *end;
    if (text[0] != 'r' && text[0] != 'i' && text[0] != 'b') return 0;
    v->kind = text[0];
    v->vr = (unsigned)strtoul(text + 1, &end, 10);
    return end != text + 1 && (*end == '\0' || *end == '\n' || *end == '\r');
}

static void *need(Library l, const char *name) {
    void *p = symbol(l, name);
    if (!p) {
        fprintf(stderr, "fmu_host: the library has no %s\n", name);
        exit(2);
    }
    return p;
}

#define CHECK(call)                                                       \
    do {                                                                  \
        Status s_ = (call);                                               \
        if (s_ > 1) {                                                     \
            fprintf(stderr, "fmu_host: %s returned %d\n", #call, s_);     \
            exit(3);                                                      \
        }                                                                 \
    } while (0)

int main(int argc, char **argv) {
    static char line[MAX_LINE];
    Var in[MAX_VARS], out[MAX_VARS];
    int n_in = 0, n_out = 0, steps = 0;
    Callbacks callbacks = {logger, calloc, free, NULL, NULL};
    if (argc < 8 || argc - 7 > MAX_VARS) {
        fprintf(stderr, "usage: fmu_host LIBRARY RESOURCE_URI GUID STEP_S IN.csv OUT.csv OUT...\n");
        return 2;
    }
    double step = real_of(argv[4]);
    for (int i = 7; i < argc; i++) {
        if (!parse_var(argv[i], &out[n_out++])) {
            fprintf(stderr, "fmu_host: output %s: not r/i/b and a value reference\n", argv[i]);
            return 2;
        }
    }
    /* binary: Windows writes no CR before each LF */
    FILE *fin = fopen(argv[5], "rb"), *fout = fopen(argv[6], "wb");
    if (!fin || !fout) {
        fprintf(stderr, "fmu_host: cannot open %s or %s\n", argv[5], argv[6]);
        return 2;
    }
    if (!fgets(line, sizeof line, fin)) return 2;
    for (char *tok = strtok(line, ","); tok; tok = strtok(NULL, ",")) {
        if (strcmp(tok, "t_s") == 0) continue;
        if (n_in == MAX_VARS || !parse_var(tok, &in[n_in++])) {
            fprintf(stderr, "fmu_host: input column %s: not r/i/b and a value reference\n", tok);
            return 2;
        }
    }

    Library lib = open_library(argv[1]);
    if (!lib) {
        fprintf(stderr, "fmu_host: cannot load %s", argv[1]);
        print_load_error();
        fputc('\n', stderr);
        return 2;
    }
    InstantiateFn instantiate = (InstantiateFn)need(lib, "fmi2Instantiate");
    SetupFn setup = (SetupFn)need(lib, "fmi2SetupExperiment");
    ModeFn enter = (ModeFn)need(lib, "fmi2EnterInitializationMode");
    ModeFn exit_init = (ModeFn)need(lib, "fmi2ExitInitializationMode");
    ModeFn terminate = (ModeFn)need(lib, "fmi2Terminate");
    DoStepFn do_step = (DoStepFn)need(lib, "fmi2DoStep");
    FreeFn free_instance = (FreeFn)need(lib, "fmi2FreeInstance");
    RealFn set_real = (RealFn)need(lib, "fmi2SetReal"), get_real = (RealFn)need(lib, "fmi2GetReal");
    IntFn set_int = (IntFn)need(lib, "fmi2SetInteger"), get_int = (IntFn)need(lib, "fmi2GetInteger");
    IntFn set_bool = (IntFn)need(lib, "fmi2SetBoolean"), get_bool = (IntFn)need(lib, "fmi2GetBoolean");

    Component c = instantiate("fmu_host", 1, argv[3], argv[2], &callbacks, 0, 0);
    if (!c) {
        fprintf(stderr, "fmu_host: fmi2Instantiate failed\n");
        return 3;
    }
    int initialised = 0;
    for (int i = 0; i < n_out; i++) fprintf(fout, "%s%c%u", i ? "," : "", out[i].kind, out[i].vr);
    fputc('\n', fout);
    while (fgets(line, sizeof line, fin)) {
        char *tok = strtok(line, ",");
        if (!tok) break;
        double t = real_of(tok);
        if (!initialised) {
            CHECK(setup(c, 0, 0.0, t, 0, 0.0));
            CHECK(enter(c));
            CHECK(exit_init(c));
            initialised = 1;
        }
        for (int i = 0; i < n_in; i++) {
            tok = strtok(NULL, ",");
            if (!tok) {
                fprintf(stderr, "fmu_host: row %d has %d of %d inputs\n", steps + 1, i, n_in);
                return 2;
            }
            if (in[i].kind == 'r') {
                double x = real_of(tok);
                CHECK(set_real(c, &in[i].vr, 1, &x));
            } else {
                int x = atoi(tok);
                CHECK((in[i].kind == 'i' ? set_int : set_bool)(c, &in[i].vr, 1, &x));
            }
        }
        CHECK(do_step(c, t, step, 1));
        for (int i = 0; i < n_out; i++) {
            if (out[i].kind == 'r') {
                double x;
                CHECK(get_real(c, &out[i].vr, 1, &x));
                write_real(fout, i ? "," : "", x);
            } else {
                int x;
                CHECK((out[i].kind == 'i' ? get_int : get_bool)(c, &out[i].vr, 1, &x));
                fprintf(fout, "%s%d", i ? "," : "", x);
            }
        }
        fputc('\n', fout);
        steps++;
    }
    CHECK(terminate(c));
    free_instance(c);
    close_library(lib);
    fclose(fin);
    fclose(fout);
    printf("fmu_host: %d steps, %d inputs, %d outputs\n", steps, n_in, n_out);
    return 0;
}
