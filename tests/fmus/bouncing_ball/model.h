/* Bouncing ball: h'' = -g, bounce at h = 0 with v -> -e v. powerassist's own test FMU. */
#define MODEL_GUID "{8c4e810f-3df3-4a00-8276-176fa3c9f000}"
#define NR 6 /* h, der(h)=v, v, der(v), g, e */
#define NX 2
#define NZ 1
#define STATE_VRS {0, 2}
#define DERIVATIVE_VRS {1, 3}
#define CS_STEP 1e-3
void model_defaults(double *r);
void model_evaluate(double t, double *r);
void model_indicators(double t, const double *r, double *z);
int model_event(double t, double *r);
int model_check(const double *r, const char **what);
