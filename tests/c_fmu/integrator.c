/* A small FMI 2.0 Co-Simulation FMU written in C, so cosim is tested against an FMU that this
 * project's Rust export layer did not make.
 *
 * x' = k u, integrated exactly for the held input over each communication step;
 * y = x + d u (d = 0: no direct feedthrough). It counts its steps (Integer output `steps`),
 * reports y > 0 (Boolean output `positive`), and fails on purpose with status `fail_status` on
 * the first step that starts at or after `fail_time`, logging why through the variadic logger. */
#include <stdlib.h>
#include <string.h>
#include "fmi2_minimal.h"

/* The start value of input u and the GUID; build_fmu.py sets both to match the
 * modelDescription (each variant has its own GUID: importers cache FMUs by GUID). */
#ifndef FMU_GUID
#define FMU_GUID "{b6f7e3a2-6c1d-4d8e-9a57-0c3f1e2d4a10}"
#endif
#ifndef U_START
#define U_START 0.0
#endif

enum { VR_U = 0, VR_Y, VR_K, VR_X0, VR_D, VR_FAIL_TIME, VR_FAIL_STATUS, VR_STEPS, VR_POSITIVE,
       VR_LABEL, VR_N_IN, VR_B_IN };

typedef struct {
    fmi2CallbackFunctions callbacks;
    char *name;
    double u, x, k, x0, d, fail_time;
    int fail_status, steps, n_in, b_in;
    char label[64];
    int initialized;
    /* The computed outputs y and positive as last read (see variable()). */
    double y;
    int positive;
} Instance;

static void log_message(Instance *c, fmi2Status status, const char *category, const char *fmt,
                        double a, double b) {
    if (c->callbacks.logger)
        c->callbacks.logger(c->callbacks.componentEnvironment, c->name, status, category, fmt, a, b);
}

static double output_y(const Instance *c) { return c->x + c->d * c->u; }

FMI2_EXPORT const char *fmi2GetTypesPlatform(void) { return "default"; }
FMI2_EXPORT const char *fmi2GetVersion(void) { return "2.0"; }

FMI2_EXPORT fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid,
                                          fmi2String resources,
                                          const fmi2CallbackFunctions *callbacks,
                                          fmi2Boolean visible, fmi2Boolean logging_on) {
    (void)resources; (void)visible; (void)logging_on;
    if (type != fmi2CoSimulation || guid == NULL ||
        strcmp(guid, FMU_GUID) != 0) {
        if (callbacks && callbacks->logger)
            callbacks->logger(callbacks->componentEnvironment, name, fmi2Error, "logError",
                              "wrong FMU type or GUID '%s'", guid ? guid : "(null)");
        return NULL;
    }
    Instance *c = calloc(1, sizeof(Instance));
    if (!c) return NULL;
    c->callbacks = *callbacks;
    c->name = strdup(name ? name : "");
    c->u = U_START;
    c->k = 1.0; c->x0 = 0.0; c->d = 0.0; c->fail_time = 1e300; c->fail_status = fmi2Error;
    strcpy(c->label, "c");
    return c;
}

FMI2_EXPORT void fmi2FreeInstance(fmi2Component comp) {
    Instance *c = comp;
    if (!c) return;
    free(c->name);
    free(c);
}

