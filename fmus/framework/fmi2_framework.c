/* A small FMI 2.0 implementation (Model Exchange and Co-Simulation) for the project's models.
 *
 * Written for powerassist, in the spirit of the Modelica Association's Reference-FMUs: a model
 * provides model.h (value references, sizes) and the callbacks below; this file provides every
 * fmi2 function. All variables are Reals, addressed by value reference = index.
 *
 * Model callbacks (in the model's model.c):
 *   void model_defaults(double *r);                 start values of every variable
 *   void model_evaluate(double t, double *r);       derivatives and outputs from states, inputs
 *   void model_indicators(double t, const double *r, double *z);   event indicators (NZ)
 *   int  model_event(double t, double *r);          state event update; 1 if states changed
 *   int  model_check(const double *r, const char **what);   0 if parameters are valid
 * With HAS_TIME_EVENTS defined in model.h, also:
 *   double model_next_time_event(double t, const double *r);  next time event after t, or -1
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "model_core.h"

typedef struct {
    double r[NR];
    double time;
    double z_prev[NZ > 0 ? NZ : 1];
    fmi2Type type;
    char name[128];
    const fmi2CallbackFunctions *cb;
    int initialized;
} Instance;

static void logmsg(Instance *c, fmi2Status s, const char *cat, const char *fmt, ...) {
    char buf[512];
    va_list ap;
    if (!c || !c->cb || !c->cb->logger) return;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    c->cb->logger(c->cb->componentEnvironment, c->name, s, cat, "%s", buf);
}


const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }
fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cats[]) {
    (void)c; (void)on; (void)n; (void)cats; return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String location,
                              const fmi2CallbackFunctions *cb, fmi2Boolean visible, fmi2Boolean logging) {
    Instance *c;
    (void)location; (void)visible; (void)logging;
    if (!guid || strcmp(guid, MODEL_GUID) != 0) {
        if (cb && cb->logger) cb->logger(cb->componentEnvironment, name, fmi2Error, "error",
                                         "fmi2Instantiate: wrong GUID %s (expected %s)", guid ? guid : "(null)", MODEL_GUID);
        return NULL;
    }
    c = (Instance *)calloc(1, sizeof(Instance));
    if (!c) return NULL;
    c->type = type;
    c->cb = cb;
    strncpy(c->name, name ? name : "instance", sizeof c->name - 1);
    model_defaults(c->r);
    return c;
}

void fmi2FreeInstance(fmi2Component c) { free(c); }

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDef, fmi2Real tol, fmi2Real start, fmi2Boolean stopDef, fmi2Real stop) {
    (void)tolDef; (void)tol; (void)stopDef; (void)stop;
    ((Instance *)c)->time = start;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Instance *i = (Instance *)c;
    const char *what = "";
    if (model_check(i->r, &what)) {
        logmsg(i, fmi2Error, "error", "invalid parameter: %s", what);
        return fmi2Error;
    }
    model_evaluate(i->time, i->r);
    if (NZ > 0) model_indicators(i->time, i->r, i->z_prev);
    i->initialized = 1;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c) {
    Instance *i = (Instance *)c;
    model_defaults(i->r);
    i->time = 0;
    i->initialized = 0;
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
    Instance *i = (Instance *)c;
    size_t k;
    if (i->initialized) model_evaluate(i->time, i->r);
    for (k = 0; k < n; k++) {
        if (vr[k] >= NR) { logmsg(i, fmi2Error, "error", "fmi2GetReal: unknown value reference %u", vr[k]); return fmi2Error; }
        v[k] = i->r[vr[k]];
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]) {
    Instance *i = (Instance *)c;
    size_t k;
    for (k = 0; k < n; k++) {
        if (vr[k] >= NR) { logmsg(i, fmi2Error, "error", "fmi2SetReal: unknown value reference %u", vr[k]); return fmi2Error; }
        i->r[vr[k]] = v[k];
    }
    return fmi2OK;
}

#define UNSUPPORTED(c, what) (logmsg((Instance *)(c), fmi2Error, "error", "%s is not supported", what), fmi2Error)
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]) { (void)vr; (void)v; return n ? UNSUPPORTED(c, "fmi2GetInteger") : fmi2OK; }
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]) { (void)vr; (void)v; return n ? UNSUPPORTED(c, "fmi2GetBoolean") : fmi2OK; }
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]) { (void)vr; (void)v; return n ? UNSUPPORTED(c, "fmi2GetString") : fmi2OK; }
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]) { (void)vr; (void)v; return n ? UNSUPPORTED(c, "fmi2SetInteger") : fmi2OK; }
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]) { (void)vr; (void)v; return n ? UNSUPPORTED(c, "fmi2SetBoolean") : fmi2OK; }
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]) { (void)vr; (void)v; return n ? UNSUPPORTED(c, "fmi2SetString") : fmi2OK; }

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) {
    Instance *copy = (Instance *)malloc(sizeof(Instance));
    if (!copy) return fmi2Error;
    memcpy(copy, c, sizeof(Instance));
    if (*s) free(*s);
    *s = copy;
    return fmi2OK;
}
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) {
    const fmi2CallbackFunctions *cb = ((Instance *)c)->cb;
    memcpy(c, s, sizeof(Instance));
    ((Instance *)c)->cb = cb;
    return fmi2OK;
}
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) { (void)c; free(*s); *s = NULL; return fmi2OK; }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n) { (void)c; (void)s; *n = sizeof(Instance); return fmi2OK; }
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n) { (void)c; if (n < sizeof(Instance)) return fmi2Error; memcpy(b, s, sizeof(Instance)); return fmi2OK; }
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s) {
    (void)c;
    if (n < sizeof(Instance)) return fmi2Error;
    *s = malloc(sizeof(Instance));
    if (!*s) return fmi2Error;
    memcpy(*s, b, sizeof(Instance));
    return fmi2OK;
}

/* Directional derivatives by central differences of model_evaluate (model_core.h). */
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown[], size_t nU,
                                        const fmi2ValueReference vKnown[], size_t nK, const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    Instance *i = (Instance *)c;
    core_directional(i->r, i->time, vUnknown, nU, vKnown, nK, dvKnown, dvUnknown);
    return fmi2OK;
}

