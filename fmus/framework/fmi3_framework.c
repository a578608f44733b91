/* A small FMI 3.0 implementation (Model Exchange and Co-Simulation) for the project's models.
 *
 * The FMI 3.0 twin of fmi2_framework.c, with the same model callbacks (model.h, model.c) and the
 * same version-independent parts (model_core.h). All variables are Float64, addressed by value
 * reference = index; event indicator k is the local variable with value reference NR + k (FMI 3
 * declares event indicators as variables) and the independent variable time has NR + NZ. The build (powerassist.fmus.build) writes the FMI 3.0
 * modelDescription.xml and buildDescription.xml from the model's FMI 2.0 description.
 * Functions for types and features the models do not have (integers, strings, clocks, ...)
 * exist and return fmi3Error with a log message, so every importer can load the binary.
 * Strict as the Reference FMUs: every function checks the instance's state (model_core.h) and
 * refuses a call out of order; fmi3SetFloat64 refuses a variable outside its modes.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "model_core.h"

typedef struct {
    double r[NR];
    double time;
    double z_prev[NZ > 0 ? NZ : 1];
    int model_exchange;
    char name[128];
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback log;
    int initialized;
    int state; /* ST_* of model_core.h: the FMI 3.0 state machine */
} Instance;

static void logmsg(Instance *c, fmi3Status s, const char *cat, const char *fmt, ...) {
    char buf[512];
    va_list ap;
    if (!c || !c->log) return;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    c->log(c->env, s, cat, buf);
}

/* The FMI 3.0 state machine (the Reference FMUs' fmi3Functions.c masks): 1 if the instance may
 * take the call fn now, else 0 with "fn: Illegal call sequence ..." logged. */
static int allowed(Instance *c, int mask, const char *fn) {
    char buf[320];
    if (c->state & mask) return 1;
    core_illegal_text(fn, c->state, mask, buf, sizeof buf);
    logmsg(c, fmi3Error, "error", "%s", buf);
    return 0;
}
#define REQUIRE(c, mask, fn) \
    do { \
        if (!(c) || !allowed((Instance *)(c), (mask), (fn))) return fmi3Error; \
    } while (0)
#define CHECKED(c, mask, fn) \
    if (!(c) || !allowed((Instance *)(c), (mask), (fn))) return fmi3Error
#define M_GET (ST_INSTANTIATED | ST_INITIALIZATION | ST_EVENT | ST_CONTINUOUS | ST_STEP | ST_TERMINATED)
#define M_SET (ST_INSTANTIATED | ST_INITIALIZATION | ST_EVENT | ST_CONTINUOUS | ST_STEP | ST_TERMINATED)
#define M_SET_DISCRETE (ST_INSTANTIATED | ST_INITIALIZATION | ST_EVENT | ST_STEP | ST_TERMINATED)
#define M_ME_EVAL (ST_INITIALIZATION | ST_EVENT | ST_CONTINUOUS | ST_TERMINATED)

const char *fmi3GetVersion(void) { return fmi3Version; }
fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean on, size_t n, const fmi3String cats[]) {
    (void)on; (void)n; (void)cats;
    REQUIRE(c, ST_ANY, "fmi3SetDebugLogging");
    return fmi3OK;
}

