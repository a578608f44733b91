/* Two-link planar arm of the infinity-norm and NLPDC papers (horizontal plane, no gravity).
 * A copy of the Python kernels (systems/arm/arm_dynamics.py, arm_kinematics.py), pinned to them
 * at random states, inputs and parameters, defaults included, by
 * tests/systems/arm/test_fmu_models_pinned.py. */
#define MODEL_GUID "{a3f1c2d4-7b6e-4e2a-8c19-52d0b7e6f300}"
#define NR 24
#define NX 4
#define NZ 0
#define STATE_VRS {0, 2, 4, 6}
#define DERIVATIVE_VRS {1, 3, 5, 7}
#define CS_STEP 1e-4
void model_defaults(double *r);
void model_evaluate(double t, double *r);
void model_indicators(double t, const double *r, double *z);
int model_event(double t, double *r);
int model_check(const double *r, const char **what);
