/* FSPAC door apparatus (thesis ch. 4): door + rail-and-link drive, viscous + Coulomb + Stribeck
 * friction. A copy of powerassist.systems.door.door_plant / door_linkage, pinned to them at random
 * states, inputs and parameters, defaults included, by tests/systems/arm/test_fmu_models_pinned.py. */
#define MODEL_GUID "{5b0c7f44-1d7e-4f57-9d1b-0a6f2f3c1d00}"
#define NR 21
#define NX 2
#define NZ 0
#define STATE_VRS {0, 2}
#define DERIVATIVE_VRS {1, 3}
#define CS_STEP 1e-4
void model_defaults(double *r);
void model_evaluate(double t, double *r);
void model_indicators(double t, const double *r, double *z);
int model_event(double t, double *r);
int model_check(const double *r, const char **what);