static Instance *instantiate(fmi3String name, fmi3String token, fmi3InstanceEnvironment env, fmi3LogMessageCallback log, int me) {
    Instance *c;
    if (!token || strcmp(token, MODEL_GUID) != 0) {
        if (log) {
            char buf[256];
            snprintf(buf, sizeof buf, "fmi3Instantiate: wrong instantiationToken %s (expected %s)", token ? token : "(null)", MODEL_GUID);
            log(env, fmi3Error, "error", buf);
        }
        return NULL;
    }
    c = (Instance *)calloc(1, sizeof(Instance));
    if (!c) return NULL;
    c->model_exchange = me;
    c->env = env;
    c->log = log;
    strncpy(c->name, name ? name : "instance", sizeof c->name - 1);
    model_defaults(c->r);
    c->state = ST_INSTANTIATED;
    return c;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String name, fmi3String token, fmi3String resources, fmi3Boolean visible,
                                          fmi3Boolean logging, fmi3InstanceEnvironment env, fmi3LogMessageCallback log) {
    (void)resources; (void)visible; (void)logging;
    return instantiate(name, token, env, log, 1);
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String name, fmi3String token, fmi3String resources, fmi3Boolean visible,
                                         fmi3Boolean logging, fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference required[], size_t nRequired, fmi3InstanceEnvironment env,
                                         fmi3LogMessageCallback log, fmi3IntermediateUpdateCallback update) {
    (void)resources; (void)visible; (void)logging; (void)earlyReturnAllowed; (void)required; (void)nRequired; (void)update;
    if (eventModeUsed) {
        if (log) log(env, fmi3Error, "error", "fmi3InstantiateCoSimulation: event mode is not supported");
        return NULL;
    }
    return instantiate(name, token, env, log, 0);
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String name, fmi3String token, fmi3String resources, fmi3Boolean visible,
                                               fmi3Boolean logging, fmi3InstanceEnvironment env, fmi3LogMessageCallback log,
                                               fmi3ClockUpdateCallback clockUpdate, fmi3LockPreemptionCallback lock,
                                               fmi3UnlockPreemptionCallback unlock) {
    (void)name; (void)token; (void)resources; (void)visible; (void)logging; (void)clockUpdate; (void)lock; (void)unlock;
    if (log) log(env, fmi3Error, "error", "fmi3InstantiateScheduledExecution: not supported");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance c) { free(c); }

fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean tolDef, fmi3Float64 tol, fmi3Float64 start, fmi3Boolean stopDef, fmi3Float64 stop) {
    (void)tolDef; (void)tol; (void)stopDef; (void)stop;
    REQUIRE(c, ST_INSTANTIATED, "fmi3EnterInitializationMode");
    ((Instance *)c)->time = start;
    ((Instance *)c)->state = ST_INITIALIZATION;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance c) {
    Instance *i = (Instance *)c;
    const char *what = "";
    REQUIRE(c, ST_INITIALIZATION, "fmi3ExitInitializationMode");
    if (model_check(i->r, &what)) {
        logmsg(i, fmi3Error, "error", "invalid parameter: %s", what);
        return fmi3Error;
    }
    model_evaluate(i->time, i->r);
    if (NZ > 0) model_indicators(i->time, i->r, i->z_prev);
    i->initialized = 1;
    /* Model Exchange: Event Mode right away (FMI 3.0); Co-Simulation (no event mode): Step Mode */
    i->state = i->model_exchange ? ST_EVENT : ST_STEP;
    return fmi3OK;
}

fmi3Status fmi3EnterEventMode(fmi3Instance c) {
    REQUIRE(c, ST_CONTINUOUS | ST_STEP, "fmi3EnterEventMode");
    ((Instance *)c)->state = ST_EVENT;
    return fmi3OK;
}
fmi3Status fmi3Terminate(fmi3Instance c) {
    REQUIRE(c, ST_EVENT | ST_CONTINUOUS | ST_STEP, "fmi3Terminate");
    ((Instance *)c)->state = ST_TERMINATED;
    return fmi3OK;
}
fmi3Status fmi3Reset(fmi3Instance c) {
    Instance *i = (Instance *)c;
    REQUIRE(c, ST_ANY, "fmi3Reset");
    model_defaults(i->r);
    i->time = 0;
    i->initialized = 0;
    i->state = ST_INSTANTIATED;
    return fmi3OK;
}

fmi3Status fmi3GetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 v[], size_t nv) {
    Instance *i = (Instance *)c;
    double z[NZ > 0 ? NZ : 1];
    size_t k;
    REQUIRE(c, M_GET, "fmi3GetFloat64");
    if (nv != nvr) { logmsg(i, fmi3Error, "error", "fmi3GetFloat64: %u values for %u value references (only scalars here)", (unsigned)nv, (unsigned)nvr); return fmi3Error; }
    if (i->initialized) model_evaluate(i->time, i->r);
    if (NZ > 0) model_indicators(i->time, i->r, z);
    for (k = 0; k < nvr; k++) {
        if (vr[k] < NR) v[k] = i->r[vr[k]];
        else if (vr[k] < NR + NZ) v[k] = z[vr[k] - NR];
        else if (vr[k] == NR + NZ) v[k] = i->time; /* the independent variable */
        else { logmsg(i, fmi3Error, "error", "fmi3GetFloat64: unknown value reference %u", vr[k]); return fmi3Error; }
    }
    return fmi3OK;
}

