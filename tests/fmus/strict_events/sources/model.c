/* StrictEvents: x' = -k x + u[0] + u[1] + u[2] + d.
 *
 * - a state event: x falling through `threshold` resets x to 1 (`resets` counts them);
 * - time events every `period` s (`ticks`, an Int32 output, counts them);
 * - `u` is a Float64[3] array input (continuous), `d` a discrete-time Float64 input: settable
 *   only after instantiation, in Initialization Mode and in Event Mode (refused otherwise);
 * - `k`, `threshold`, `period` are fixed parameters: settable only after instantiation and in
 *   Initialization Mode.
 * The FMI state machine is the Reference FMUs' (fmi3Functions.c, which refuses calls out of
 * order). Written for powerassist's tests (issue #9). */
#include <math.h>
#include "config.h"
#include "model.h"

Status setStartValues(ModelInstance *comp) {
    ASSERT_NOT_NULL2(comp);
    M(x) = 1;
    M(u[0]) = M(u[1]) = M(u[2]) = 0;
    M(d) = 0;
    M(k) = 1;
    M(threshold) = 0.5;
    M(period) = 0.5;
    M(ticks) = 0;
    M(resets) = 0;
    comp->nextEventTime = 0.5;
    comp->nextEventTimeDefined = true;
    comp->isDirtyValues = true;
    return OK;
}

Status calculateValues(ModelInstance *comp) {
    ASSERT_NOT_NULL2(comp);
    if (comp->state == InitializationMode) {
        comp->nextEventTime = comp->startTime + M(period);
        comp->nextEventTimeDefined = true;
    }
    comp->isDirtyValues = false;
    return OK;
}

static double derx(ModelInstance *comp) {
    return -M(k) * M(x) + M(u[0]) + M(u[1]) + M(u[2]) + M(d);
}

Status getFloat64(ModelInstance *comp, ValueReference vr, double values[], size_t nValues, size_t *index) {
    ASSERT_NOT_NULL2(comp);
    ASSERT_NOT_NULL2(values);
    ASSERT_NOT_NULL2(index);
    calculateValues(comp);
    switch (vr) {
        case vr_time: ASSERT_NVALUES(1); values[(*index)++] = comp->time; return OK;
        case vr_x: ASSERT_NVALUES(1); values[(*index)++] = M(x); return OK;
        case vr_der_x: ASSERT_NVALUES(1); values[(*index)++] = derx(comp); return OK;
        case vr_u:
            ASSERT_NVALUES(3);
            for (int i = 0; i < 3; i++) values[(*index)++] = M(u[i]);
            return OK;
        case vr_d: ASSERT_NVALUES(1); values[(*index)++] = M(d); return OK;
        case vr_k: ASSERT_NVALUES(1); values[(*index)++] = M(k); return OK;
        case vr_threshold: ASSERT_NVALUES(1); values[(*index)++] = M(threshold); return OK;
        case vr_period: ASSERT_NVALUES(1); values[(*index)++] = M(period); return OK;
        default:
            logError(comp, "Get Float64 is not allowed for value reference %u.", vr);
            return Error;
    }
}

#define ONLY_IN(cond, name, modes) \
    if (!(cond)) { logError(comp, "Variable " name " can only be set " modes "."); return Error; }

