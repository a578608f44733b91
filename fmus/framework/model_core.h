/* The parts of powerassist's FMI frameworks that do not depend on the FMI version: the FMI
 * state machine's states and the per-variable set rules, the Co-Simulation step (RK4 substeps
 * of at most CS_STEP, time and state events at substep ends) and directional derivatives by
 * central differences of model_evaluate. Included by fmi2_framework.c and fmi3_framework.c; a
 * model provides model.h and model.c (see there), the build generates fmu_variables.h. */
#ifndef POWERASSIST_MODEL_CORE_H
#define POWERASSIST_MODEL_CORE_H
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "model.h"

static const int STATES[] = STATE_VRS;
static const int DERS[] = DERIVATIVE_VRS;

/* ---- The FMI state machine, strict as the Reference FMUs' fmi2Functions.c / fmi3Functions.c ----
 * Each instance holds one of these states; every FMI function names the states it may be called
 * in (a mask) and refuses any other with fmi2Error / fmi3Error and a logged "Illegal call
 * sequence" that names the call, the state and the allowed states. */
enum {
    ST_INSTANTIATED = 1 << 0,
    ST_INITIALIZATION = 1 << 1, /* Initialization Mode */
    ST_EVENT = 1 << 2,          /* Event Mode (Model Exchange) */
    ST_CONTINUOUS = 1 << 3,     /* Continuous-Time Mode (Model Exchange) */
    ST_STEP = 1 << 4,           /* Co-Simulation: Step Mode (FMI 3.0), stepComplete (FMI 2.0) */
    ST_TERMINATED = 1 << 5,
    ST_ANY = (1 << 6) - 1
};

static const char *core_state_name(int s) {
    switch (s) {
    case ST_INSTANTIATED: return "Instantiated";
    case ST_INITIALIZATION: return "Initialization Mode";
    case ST_EVENT: return "Event Mode";
    case ST_CONTINUOUS: return "Continuous-Time Mode";
    case ST_STEP: return "Step Mode";
    case ST_TERMINATED: return "Terminated";
    default: return "an unknown state";
    }
}

/* The states of mask as text ("Instantiated, Initialization Mode"), or "no state". */
static void core_states_text(int mask, char *buf, size_t n) {
    int b;
    buf[0] = 0;
    for (b = 1; b < ST_ANY; b <<= 1) {
        if (!(mask & b)) continue;
        if (buf[0]) strncat(buf, ", ", n - strlen(buf) - 1);
        strncat(buf, core_state_name(b), n - strlen(buf) - 1);
    }
    if (!buf[0]) strncat(buf, "no state", n - 1);
}

/* The message of a call out of order: "fmi3EnterEventMode: Illegal call sequence (...)". */
static void core_illegal_text(const char *fn, int state, int mask, char *buf, size_t n) {
    char allowed[160];
    core_states_text(mask, allowed, sizeof allowed);
    snprintf(buf, n, "%s: Illegal call sequence: the instance is in %s; allowed in %s", fn,
             core_state_name(state), allowed);
}

/* Per variable (value reference = index): its name, kind and the states in which it may be set,
 * for Model Exchange and Co-Simulation; generated from modelDescription.xml by the build
 * (powerassist.fmus.build.variables_header), as the Reference FMUs' model.c refuses setReal on a
 * variable outside its modes. */
#include "fmu_variables.h"

/* 0 if variable vr may be set in state; else -1 and the reason in buf. */
static int core_settable(const char *fn, unsigned int vr, int state, int model_exchange, char *buf, size_t n) {
    int mask;
    char allowed[160];
    if (vr >= NR) {
        snprintf(buf, n, "%s: unknown or read-only value reference %u", fn, vr);
        return -1;
    }
    mask = model_exchange ? VAR_SET_ME[vr] : VAR_SET_CS[vr];
    if (mask & state) return 0;
    if (!mask) {
        snprintf(buf, n, "%s: variable \"%s\" (%s) cannot be set", fn, VAR_NAME[vr], VAR_KIND[vr]);
        return -1;
    }
    core_states_text(mask, allowed, sizeof allowed);
    snprintf(buf, n, "%s: variable \"%s\" (%s) cannot be set in %s; only in %s", fn, VAR_NAME[vr],
             VAR_KIND[vr], core_state_name(state), allowed);
    return -1;
}

static void core_derivs(double *r, double t, const double *x, double *dx) {
    int k;
    for (k = 0; k < NX; k++) r[STATES[k]] = x[k];
    model_evaluate(t, r);
    for (k = 0; k < NX; k++) dx[k] = r[DERS[k]];
}

/* Advance r from *time by h; z_prev holds the event indicators at the start. Returns the index
 * of a state that became non-finite (and sets *t_fail), or -1. */