fmi3Status fmi3SetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Float64 v[], size_t nv) {
    Instance *i = (Instance *)c;
    size_t k;
    char why[320];
    REQUIRE(c, M_SET, "fmi3SetFloat64");
    if (nv != nvr) { logmsg(i, fmi3Error, "error", "fmi3SetFloat64: %u values for %u value references", (unsigned)nv, (unsigned)nvr); return fmi3Error; }
    for (k = 0; k < nvr; k++) /* all or nothing: check every variable first */
        if (core_settable("fmi3SetFloat64", vr[k], i->state, i->model_exchange, why, sizeof why)) {
            logmsg(i, fmi3Error, "error", "%s", why);
            return fmi3Error;
        }
    for (k = 0; k < nvr; k++) i->r[vr[k]] = v[k];
    return fmi3OK;
}

#define UNSUPPORTED(c, what) (logmsg((Instance *)(c), fmi3Error, "error", "%s is not supported (the model has Float64 variables only)", what), fmi3Error)
#define GETTER(NAME, T) fmi3Status NAME(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, T v[], size_t nv) { (void)vr; (void)v; (void)nv; CHECKED(c, M_GET, #NAME); return nvr ? UNSUPPORTED(c, #NAME) : fmi3OK; }
#define SETTER(NAME, T) fmi3Status NAME(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const T v[], size_t nv) { (void)vr; (void)v; (void)nv; CHECKED(c, M_SET_DISCRETE, #NAME); return nvr ? UNSUPPORTED(c, #NAME) : fmi3OK; }
GETTER(fmi3GetFloat32, fmi3Float32) GETTER(fmi3GetInt8, fmi3Int8) GETTER(fmi3GetUInt8, fmi3UInt8)
GETTER(fmi3GetInt16, fmi3Int16) GETTER(fmi3GetUInt16, fmi3UInt16) GETTER(fmi3GetInt32, fmi3Int32)
GETTER(fmi3GetUInt32, fmi3UInt32) GETTER(fmi3GetInt64, fmi3Int64) GETTER(fmi3GetUInt64, fmi3UInt64)
GETTER(fmi3GetBoolean, fmi3Boolean) GETTER(fmi3GetString, fmi3String)
SETTER(fmi3SetFloat32, fmi3Float32) SETTER(fmi3SetInt8, fmi3Int8) SETTER(fmi3SetUInt8, fmi3UInt8)
SETTER(fmi3SetInt16, fmi3Int16) SETTER(fmi3SetUInt16, fmi3UInt16) SETTER(fmi3SetInt32, fmi3Int32)
SETTER(fmi3SetUInt32, fmi3UInt32) SETTER(fmi3SetInt64, fmi3Int64) SETTER(fmi3SetUInt64, fmi3UInt64)
SETTER(fmi3SetBoolean, fmi3Boolean) SETTER(fmi3SetString, fmi3String)
fmi3Status fmi3GetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, size_t sizes[], fmi3Binary v[], size_t nv) {
    (void)vr; (void)sizes; (void)v; (void)nv; return nvr ? UNSUPPORTED(c, "fmi3GetBinary") : fmi3OK;
}
fmi3Status fmi3SetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const size_t sizes[], const fmi3Binary v[], size_t nv) {
    (void)vr; (void)sizes; (void)v; (void)nv; return nvr ? UNSUPPORTED(c, "fmi3SetBinary") : fmi3OK;
}
fmi3Status fmi3GetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Clock v[]) { (void)vr; (void)v; return nvr ? UNSUPPORTED(c, "fmi3GetClock") : fmi3OK; }
fmi3Status fmi3SetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Clock v[]) { (void)vr; (void)v; return nvr ? UNSUPPORTED(c, "fmi3SetClock") : fmi3OK; }

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance c, fmi3ValueReference vr, size_t *n) { (void)vr; (void)n; return UNSUPPORTED(c, "fmi3GetNumberOfVariableDependencies"); }
fmi3Status fmi3GetVariableDependencies(fmi3Instance c, fmi3ValueReference dep, size_t ei[], fmi3ValueReference ind[], size_t eii[], fmi3DependencyKind kinds[], size_t n) {
    (void)dep; (void)ei; (void)ind; (void)eii; (void)kinds; (void)n; return UNSUPPORTED(c, "fmi3GetVariableDependencies");
}

