#include <math.h>

#include "model.h"
enum { X, DER_X, K, X0, PERIOD };
void model_defaults(double *r) { r[X] = 1; r[K] = 2; r[X0] = 1; r[PERIOD] = 1; r[DER_X] = -2; }
void model_evaluate(double t, double *r) { (void)t; r[DER_X] = -r[K] * r[X]; }
void model_indicators(double t, const double *r, double *z) { (void)t; (void)r; (void)z; }
/* at a multiple of the period (within 1e-9 s): reset */
int model_event(double t, double *r) {
    double n = floor(t / r[PERIOD] + 0.5);
    if (n >= 1 && fabs(t - n * r[PERIOD]) < 1e-9) { r[X] = r[X0]; return 1; }
    return 0;
}
double model_next_time_event(double t, const double *r) { return (floor(t / r[PERIOD] + 1e-9) + 1) * r[PERIOD]; }
int model_check(const double *r, const char **what) {
    if (!(r[PERIOD] > 0)) { *what = "period must be > 0"; return 1; }
    return 0;
}
