/* A vehicle FMU for the tests of a plant FMU that fails (services/cli/tests/fmu_plant.rs):
 * it drives straight at 20 m/s and returns fmi2Error from the FAIL_AFTER-th step on, with a
 * log line. Value references: inputs 0-4 (four torques, steering), outputs 5-24 (see the
 * test's modelDescription). */
#include <stdlib.h>

typedef void (*logger_t)(void *, const char *, int, const char *, const char *, ...);
typedef struct {
    logger_t logger;
    void *allocate, *free, *step_finished, *env;
} callbacks_t;
typedef struct {
    callbacks_t cb;
    double t;
    int steps;
} inst_t;

void *fmi2Instantiate(const char *n, int type, const char *g, const char *r,
                      const callbacks_t *cb, int v, int l) {
    inst_t *i = calloc(1, sizeof *i);
    if (i) i->cb = *cb;
    return i;
}
void fmi2FreeInstance(void *c) { free(c); }
int fmi2SetupExperiment(void *c, int a, double b, double t0, int d, double e) { return 0; }
int fmi2EnterInitializationMode(void *c) { return 0; }
int fmi2ExitInitializationMode(void *c) { return 0; }
int fmi2Terminate(void *c) { return 0; }
int fmi2SetReal(void *c, const unsigned *vr, size_t n, const double *v) { return 0; }
int fmi2GetReal(void *c, const unsigned *vr, size_t n, double *v) {
    inst_t *i = c;
    for (size_t k = 0; k < n; k++) {
        unsigned r = vr[k];
        v[k] = r == 5 ? 20.0 * i->t : r == 8 ? 20.0 : r == 16 ? 20.0 * i->t
             : (r >= 17 && r <= 20) ? 20.0 / 0.3 : (r >= 21 && r <= 24) ? 4000.0 : 0.0;
    }
    return 0;
}
int fmi2DoStep(void *c, double t, double h, int x) {
    inst_t *i = c;
    if (++i->steps >= FAIL_AFTER) {
        i->cb.logger(i->cb.env, "v", 3, "logError", "tyre model diverged at step %d", i->steps);
        return 3;
    }
    i->t = t + h;
    return 0;
}