/* ---- FMU state: a copy of the instance (the logger and its environment stay the caller's) ---- */
fmi3Status fmi3GetFMUState(fmi3Instance c, fmi3FMUState *s) {
    Instance *copy;
    REQUIRE(c, ST_ANY, "fmi3GetFMUState");
    copy = (Instance *)malloc(sizeof(Instance));
    if (!copy) return fmi3Error;
    memcpy(copy, c, sizeof(Instance));
    if (*s) free(*s);
    *s = copy;
    return fmi3OK;
}
fmi3Status fmi3SetFMUState(fmi3Instance c, fmi3FMUState s) {
    Instance *i = (Instance *)c;
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback log;
    REQUIRE(c, ST_ANY, "fmi3SetFMUState");
    if (!s) return fmi3Error;
    env = i->env;
    log = i->log;
    memcpy(c, s, sizeof(Instance)); /* the state machine's state too, as the Reference FMUs */
    i->env = env;
    i->log = log;
    return fmi3OK;
}
fmi3Status fmi3FreeFMUState(fmi3Instance c, fmi3FMUState *s) { (void)c; free(*s); *s = NULL; return fmi3OK; }
fmi3Status fmi3SerializedFMUStateSize(fmi3Instance c, fmi3FMUState s, size_t *n) { (void)c; (void)s; *n = sizeof(Instance); return fmi3OK; }
fmi3Status fmi3SerializeFMUState(fmi3Instance c, fmi3FMUState s, fmi3Byte b[], size_t n) { (void)c; if (n < sizeof(Instance)) return fmi3Error; memcpy(b, s, sizeof(Instance)); return fmi3OK; }
fmi3Status fmi3DeserializeFMUState(fmi3Instance c, const fmi3Byte b[], size_t n, fmi3FMUState *s) {
    (void)c;
    if (n < sizeof(Instance)) return fmi3Error;
    *s = malloc(sizeof(Instance));
    if (!*s) return fmi3Error;
    memcpy(*s, b, sizeof(Instance));
    return fmi3OK;
}

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance c, const fmi3ValueReference unknowns[], size_t nU, const fmi3ValueReference knowns[], size_t nK,
                                        const fmi3Float64 seed[], size_t nSeed, fmi3Float64 sens[], size_t nSens) {
    Instance *i = (Instance *)c;
    size_t k;
    REQUIRE(c, ST_INITIALIZATION | ST_EVENT | ST_CONTINUOUS | ST_STEP | ST_TERMINATED, "fmi3GetDirectionalDerivative");
    if (nSeed != nK || nSens != nU) { logmsg(i, fmi3Error, "error", "fmi3GetDirectionalDerivative: nSeed/nSensitivity must equal nKnowns/nUnknowns"); return fmi3Error; }
    for (k = 0; k < nU; k++) if (unknowns[k] >= NR) { logmsg(i, fmi3Error, "error", "fmi3GetDirectionalDerivative: unknown value reference %u", unknowns[k]); return fmi3Error; }
    for (k = 0; k < nK; k++) if (knowns[k] >= NR) { logmsg(i, fmi3Error, "error", "fmi3GetDirectionalDerivative: unknown value reference %u", knowns[k]); return fmi3Error; }
    core_directional(i->r, i->time, unknowns, nU, knowns, nK, seed, sens);
    return fmi3OK;
}
fmi3Status fmi3GetAdjointDerivative(fmi3Instance c, const fmi3ValueReference unknowns[], size_t nU, const fmi3ValueReference knowns[], size_t nK,
                                    const fmi3Float64 seed[], size_t nSeed, fmi3Float64 sens[], size_t nSens) {
    (void)unknowns; (void)nU; (void)knowns; (void)nK; (void)seed; (void)nSeed; (void)sens; (void)nSens;
    return UNSUPPORTED(c, "fmi3GetAdjointDerivative");
}

