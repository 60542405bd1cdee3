/* SEA: model-internal state (not FMI variables), read through S(x). */
#ifndef CONFIG_SEA_H
#define CONFIG_SEA_H

typedef struct {
    unsigned clamp_latch; /* bit k set while input k is out of range (its warning was logged at onset) */
} ModelState;

#endif
