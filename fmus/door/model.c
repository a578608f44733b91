/* Door about a vertical axis driven through a link by a slider on a straight rail.
 *
 *   M(theta) omega' + m h h' omega^2 = h (F - F_f(h omega)) + tau_ext - B_h omega
 *   M = J_door + m h^2,  h = ds/dtheta (slider position s along the rail)
 *   F_f(v) = b v + (F_c + (F_s - F_c) exp(-(v/v_s)^2)) tanh(v / v_eps)
 *
 * Sources: thesis Sec. 4.1, eqs. (4.2)-(4.3); parameters from systems/door/door_apparatus.py. */
#include <math.h>

#include "model.h"

enum {
    THETA, DER_THETA, OMEGA, DER_OMEGA,          /* states and derivatives: rad, rad/s, rad/s^2 */
    FORCE, TAU_EXT,                              /* inputs: N, N m */
    ANGLE_OUT, VELOCITY_OUT, SLIDER_OUT, DRIVE_TORQUE_OUT, /* outputs: rad, rad/s, m, N m */
    J_DOOR, B_HINGE, MASS,                       /* kg m^2, N m s/rad, kg */
    VISCOUS, COULOMB, STATIC, V_STRIBECK, V_EPS, /* N s/m, N, N, m/s, m/s */
    L1, L2, RAIL                                 /* m, m, m (see AXIS_Y and BRANCH below) */
};

/* The rail axis and the branch are structural: the y rail (ballscrew) with branch -1 is the
 * high-friction apparatus, the x rail with branch +1 the low-friction one, chosen by the sign
 * of RAIL: RAIL >= 0 -> y rail at x = RAIL, branch -1; RAIL < 0 -> x rail at y = RAIL, branch +1. */

static void closure(const double *r, double th, double *da, double *disc, double *dda, double *ddisc) {
    double ux = cos(th), uy = sin(th), l1 = r[L1], l2 = r[L2];
    double ax, ay, px, py, dx, dy, ddx, ddy;
    if (r[RAIL] >= 0) { ax = 0; ay = 1; px = r[RAIL]; py = 0; } else { ax = 1; ay = 0; px = 0; py = r[RAIL]; }
    dx = px - l1 * ux; dy = py - l1 * uy;
    ddx = l1 * uy; ddy = -l1 * ux;
    *da = dx * ax + dy * ay;
    *disc = (*da) * (*da) - (dx * dx + dy * dy) + l2 * l2;
    *dda = ddx * ax + ddy * ay;
    *ddisc = 2 * (*da) * (*dda) - 2 * (dx * ddx + dy * ddy);
}

static double branch(const double *r) { return r[RAIL] >= 0 ? -1.0 : 1.0; }

static double slider(const double *r, double th) {
    double da, disc, dda, ddisc;
    closure(r, th, &da, &disc, &dda, &ddisc);
    return -da + branch(r) * sqrt(disc);
}

static double ratio(const double *r, double th) {
    double da, disc, dda, ddisc;
    closure(r, th, &da, &disc, &dda, &ddisc);
    return -dda + branch(r) * ddisc / (2 * sqrt(disc));
}

static double friction(const double *r, double v) {
    double s = exp(-(v / r[V_STRIBECK]) * (v / r[V_STRIBECK]));
    return r[VISCOUS] * v + (r[COULOMB] + (r[STATIC] - r[COULOMB]) * s) * tanh(v / r[V_EPS]);
}

void model_defaults(double *r) {
    /* the low-friction apparatus of systems/door/door_apparatus.py */
    r[THETA] = 1.0908307824964558; r[OMEGA] = 0; r[FORCE] = 0; r[TAU_EXT] = 0;
    r[J_DOOR] = 5.0; r[B_HINGE] = 0.5; r[MASS] = 3.0;
    r[VISCOUS] = 20.0; r[COULOMB] = 4.0; r[STATIC] = 6.0; r[V_STRIBECK] = 5e-4; r[V_EPS] = 5e-5;
    r[L1] = 0.3; r[L2] = 0.6; r[RAIL] = -0.2;
    model_evaluate(0, r);
}

void model_evaluate(double t, double *r) {
    double th = r[THETA], om = r[OMEGA], h, dh, M, rhs;
    (void)t;
    h = ratio(r, th);
    dh = (ratio(r, th + 1e-6) - ratio(r, th - 1e-6)) / 2e-6;
    M = r[J_DOOR] + r[MASS] * h * h;
    rhs = h * (r[FORCE] - friction(r, h * om)) + r[TAU_EXT] - r[B_HINGE] * om;
    r[DER_THETA] = om;
    r[DER_OMEGA] = (rhs - r[MASS] * h * dh * om * om) / M;
    r[ANGLE_OUT] = th;
    r[VELOCITY_OUT] = om;
    r[SLIDER_OUT] = slider(r, th);
    r[DRIVE_TORQUE_OUT] = h * r[FORCE];
}

void model_indicators(double t, const double *r, double *z) { (void)t; (void)r; (void)z; }
int model_event(double t, double *r) { (void)t; (void)r; return 0; }

int model_check(const double *r, const char **what) {
    int k;
    static const int pos[] = {J_DOOR, B_HINGE, MASS, VISCOUS, COULOMB, STATIC, V_STRIBECK, V_EPS, L1, L2};
    static const char *names[] = {"J_door", "hinge_damping", "moving_mass", "viscous", "coulomb", "static",
                                  "stribeck_velocity", "smoothing_velocity", "l1", "l2"};
    for (k = 0; k < 10; k++) if (!(r[pos[k]] > 0)) { *what = names[k]; return 1; }
    if (r[STATIC] < r[COULOMB]) { *what = "static friction below Coulomb friction"; return 1; }
    {
        double da, disc, dda, ddisc;
        closure(r, r[THETA], &da, &disc, &dda, &ddisc);
        if (!(disc > 0)) { *what = "door angle outside the drive's workspace"; return 1; }
    }
    return 0;
}
