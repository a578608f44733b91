/* A small FMI 2.0 implementation (Model Exchange and Co-Simulation) for the project's models.
 *
 * Written for powerassist, in the spirit of the Modelica Association's Reference-FMUs: a model
 * provides model.h (value references, sizes) and the callbacks below; this file provides every
 * fmi2 function. All variables are Reals, addressed by value reference = index. Strict as the
 * Reference FMUs: every function checks the instance's state (model_core.h) and refuses a call
 * out of order; fmi2SetReal refuses a variable outside its modes (fmu_variables.h, generated).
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
    int state; /* ST_* of model_core.h: the FMI 2.0 state machine */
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

/* The FMI 2.0 state machine (the Reference FMUs' fmi2Functions.c masks): 1 if the instance may
 * take the call fn now, else 0 with "fn: Illegal call sequence ..." logged. */
static int allowed(Instance *c, int mask, const char *fn) {
    char buf[320];
    if (c->state & mask) return 1;
    core_illegal_text(fn, c->state, mask, buf, sizeof buf);
    logmsg(c, fmi2Error, "error", "%s", buf);
    return 0;
}
#define REQUIRE(c, mask, fn) \
    do { \
        if (!(c) || !allowed((Instance *)(c), (mask), (fn))) return fmi2Error; \
    } while (0)
#define M_GET (ST_INITIALIZATION | ST_EVENT | ST_CONTINUOUS | ST_STEP | ST_TERMINATED)
#define M_SET (ST_INSTANTIATED | ST_INITIALIZATION | ST_EVENT | ST_CONTINUOUS | ST_STEP)
#define M_SET_DISCRETE (ST_INSTANTIATED | ST_INITIALIZATION | ST_EVENT | ST_STEP)
#define M_ME_EVAL (ST_INITIALIZATION | ST_EVENT | ST_CONTINUOUS | ST_TERMINATED)


const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }
fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cats[]) {
    (void)on; (void)n; (void)cats;
    REQUIRE(c, ST_ANY, "fmi2SetDebugLogging");
    return fmi2OK;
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
    c->state = ST_INSTANTIATED;
    return c;
}

void fmi2FreeInstance(fmi2Component c) { free(c); }

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDef, fmi2Real tol, fmi2Real start, fmi2Boolean stopDef, fmi2Real stop) {
    (void)tolDef; (void)tol; (void)stopDef; (void)stop;
    REQUIRE(c, ST_INSTANTIATED, "fmi2SetupExperiment");
    ((Instance *)c)->time = start;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    REQUIRE(c, ST_INSTANTIATED, "fmi2EnterInitializationMode");
    ((Instance *)c)->state = ST_INITIALIZATION;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Instance *i = (Instance *)c;
    const char *what = "";
    REQUIRE(c, ST_INITIALIZATION, "fmi2ExitInitializationMode");
    if (model_check(i->r, &what)) {
        logmsg(i, fmi2Error, "error", "invalid parameter: %s", what);
        return fmi2Error;
    }
    model_evaluate(i->time, i->r);
    if (NZ > 0) model_indicators(i->time, i->r, i->z_prev);
    i->initialized = 1;
    i->state = i->type == fmi2ModelExchange ? ST_EVENT : ST_STEP;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    REQUIRE(c, ST_EVENT | ST_CONTINUOUS | ST_STEP, "fmi2Terminate");
    ((Instance *)c)->state = ST_TERMINATED;
    return fmi2OK;
}
fmi2Status fmi2Reset(fmi2Component c) {
    Instance *i = (Instance *)c;
    REQUIRE(c, ST_ANY, "fmi2Reset");
    model_defaults(i->r);
    i->time = 0;
    i->initialized = 0;
    i->state = ST_INSTANTIATED;
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
    Instance *i = (Instance *)c;
    size_t k;
    REQUIRE(c, M_GET, "fmi2GetReal");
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
    char why[320];
    REQUIRE(c, M_SET, "fmi2SetReal");
    for (k = 0; k < n; k++) /* all or nothing: check every variable first */
        if (core_settable("fmi2SetReal", vr[k], i->state, i->type == fmi2ModelExchange, why, sizeof why)) {
            logmsg(i, fmi2Error, "error", "%s", why);
            return fmi2Error;
        }
    for (k = 0; k < n; k++) i->r[vr[k]] = v[k];
    return fmi2OK;
}