fmi3Status fmi3EnterConfigurationMode(fmi3Instance c) { return UNSUPPORTED(c, "fmi3EnterConfigurationMode"); }
fmi3Status fmi3ExitConfigurationMode(fmi3Instance c) { return UNSUPPORTED(c, "fmi3ExitConfigurationMode"); }
fmi3Status fmi3GetIntervalDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Float64 iv[], fmi3IntervalQualifier q[]) { (void)vr; (void)n; (void)iv; (void)q; return UNSUPPORTED(c, "fmi3GetIntervalDecimal"); }
fmi3Status fmi3GetIntervalFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3UInt64 cnt[], fmi3UInt64 res[], fmi3IntervalQualifier q[]) { (void)vr; (void)n; (void)cnt; (void)res; (void)q; return UNSUPPORTED(c, "fmi3GetIntervalFraction"); }
fmi3Status fmi3GetShiftDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Float64 sh[]) { (void)vr; (void)n; (void)sh; return UNSUPPORTED(c, "fmi3GetShiftDecimal"); }
fmi3Status fmi3GetShiftFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3UInt64 cnt[], fmi3UInt64 res[]) { (void)vr; (void)n; (void)cnt; (void)res; return UNSUPPORTED(c, "fmi3GetShiftFraction"); }
fmi3Status fmi3SetIntervalDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Float64 iv[]) { (void)vr; (void)n; (void)iv; return UNSUPPORTED(c, "fmi3SetIntervalDecimal"); }
fmi3Status fmi3SetIntervalFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3UInt64 cnt[], const fmi3UInt64 res[]) { (void)vr; (void)n; (void)cnt; (void)res; return UNSUPPORTED(c, "fmi3SetIntervalFraction"); }
fmi3Status fmi3SetShiftDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Float64 sh[]) { (void)vr; (void)n; (void)sh; return UNSUPPORTED(c, "fmi3SetShiftDecimal"); }
fmi3Status fmi3SetShiftFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3UInt64 cnt[], const fmi3UInt64 res[]) { (void)vr; (void)n; (void)cnt; (void)res; return UNSUPPORTED(c, "fmi3SetShiftFraction"); }
fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance c) { (void)c; return fmi3OK; }