FMI2_EXPORT fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n,
                                           const fmi2String cats[]) {
    (void)c; (void)on; (void)n; (void)cats;
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tol_defined, fmi2Real tol,
                                           fmi2Real start, fmi2Boolean stop_defined, fmi2Real stop) {
    (void)c; (void)tol_defined; (void)tol; (void)start; (void)stop_defined; (void)stop;
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2EnterInitializationMode(fmi2Component comp) {
    Instance *c = comp;
    c->x = c->x0;
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2ExitInitializationMode(fmi2Component comp) {
    Instance *c = comp;
    c->initialized = 1;
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }
FMI2_EXPORT fmi2Status fmi2Reset(fmi2Component comp) {
    Instance *c = comp;
    c->x = c->x0; c->steps = 0; c->initialized = 0;
    return fmi2OK;
}

/* Variable vr of the modelDescription: its type ('R', 'I', 'B' or 'S'; 0 for an unknown
 * reference), where it is stored, and whether fmi2Set may change it (the outputs and the step
 * count it may not). The computed outputs are evaluated into the instance first. */
typedef struct {
    char type;
    void *at;
    int settable;
} Variable;

static Variable variable(Instance *c, fmi2ValueReference vr) {
    switch (vr) {
    case VR_U: return (Variable){'R', &c->u, 1};
    case VR_Y:
        c->y = c->initialized ? output_y(c) : c->x0 + c->d * c->u;
        return (Variable){'R', &c->y, 0};
    case VR_K: return (Variable){'R', &c->k, 1};
    case VR_X0: return (Variable){'R', &c->x0, 1};
    case VR_D: return (Variable){'R', &c->d, 1};
    case VR_FAIL_TIME: return (Variable){'R', &c->fail_time, 1};
    case VR_FAIL_STATUS: return (Variable){'I', &c->fail_status, 1};
    case VR_STEPS: return (Variable){'I', &c->steps, 0};
    case VR_N_IN: return (Variable){'I', &c->n_in, 1};
    case VR_POSITIVE:
        c->positive = output_y(c) > 0.0;
        return (Variable){'B', &c->positive, 0};
    case VR_B_IN: return (Variable){'B', &c->b_in, 1};
    case VR_LABEL: return (Variable){'S', c->label, 1};
    default: return (Variable){0, NULL, 0};
    }
}

/* What fmi2GetReal, fmi2GetInteger and fmi2GetBoolean do: each variable of `type` copied into
 * value[] (`size` bytes each); fmi2Error at the first reference that is not one. */
static fmi2Status get(fmi2Component comp, const fmi2ValueReference vr[], size_t n, void *value,
                      char type, size_t size) {
    for (size_t i = 0; i < n; i++) {
        Variable v = variable(comp, vr[i]);
        if (v.type != type) return fmi2Error;
        memcpy((char *)value + i * size, v.at, size);
    }
    return fmi2OK;
}

/* What fmi2SetReal, fmi2SetInteger and fmi2SetBoolean do: value[] copied into each variable of
 * `type`; fmi2Error at the first reference that is not one or cannot be set. */
static fmi2Status set(fmi2Component comp, const fmi2ValueReference vr[], size_t n,
                      const void *value, char type, size_t size) {
    for (size_t i = 0; i < n; i++) {
        Variable v = variable(comp, vr[i]);
        if (v.type != type || !v.settable) return fmi2Error;
        memcpy(v.at, (const char *)value + i * size, size);
    }
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2GetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t n,
                                   fmi2Real value[]) {
    return get(comp, vr, n, value, 'R', sizeof *value);
}

FMI2_EXPORT fmi2Status fmi2GetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t n,
                                      fmi2Integer value[]) {
    return get(comp, vr, n, value, 'I', sizeof *value);
}

FMI2_EXPORT fmi2Status fmi2GetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t n,
                                      fmi2Boolean value[]) {
    return get(comp, vr, n, value, 'B', sizeof *value);
}

/* Strings are the one type not copied by value: the label is read in place and set by copy. */
FMI2_EXPORT fmi2Status fmi2GetString(fmi2Component comp, const fmi2ValueReference vr[], size_t n,
                                     fmi2String value[]) {
    for (size_t i = 0; i < n; i++) {
        Variable v = variable(comp, vr[i]);
        if (v.type != 'S') return fmi2Error;
        value[i] = v.at;
    }
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2SetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t n,
                                   const fmi2Real value[]) {
    return set(comp, vr, n, value, 'R', sizeof *value);
}

FMI2_EXPORT fmi2Status fmi2SetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t n,
                                      const fmi2Integer value[]) {
    return set(comp, vr, n, value, 'I', sizeof *value);
}

