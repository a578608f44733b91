/* x' = -k x, and a time event every `period` seconds resets x to x0: tests time events. */
#define MODEL_GUID "{0d3b9a2e-6c1f-4b8e-9a57-3e2c1b0f7a11}"
#define NR 5 /* x, der(x), k, x0, period */
#define NX 1
#define NZ 0
#define STATE_VRS {0}
#define DERIVATIVE_VRS {1}
#define CS_STEP 1e-3
#define HAS_TIME_EVENTS
void model_defaults(double *r);
void model_evaluate(double t, double *r);
void model_indicators(double t, const double *r, double *z);
int model_event(double t, double *r);
int model_check(const double *r, const char **what);
double model_next_time_event(double t, const double *r);
