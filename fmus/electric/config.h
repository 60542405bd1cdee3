/* ElectricDrive: model-internal state (not FMI variables), read through S(x). */
#ifndef CONFIG_ELECTRIC_H
#define CONFIG_ELECTRIC_H

/* The CS step also computes torque_mean_rate_sensitivity when sensitivity_delta > 0 (fmu_common.c). */
#define MODEL_RATE_SENSITIVITY 1

typedef struct {
    unsigned clamp_latch; /* bit k set while input k is out of range (its warning was logged at onset) */
    int limited_latch;    /* current limit active (warned at onset) */
} ModelState;

#endif