FMI2_EXPORT fmi2Status fmi2SetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t n,
                                      const fmi2Boolean value[]) {
    return set(comp, vr, n, value, 'B', sizeof *value);
}

FMI2_EXPORT fmi2Status fmi2SetString(fmi2Component comp, const fmi2ValueReference vr[], size_t n,
                                     const fmi2String value[]) {
    Instance *c = comp;
    for (size_t i = 0; i < n; i++) {
        Variable v = variable(c, vr[i]);
        if (v.type != 'S' || !v.settable) return fmi2Error;
        strncpy(v.at, value[i], sizeof c->label - 1);
    }
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2DoStep(fmi2Component comp, fmi2Real t, fmi2Real h, fmi2Boolean no_set) {
    Instance *c = comp;
    (void)no_set;
    if (t >= c->fail_time - 1e-9 * h) {
        log_message(c, (fmi2Status)c->fail_status, "logStatusError",
                    "failing on purpose in the step from t=%g (fail_time=%g)", t, c->fail_time);
        return (fmi2Status)c->fail_status;
    }
    c->x += c->k * c->u * h;
    c->steps += 1;
    return fmi2OK;
}

/* Not supported: FMU state, derivatives, asynchronous steps. */
FMI2_EXPORT fmi2Status fmi2GetFMUstate(fmi2Component c, void **s) { (void)c; (void)s; return fmi2Error; }
FMI2_EXPORT fmi2Status fmi2SetFMUstate(fmi2Component c, void *s) { (void)c; (void)s; return fmi2Error; }
FMI2_EXPORT fmi2Status fmi2FreeFMUstate(fmi2Component c, void **s) { (void)c; (void)s; return fmi2Error; }
FMI2_EXPORT fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, void *s, size_t *n) { (void)c; (void)s; (void)n; return fmi2Error; }
FMI2_EXPORT fmi2Status fmi2SerializeFMUstate(fmi2Component c, void *s, char b[], size_t n) { (void)c; (void)s; (void)b; (void)n; return fmi2Error; }
FMI2_EXPORT fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const char b[], size_t n, void **s) { (void)c; (void)b; (void)n; (void)s; return fmi2Error; }
FMI2_EXPORT fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference a[], size_t na, const fmi2ValueReference b[], size_t nb, const fmi2Real dv[], fmi2Real d[]) { (void)c; (void)a; (void)na; (void)b; (void)nb; (void)dv; (void)d; return fmi2Error; }
FMI2_EXPORT fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer o[], const fmi2Real v[]) { (void)c; (void)vr; (void)n; (void)o; (void)v; return fmi2Error; }
FMI2_EXPORT fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer o[], fmi2Real v[]) { (void)c; (void)vr; (void)n; (void)o; (void)v; return fmi2Error; }
FMI2_EXPORT fmi2Status fmi2CancelStep(fmi2Component c) { (void)c; return fmi2Error; }
FMI2_EXPORT fmi2Status fmi2GetStatus(fmi2Component c, fmi2StatusKind k, fmi2Status *v) { (void)c; (void)k; (void)v; return fmi2Discard; }
FMI2_EXPORT fmi2Status fmi2GetRealStatus(fmi2Component c, fmi2StatusKind k, fmi2Real *v) { (void)c; (void)k; (void)v; return fmi2Discard; }
FMI2_EXPORT fmi2Status fmi2GetIntegerStatus(fmi2Component c, fmi2StatusKind k, fmi2Integer *v) { (void)c; (void)k; (void)v; return fmi2Discard; }
FMI2_EXPORT fmi2Status fmi2GetBooleanStatus(fmi2Component c, fmi2StatusKind k, fmi2Boolean *v) { (void)c; (void)k; (void)v; return fmi2Discard; }
FMI2_EXPORT fmi2Status fmi2GetStringStatus(fmi2Component c, fmi2StatusKind k, fmi2String *v) { (void)c; (void)k; (void)v; return fmi2Discard; }