#define UNSUPPORTED(c, what) (logmsg((Instance *)(c), fmi2Error, "error", "%s is not supported", what), fmi2Error)
#define CHECKED(c, mask, fn) \
    if (!(c) || !allowed((Instance *)(c), (mask), (fn))) return fmi2Error
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]) { (void)vr; (void)v; CHECKED(c, M_GET, "fmi2GetInteger"); return n ? UNSUPPORTED(c, "fmi2GetInteger") : fmi2OK; }
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]) { (void)vr; (void)v; CHECKED(c, M_GET, "fmi2GetBoolean"); return n ? UNSUPPORTED(c, "fmi2GetBoolean") : fmi2OK; }
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]) { (void)vr; (void)v; CHECKED(c, M_GET, "fmi2GetString"); return n ? UNSUPPORTED(c, "fmi2GetString") : fmi2OK; }
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]) { (void)vr; (void)v; CHECKED(c, M_SET_DISCRETE, "fmi2SetInteger"); return n ? UNSUPPORTED(c, "fmi2SetInteger") : fmi2OK; }
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]) { (void)vr; (void)v; CHECKED(c, M_SET_DISCRETE, "fmi2SetBoolean"); return n ? UNSUPPORTED(c, "fmi2SetBoolean") : fmi2OK; }
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]) { (void)vr; (void)v; CHECKED(c, M_SET_DISCRETE, "fmi2SetString"); return n ? UNSUPPORTED(c, "fmi2SetString") : fmi2OK; }

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) {
    Instance *copy;
    REQUIRE(c, ST_ANY, "fmi2GetFMUstate");
    copy = (Instance *)malloc(sizeof(Instance));
    if (!copy) return fmi2Error;
    memcpy(copy, c, sizeof(Instance));
    if (*s) free(*s);
    *s = copy;
    return fmi2OK;
}
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) {
    const fmi2CallbackFunctions *cb;
    REQUIRE(c, ST_ANY, "fmi2SetFMUstate");
    if (!s) return fmi2Error;
    cb = ((Instance *)c)->cb;
    memcpy(c, s, sizeof(Instance)); /* the state machine's state too, as the Reference FMUs */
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
    size_t k;
    REQUIRE(c, M_GET, "fmi2GetDirectionalDerivative");
    for (k = 0; k < nU; k++) if (vUnknown[k] >= NR) { logmsg(i, fmi2Error, "error", "fmi2GetDirectionalDerivative: unknown value reference %u", vUnknown[k]); return fmi2Error; }
    for (k = 0; k < nK; k++) if (vKnown[k] >= NR) { logmsg(i, fmi2Error, "error", "fmi2GetDirectionalDerivative: unknown value reference %u", vKnown[k]); return fmi2Error; }
    core_directional(i->r, i->time, vUnknown, nU, vKnown, nK, dvKnown, dvUnknown);
    return fmi2OK;
}