/* ---- Model Exchange ---- */
fmi2Status fmi2EnterEventMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *e) {
    Instance *i = (Instance *)c;
    int next_defined;
    double next_time;
    int changed = core_event_update(i->r, i->time, i->z_prev, &next_defined, &next_time);
    e->newDiscreteStatesNeeded = fmi2False;
    e->terminateSimulation = fmi2False;
    e->nominalsOfContinuousStatesChanged = fmi2False;
    e->valuesOfContinuousStatesChanged = changed ? fmi2True : fmi2False;
    e->nextEventTimeDefined = next_defined ? fmi2True : fmi2False;
    e->nextEventTime = next_time;
    return fmi2OK;
}
fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSet, fmi2Boolean *enter, fmi2Boolean *term) {
    (void)c; (void)noSet; *enter = fmi2False; *term = fmi2False; return fmi2OK;
}
fmi2Status fmi2SetTime(fmi2Component c, fmi2Real t) { ((Instance *)c)->time = t; return fmi2OK; }
fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t n) {
    return core_set_states(((Instance *)c)->r, x, n) ? fmi2Error : fmi2OK;
}
fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real dx[], size_t n) {
    Instance *i = (Instance *)c;
    int bad = core_get_derivatives(i->r, i->time, dx, n);
    if (bad == -2) return fmi2Error;
    if (bad >= 0) { logmsg(i, fmi2Error, "error", "fmi2GetDerivatives: derivative %d is not finite", bad); return fmi2Error; }
    return fmi2OK;
}
fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real z[], size_t n) {
    Instance *i = (Instance *)c;
    if (n != NZ) return fmi2Error;
    if (NZ > 0) model_indicators(i->time, i->r, z);
    return fmi2OK;
}
fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t n) {
    return core_get_states(((Instance *)c)->r, x, n) ? fmi2Error : fmi2OK;
}
fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x[], size_t n) {
    size_t k; (void)c;
    for (k = 0; k < n; k++) x[k] = 1.0;
    return fmi2OK;
}

/* ---- Co-Simulation: RK4 substeps of at most CS_STEP, events at substep ends (model_core.h) ---- */
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t0, fmi2Real h, fmi2Boolean noSetPrior) {
    Instance *i = (Instance *)c;
    double t_fail = 0;
    int bad;
    (void)noSetPrior;
    i->time = t0;
    bad = core_do_step(i->r, &i->time, i->z_prev, h, &t_fail);
    if (bad >= 0) { logmsg(i, fmi2Error, "error", "fmi2DoStep: state %d is not finite at t = %g", bad, t_fail); return fmi2Error; }
    return fmi2OK;
}
fmi2Status fmi2CancelStep(fmi2Component c) { (void)c; return fmi2Error; }
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer o[], const fmi2Real v[]) { (void)vr; (void)o; (void)v; return n ? UNSUPPORTED(c, "fmi2SetRealInputDerivatives") : fmi2OK; }
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer o[], fmi2Real v[]) { (void)vr; (void)o; (void)v; return n ? UNSUPPORTED(c, "fmi2GetRealOutputDerivatives") : fmi2OK; }
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *v) { (void)c; (void)s; *v = fmi2OK; return fmi2OK; }
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *v) { (void)c; (void)s; *v = 0; return fmi2Discard; }
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *v) { (void)c; (void)s; *v = 0; return fmi2Discard; }
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *v) { (void)c; (void)s; *v = 0; return fmi2Discard; }
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *v) { (void)c; (void)s; *v = ""; return fmi2Discard; }
