/* IEHA: model-internal state (not FMI variables), read through S(x). Plain data: FMU states copy it. */
#ifndef CONFIG_IEHA_H
#define CONFIG_IEHA_H

/* The CS step also computes torque_mean_rate_sensitivity when sensitivity_delta > 0 (fmu_common.c). */
#define MODEL_RATE_SENSITIVITY 1

typedef struct {
    unsigned clamp_latch;   /* bit k set while input k is out of range (warning logged at the onset) */
    int limited_latch;      /* power limiter binding (warning logged at the onset) */
    int limit_reports, limit_onsets; /* warnings logged; onsets not reported since the last one */
    double last_limit_report;        /* time of the last warning */
    unsigned relief_on;     /* active set of the relief valves, bit per node (1, 2, A, B) */
    unsigned anticav_on;    /* active set of the anti-cavitation valves, bit per node */
    double spool_target;    /* discrete state of the passive distributor's pilot relay: -1, 0, +1 */
    int last_mode;          /* for the event log */
    int last_distributor;
    /* sub-step constants, cached for the last sub-step length */
    double cached_h;
    double ev, ec, kap;     /* exp(-h/tau_valve), exp(-h/tau_carriage), carriage response to the valve offset */
    double ew;              /* exp(-h/tau_omega_filter) */
    double mean_c, mean_k;  /* means over the sub-step of the same two responses */
    double cached_V, cached_pacc; /* last accumulator volume and its pressure */
} ModelState;

#endif