/* ---- Model Exchange ---- */
fmi2Status fmi2EnterEventMode(fmi2Component c) {
    REQUIRE(c, ST_EVENT | ST_CONTINUOUS, "fmi2EnterEventMode");
    ((Instance *)c)->state = ST_EVENT;
    return fmi2OK;
}
fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *e) {
    Instance *i = (Instance *)c;
    int next_defined;
    double next_time;
    int changed;
    REQUIRE(c, ST_EVENT, "fmi2NewDiscreteStates");
    changed = core_event_update(i->r, i->time, i->z_prev, &next_defined, &next_time);
    e->newDiscreteStatesNeeded = fmi2False;
    e->terminateSimulation = fmi2False;
    e->nominalsOfContinuousStatesChanged = fmi2False;
    e->valuesOfContinuousStatesChanged = changed ? fmi2True : fmi2False;
    e->nextEventTimeDefined = next_defined ? fmi2True : fmi2False;
    e->nextEventTime = next_time;
    return fmi2OK;
}
fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) {
    REQUIRE(c, ST_EVENT, "fmi2EnterContinuousTimeMode");
    ((Instance *)c)->state = ST_CONTINUOUS;
    return fmi2OK;
}
fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSet, fmi2Boolean *enter, fmi2Boolean *term) {
    (void)noSet;
    REQUIRE(c, ST_CONTINUOUS, "fmi2CompletedIntegratorStep");
    *enter = fmi2False; *term = fmi2False; return fmi2OK;
}
fmi2Status fmi2SetTime(fmi2Component c, fmi2Real t) {
    REQUIRE(c, ST_EVENT | ST_CONTINUOUS, "fmi2SetTime");
    ((Instance *)c)->time = t;
    return fmi2OK;
}
fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t n) {
    REQUIRE(c, ST_CONTINUOUS, "fmi2SetContinuousStates");
    if (core_set_states(((Instance *)c)->r, x, n)) { logmsg((Instance *)c, fmi2Error, "error", "fmi2SetContinuousStates: %u states given, the model has %d", (unsigned)n, NX); return fmi2Error; }
    return fmi2OK;
}
fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real dx[], size_t n) {
    Instance *i = (Instance *)c;
    int bad;
    REQUIRE(c, ST_EVENT | ST_CONTINUOUS | ST_TERMINATED, "fmi2GetDerivatives");
    bad = core_get_derivatives(i->r, i->time, dx, n);
    if (bad == -2) return fmi2Error;
    if (bad >= 0) { logmsg(i, fmi2Error, "error", "fmi2GetDerivatives: derivative %d is not finite", bad); return fmi2Error; }
    return fmi2OK;
}
fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real z[], size_t n) {
    Instance *i = (Instance *)c;
    REQUIRE(c, M_ME_EVAL, "fmi2GetEventIndicators");
    if (n != NZ) return fmi2Error;
    if (NZ > 0) model_indicators(i->time, i->r, z);
    return fmi2OK;
}
fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t n) {
    REQUIRE(c, M_ME_EVAL, "fmi2GetContinuousStates");
    return core_get_states(((Instance *)c)->r, x, n) ? fmi2Error : fmi2OK;
}
fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x[], size_t n) {
    size_t k;
    REQUIRE(c, ST_INSTANTIATED | ST_EVENT | ST_CONTINUOUS | ST_TERMINATED, "fmi2GetNominalsOfContinuousStates");
    for (k = 0; k < n; k++) x[k] = 1.0;
    return fmi2OK;
}

/* ---- Co-Simulation: RK4 substeps of at most CS_STEP, events at substep ends (model_core.h) ---- */
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t0, fmi2Real h, fmi2Boolean noSetPrior) {
    Instance *i = (Instance *)c;
    double t_fail = 0;
    int bad;
    (void)noSetPrior;
    REQUIRE(c, ST_STEP, "fmi2DoStep");
    i->time = t0;
    bad = core_do_step(i->r, &i->time, i->z_prev, h, &t_fail);
    if (bad >= 0) { logmsg(i, fmi2Error, "error", "fmi2DoStep: state %d is not finite at t = %g", bad, t_fail); return fmi2Error; }
    return fmi2OK;
}
fmi2Status fmi2CancelStep(fmi2Component c) { REQUIRE(c, 0, "fmi2CancelStep"); return fmi2Error; } /* no step is ever in progress */
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer o[], const fmi2Real v[]) { (void)vr; (void)o; (void)v; CHECKED(c, ST_INSTANTIATED | ST_INITIALIZATION | ST_STEP, "fmi2SetRealInputDerivatives"); return n ? UNSUPPORTED(c, "fmi2SetRealInputDerivatives") : fmi2OK; }
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer o[], fmi2Real v[]) { (void)vr; (void)o; (void)v; CHECKED(c, ST_STEP | ST_TERMINATED, "fmi2GetRealOutputDerivatives"); return n ? UNSUPPORTED(c, "fmi2GetRealOutputDerivatives") : fmi2OK; }
#define M_STATUS (ST_STEP | ST_TERMINATED)
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *v) { (void)s; CHECKED(c, M_STATUS, "fmi2GetStatus"); *v = fmi2OK; return fmi2OK; }
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *v) { (void)s; CHECKED(c, M_STATUS, "fmi2GetRealStatus"); *v = 0; return fmi2Discard; }
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *v) { (void)s; CHECKED(c, M_STATUS, "fmi2GetIntegerStatus"); *v = 0; return fmi2Discard; }
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *v) { (void)s; CHECKED(c, M_STATUS, "fmi2GetBooleanStatus"); *v = 0; return fmi2Discard; }
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *v) { (void)s; CHECKED(c, M_STATUS, "fmi2GetStringStatus"); *v = ""; return fmi2Discard; }