static int core_do_step(double *r, double *time, double *z_prev, double h, double *t_fail) {
    int n = (int)ceil(h / CS_STEP - 1e-9), s, k;
    double t0 = *time, dt, x[NX], k1[NX], k2[NX], k3[NX], k4[NX], tmp[NX];
    if (n < 1) n = 1;
    dt = h / n;
    for (s = 0; s < n; s++) {
        double t = t0 + s * dt;
        for (k = 0; k < NX; k++) x[k] = r[STATES[k]];
        core_derivs(r, t, x, k1);
        for (k = 0; k < NX; k++) tmp[k] = x[k] + 0.5 * dt * k1[k];
        core_derivs(r, t + 0.5 * dt, tmp, k2);
        for (k = 0; k < NX; k++) tmp[k] = x[k] + 0.5 * dt * k2[k];
        core_derivs(r, t + 0.5 * dt, tmp, k3);
        for (k = 0; k < NX; k++) tmp[k] = x[k] + dt * k3[k];
        core_derivs(r, t + dt, tmp, k4);
        for (k = 0; k < NX; k++) {
            x[k] += dt / 6.0 * (k1[k] + 2 * k2[k] + 2 * k3[k] + k4[k]);
            if (!isfinite(x[k])) { *t_fail = t + dt; return k; }
            r[STATES[k]] = x[k];
        }
        *time = t + dt;
        model_evaluate(*time, r);
#ifdef HAS_TIME_EVENTS
        {
            double tn = model_next_time_event(t, r);
            if (tn >= 0 && tn <= *time + 1e-12) { model_event(*time, r); model_evaluate(*time, r); }
        }
#endif
        if (NZ > 0) {
            double z[NZ > 0 ? NZ : 1];
            int crossed = 0;
            model_indicators(*time, r, z);
            for (k = 0; k < NZ; k++) if ((z_prev[k] > 0) != (z[k] > 0)) crossed = 1;
            if (crossed) { model_event(*time, r); model_evaluate(*time, r); model_indicators(*time, r, z); }
            for (k = 0; k < NZ; k++) z_prev[k] = z[k];
        }
    }
    return -1;
}

/* d(unknowns)/d(knowns) . seed by central differences of model_evaluate at steps h and h/2,
 * combined by Richardson extrapolation (truncation error O(h^4)): the models' smoothed friction
 * curves too sharply for a plain central difference at a round-off-safe step. */
static void core_central(const double *r, double time, const unsigned int *vU, size_t nU,
                         const unsigned int *vK, size_t nK, const double *seed, double h, double *out) {
    double up[NR], dn[NR];
    size_t k;
    memcpy(up, r, sizeof up);
    memcpy(dn, r, sizeof dn);
    for (k = 0; k < nK; k++) {
        up[vK[k]] += h * seed[k];
        dn[vK[k]] -= h * seed[k];
    }
    model_evaluate(time, up);
    model_evaluate(time, dn);
    for (k = 0; k < nU; k++) out[k] = (up[vU[k]] - dn[vU[k]]) / (2 * h);
}

static void core_directional(const double *r, double time, const unsigned int *vU, size_t nU,
                             const unsigned int *vK, size_t nK, const double *seed, double *out) {
    double coarse[NR], scale = 0.0, h;
    size_t k;
    for (k = 0; k < nK; k++) if (fabs(r[vK[k]]) > scale) scale = fabs(r[vK[k]]);
    h = 1e-6 * (1.0 + scale); /* one step for every known: the seed sets the direction */
    core_central(r, time, vU, nU, vK, nK, seed, h, coarse);
    core_central(r, time, vU, nU, vK, nK, seed, 0.5 * h, out);
    for (k = 0; k < nU; k++) out[k] = (4.0 * out[k] - coarse[k]) / 3.0;
}

/* ---- Model Exchange helpers ---- */
/* States x into r; 0, or -1 if n is not the number of states. */
static int core_set_states(double *r, const double *x, size_t n) {
    size_t k;
    if (n != NX) return -1;
    for (k = 0; k < n; k++) r[STATES[k]] = x[k];
    return 0;
}

static int core_get_states(const double *r, double *x, size_t n) {
    size_t k;
    if (n != NX) return -1;
    for (k = 0; k < n; k++) x[k] = r[STATES[k]];
    return 0;
}

/* Derivatives into dx: -1 if fine, -2 if n is wrong, else the index of a non-finite one. */
static int core_get_derivatives(double *r, double time, double *dx, size_t n) {
    size_t k;
    if (n != NX) return -2;
    model_evaluate(time, r);
    for (k = 0; k < n; k++) {
        dx[k] = r[DERS[k]];
        if (!isfinite(dx[k])) return (int)k;
    }
    return -1;
}

/* The event update: 1 if the continuous states changed; the next time event, if any. */
static int core_event_update(double *r, double time, double *z_prev, int *next_defined, double *next_time) {
    int changed = model_event(time, r);
    model_evaluate(time, r);
    if (NZ > 0) model_indicators(time, r, z_prev);
    *next_defined = 0;
    *next_time = 0;
#ifdef HAS_TIME_EVENTS
    {
        double tn = model_next_time_event(time, r);
        if (tn >= 0) { *next_defined = 1; *next_time = tn; }
    }
#endif
    return changed;
}
#endif