Status setFloat64(ModelInstance *comp, ValueReference vr, const double values[], size_t nValues, size_t *index) {
    ASSERT_NOT_NULL2(comp);
    ASSERT_NOT_NULL2(values);
    ASSERT_NOT_NULL2(index);
    const bool init = comp->state == Instantiated || comp->state == InitializationMode;
    switch (vr) {
        case vr_x:
            ONLY_IN(init || comp->state == ContinuousTimeMode || comp->state == EventMode, "x",
                    "after instantiation, in Initialization, Event or Continuous-Time Mode");
            ASSERT_NVALUES(1);
            M(x) = values[(*index)++];
            break;
        case vr_u:
            ASSERT_NVALUES(3);
            for (int i = 0; i < 3; i++) M(u[i]) = values[(*index)++];
            break;
        case vr_d:
            ONLY_IN(comp->type != ModelExchange || init || comp->state == EventMode, "d",
                    "after instantiation, in Initialization Mode or in Event Mode (it is a discrete-time input)");
            ASSERT_NVALUES(1);
            M(d) = values[(*index)++];
            break;
        case vr_k:
        case vr_threshold:
        case vr_period:
            ONLY_IN(init, "k/threshold/period", "after instantiation or in Initialization Mode (fixed parameters)");
            ASSERT_NVALUES(1);
            if (vr == vr_period && !(values[*index] > 0)) {
                logError(comp, "Variable period must be > 0; got %g.", values[*index]);
                return Error;
            }
            if (vr == vr_k) M(k) = values[(*index)++];
            else if (vr == vr_threshold) M(threshold) = values[(*index)++];
            else M(period) = values[(*index)++];
            break;
        default:
            logError(comp, "Set Float64 is not allowed for value reference %u.", vr);
            return Error;
    }
    comp->isDirtyValues = true;
    return OK;
}

Status getInt32(ModelInstance *comp, ValueReference vr, int32_t values[], size_t nValues, size_t *index) {
    ASSERT_NOT_NULL2(comp);
    ASSERT_NOT_NULL2(values);
    ASSERT_NOT_NULL2(index);
    switch (vr) {
        case vr_ticks: ASSERT_NVALUES(1); values[(*index)++] = M(ticks); return OK;
        case vr_resets: ASSERT_NVALUES(1); values[(*index)++] = M(resets); return OK;
        default:
            logError(comp, "Get Int32 is not allowed for value reference %u.", vr);
            return Error;
    }
}

Status eventUpdate(ModelInstance *comp) {
    ASSERT_NOT_NULL2(comp);
    comp->valuesOfContinuousStatesChanged = false;
    if (comp->nextEventTimeDefined && isClose(comp->time, comp->nextEventTime)) {
        M(ticks)++;
        comp->nextEventTime += M(period);
    }
    if (M(x) <= M(threshold)) {
        M(x) = 1;
        M(resets)++;
        comp->valuesOfContinuousStatesChanged = true;
    }
    comp->nominalsOfContinuousStatesChanged = false;
    comp->terminateSimulation = false;
    comp->nextEventTimeDefined = true;
    return OK;
}

size_t getNumberOfEventIndicators(ModelInstance *comp) { UNUSED(comp); return MAX_EVENT_INDICATORS; }
size_t getNumberOfContinuousStates(ModelInstance *comp) { UNUSED(comp); return MAX_CONTINUOUS_STATES; }

Status getContinuousStates(ModelInstance *comp, double x[], size_t nx) {
    ASSERT_NOT_NULL2(comp); ASSERT_NOT_NULL2(x); ASSERT_SIZE_T(nx, MAX_CONTINUOUS_STATES);
    x[0] = M(x);
    return OK;
}

Status getNominalsOfContinuousStates(ModelInstance *comp, double nominals[], size_t nx) {
    ASSERT_NOT_NULL2(comp); ASSERT_NOT_NULL2(nominals); ASSERT_SIZE_T(nx, MAX_CONTINUOUS_STATES);
    nominals[0] = 1;
    return OK;
}

Status setContinuousStates(ModelInstance *comp, const double x[], size_t nx) {
    ASSERT_NOT_NULL2(comp); ASSERT_NOT_NULL2(x); ASSERT_SIZE_T(nx, MAX_CONTINUOUS_STATES);
    M(x) = x[0];
    comp->isDirtyValues = true;
    return OK;
}

Status getDerivatives(ModelInstance *comp, double dx[], size_t nx) {
    ASSERT_NOT_NULL2(comp); ASSERT_NOT_NULL2(dx); ASSERT_SIZE_T(nx, MAX_CONTINUOUS_STATES);
    dx[0] = derx(comp);
    return OK;
}

Status getEventIndicators(ModelInstance *comp, double z[], size_t nz) {
    ASSERT_NOT_NULL2(comp); ASSERT_NOT_NULL2(z); ASSERT_SIZE_T(nz, MAX_EVENT_INDICATORS);
    z[0] = M(x) - M(threshold);
    return OK;
}
