#include <float.h>

#include "model.h"
enum { H, DER_H, V, DER_V, G, E };
void model_defaults(double *r) { r[H] = 1; r[V] = 0; r[G] = 9.81; r[E] = 0.7; r[DER_H] = 0; r[DER_V] = -9.81; }
void model_evaluate(double t, double *r) {
    (void)t;
    r[DER_H] = r[V];
    r[DER_V] = (r[H] <= 0 && r[V] == 0) ? 0.0 : -r[G]; /* resting on the floor */
}
/* At rest on the floor (h = 0, v = 0) the indicator stays positive: no chattering. */
void model_indicators(double t, const double *r, double *z) { (void)t; z[0] = (r[H] <= 0 && r[V] == 0) ? 1.0 : r[H]; }
/* The event is located at h ~ 0 from either side: bounce when falling within 1e-9 m of the floor. */
int model_event(double t, double *r) {
    (void)t;
    if (r[H] <= 1e-9 && r[V] < 0) {
        r[V] = -r[E] * r[V];
        if (r[V] < 0.1) { /* slower than 0.1 m/s: rests on the floor (no Zeno chattering) */
            r[V] = 0;
            r[H] = 0;
        } else {
            r[H] = DBL_MIN;
        }
        return 1;
    }
    return 0;
}
int model_check(const double *r, const char **what) {
    if (!(r[G] > 0)) { *what = "g must be > 0"; return 1; }
    if (r[E] < 0 || r[E] > 1) { *what = "e must be in [0, 1]"; return 1; }
    return 0;
}
