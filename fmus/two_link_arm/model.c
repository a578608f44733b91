/* M(q) qdd + C(q, qd) qd + b qd = T with the parallel-axis mass matrix (papers' Table I/II,
 * ERRATA: I = 5/3 kg m^2 about the COM). */
#include <math.h>

#include "model.h"

enum {
    Q1, DER_Q1, Q2, DER_Q2, QD1, DER_QD1, QD2, DER_QD2, /* rad, rad/s, rad/s^2 */
    T1, T2,                                              /* inputs, N m */
    X, Y, XD, YD,                                        /* outputs: m, m/s */
    L1, L2, M1, M2, C1, C2, I1, I2, B1, B2              /* m, kg, m, kg m^2, N m s/rad */
};

void model_defaults(double *r) {
    int k;
    for (k = 0; k < NR; k++) r[k] = 0;
    r[Q2] = 1.5707963267948966;
    r[L1] = 1; r[L2] = 1; r[M1] = 5; r[M2] = 5; r[C1] = 0.5; r[C2] = 0.5;
    r[I1] = 5.0 / 3.0; r[I2] = 5.0 / 3.0;
    model_evaluate(0, r);
}

void model_evaluate(double t, double *r) {
    double c = cos(r[Q2]), s = sin(r[Q2]);
    double M11 = r[I1] + r[I2] + r[M1] * r[C1] * r[C1] + r[M2] * (r[L1] * r[L1] + r[C2] * r[C2] + 2 * r[L1] * r[C2] * c);
    double M12 = r[I2] + r[M2] * (r[C2] * r[C2] + r[L1] * r[C2] * c);
    double M22 = r[I2] + r[M2] * r[C2] * r[C2];
    double h = -r[M2] * r[L1] * r[C2] * s;
    double rhs1 = r[T1] - h * (2 * r[QD1] * r[QD2] + r[QD2] * r[QD2]) - r[B1] * r[QD1];
    double rhs2 = r[T2] + h * r[QD1] * r[QD1] - r[B2] * r[QD2];
    double det = M11 * M22 - M12 * M12;
    double t1 = r[Q1], t12 = r[Q1] + r[Q2];
    (void)t;
    r[DER_Q1] = r[QD1];
    r[DER_Q2] = r[QD2];
    r[DER_QD1] = (M22 * rhs1 - M12 * rhs2) / det;
    r[DER_QD2] = (-M12 * rhs1 + M11 * rhs2) / det;
    r[X] = r[L1] * cos(t1) + r[L2] * cos(t12);
    r[Y] = r[L1] * sin(t1) + r[L2] * sin(t12);
    r[XD] = (-r[L1] * sin(t1) - r[L2] * sin(t12)) * r[QD1] - r[L2] * sin(t12) * r[QD2];
    r[YD] = (r[L1] * cos(t1) + r[L2] * cos(t12)) * r[QD1] + r[L2] * cos(t12) * r[QD2];
}

void model_indicators(double t, const double *r, double *z) { (void)t; (void)r; (void)z; }
int model_event(double t, double *r) { (void)t; (void)r; return 0; }

int model_check(const double *r, const char **what) {
    static const int pos[] = {L1, L2, M1, M2, C1, C2, I1, I2};
    static const char *names[] = {"l1", "l2", "m1", "m2", "com1", "com2", "inertia1 (a negative inertia is not physical)", "inertia2 (a negative inertia is not physical)"};
    int k;
    for (k = 0; k < 8; k++) if (!(r[pos[k]] > 0)) { *what = names[k]; return 1; }
    if (r[B1] < 0 || r[B2] < 0) { *what = "joint damping must be >= 0"; return 1; }
    return 0;
}
