#ifndef config_h
#define config_h

/* StrictEvents: powerassist's strict FMI 3.0 test FMU (on the Reference FMUs' framework). */
#define MODEL_IDENTIFIER StrictEvents
#define INSTANTIATION_TOKEN "{6f1c2a8e-powerassist-strict-events-0001}"

#define CO_SIMULATION
#define MODEL_EXCHANGE

#define MAX_CONTINUOUS_STATES 1
#define MAX_EVENT_INDICATORS 1

#define GET_INT32
#define SET_FLOAT64
#define EVENT_UPDATE

#define FIXED_SOLVER_STEP 1e-3
#define DEFAULT_STOP_TIME 3

typedef enum {
    vr_time, vr_x, vr_der_x, vr_u, vr_d, vr_k, vr_threshold, vr_period, vr_ticks, vr_resets
} ValueReference;

typedef struct {
    double x;
    double u[3];
    double d;
    double k;
    double threshold;
    double period;
    int ticks;
    int resets;
} ModelData;

#endif /* config_h */