/* ---- Model Exchange ---- */
fmi3Status fmi3UpdateDiscreteStates(fmi3Instance c, fmi3Boolean *needUpdate, fmi3Boolean *terminate, fmi3Boolean *nominalsChanged,
                                    fmi3Boolean *valuesChanged, fmi3Boolean *nextDefined, fmi3Float64 *nextTime) {
    Instance *i = (Instance *)c;
    int next_defined;
    int changed;
    REQUIRE(c, ST_EVENT, "fmi3UpdateDiscreteStates");
    changed = core_event_update(i->r, i->time, i->z_prev, &next_defined, nextTime);
    *needUpdate = fmi3False;
    *terminate = fmi3False;
    *nominalsChanged = fmi3False;
    *valuesChanged = changed ? fmi3True : fmi3False;
    *nextDefined = next_defined ? fmi3True : fmi3False;
    return fmi3OK;
}
fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance c) {
    REQUIRE(c, ST_EVENT, "fmi3EnterContinuousTimeMode");
    ((Instance *)c)->state = ST_CONTINUOUS;
    return fmi3OK;
}
fmi3Status fmi3CompletedIntegratorStep(fmi3Instance c, fmi3Boolean noSet, fmi3Boolean *enter, fmi3Boolean *term) {
    (void)noSet;
    REQUIRE(c, ST_CONTINUOUS, "fmi3CompletedIntegratorStep");
    *enter = fmi3False; *term = fmi3False; return fmi3OK;
}
fmi3Status fmi3SetTime(fmi3Instance c, fmi3Float64 t) {
    REQUIRE(c, ST_EVENT | ST_CONTINUOUS, "fmi3SetTime");
    ((Instance *)c)->time = t;
    return fmi3OK;
}
fmi3Status fmi3SetContinuousStates(fmi3Instance c, const fmi3Float64 x[], size_t n) {
    Instance *i = (Instance *)c;
    REQUIRE(c, ST_CONTINUOUS, "fmi3SetContinuousStates");
    if (core_set_states(i->r, x, n)) { logmsg(i, fmi3Error, "error", "fmi3SetContinuousStates: %u states given, the model has %d", (unsigned)n, NX); return fmi3Error; }
    return fmi3OK;
}
fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance c, fmi3Float64 dx[], size_t n) {
    Instance *i = (Instance *)c;
    int bad;
    REQUIRE(c, M_ME_EVAL, "fmi3GetContinuousStateDerivatives");
    bad = core_get_derivatives(i->r, i->time, dx, n);
    if (bad == -2) return fmi3Error;
    if (bad >= 0) { logmsg(i, fmi3Error, "error", "fmi3GetContinuousStateDerivatives: derivative %d is not finite", bad); return fmi3Error; }
    return fmi3OK;
}
fmi3Status fmi3GetEventIndicators(fmi3Instance c, fmi3Float64 z[], size_t n) {
    Instance *i = (Instance *)c;
    REQUIRE(c, M_ME_EVAL, "fmi3GetEventIndicators");
    if (n != NZ) return fmi3Error;
    if (NZ > 0) model_indicators(i->time, i->r, z);
    return fmi3OK;
}
fmi3Status fmi3GetContinuousStates(fmi3Instance c, fmi3Float64 x[], size_t n) {
    REQUIRE(c, M_ME_EVAL, "fmi3GetContinuousStates");
    return core_get_states(((Instance *)c)->r, x, n) ? fmi3Error : fmi3OK;
}
fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance c, fmi3Float64 x[], size_t n) {
    size_t k;
    REQUIRE(c, M_ME_EVAL, "fmi3GetNominalsOfContinuousStates");
    for (k = 0; k < n; k++) x[k] = 1.0;
    return fmi3OK;
}
fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance c, size_t *n) { (void)c; *n = NZ; return fmi3OK; }
fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance c, size_t *n) { (void)c; *n = NX; return fmi3OK; }

/* ---- Co-Simulation (model_core.h): RK4 substeps of at most CS_STEP, events at substep ends ---- */
fmi3Status fmi3EnterStepMode(fmi3Instance c) {
    REQUIRE(c, ST_INITIALIZATION | ST_EVENT, "fmi3EnterStepMode");
    if (((Instance *)c)->model_exchange) { logmsg((Instance *)c, fmi3Error, "error", "fmi3EnterStepMode: a Model Exchange instance has no Step Mode"); return fmi3Error; }
    ((Instance *)c)->state = ST_STEP;
    return fmi3OK;
}
fmi3Status fmi3GetOutputDerivatives(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Int32 orders[], fmi3Float64 v[], size_t nv) {
    (void)vr; (void)orders; (void)v; (void)nv;
    REQUIRE(c, ST_STEP | ST_TERMINATED, "fmi3GetOutputDerivatives");
    return nvr ? UNSUPPORTED(c, "fmi3GetOutputDerivatives") : fmi3OK;
}
fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 t0, fmi3Float64 h, fmi3Boolean noSetPrior, fmi3Boolean *eventHandlingNeeded,
                      fmi3Boolean *terminate, fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
    Instance *i = (Instance *)c;
    double t_fail = 0;
    int bad;
    (void)noSetPrior;
    REQUIRE(c, ST_STEP, "fmi3DoStep");
    *eventHandlingNeeded = fmi3False;
    *terminate = fmi3False;
    *earlyReturn = fmi3False;
    i->time = t0;
    bad = core_do_step(i->r, &i->time, i->z_prev, h, &t_fail);
    *lastSuccessfulTime = i->time;
    if (bad >= 0) { logmsg(i, fmi3Error, "error", "fmi3DoStep: state %d is not finite at t = %g", bad, t_fail); return fmi3Error; }
    return fmi3OK;
}
fmi3Status fmi3ActivateModelPartition(fmi3Instance c, fmi3ValueReference clock, fmi3Float64 t) { (void)clock; (void)t; return UNSUPPORTED(c, "fmi3ActivateModelPartition"); }
