/* Leak-check driver for an FMI 2.0 binary, run under valgrind by tests/test_fmu_valgrind.py (no Python).
 *
 *   leakcheck <binary.so> <guid> <cycles> <steps per cycle> <number of states> <number of event indicators>
 *             [<value reference of sensitivity_delta>]
 *
 * Each Co-Simulation cycle instantiates, initialises, steps with changing inputs (value references 0 and 1:
 * torque_ref and omega in both hydroid FMUs; 3: mode), reads the Real outputs 4..11, saves, serialises and restores
 * the FMU state, resets, terminates and frees; given the value reference of sensitivity_delta, every other step asks
 * for the rate sensitivity (its two copies of the instance). A few Model Exchange cycles exercise the ME entry points.
 * Exit status 0 when every call returned fmi2OK or fmi2Warning. */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>

#include "fmi2Functions.h"

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    (void)env;
    (void)category;
    if (status >= fmi2Error) fprintf(stderr, "[%s] %s\n", name, message);
}

#define LOAD(name)                                                                                             \
    name##TYPE* name = (name##TYPE*)dlsym(lib, #name);                                                         \
    if (!name) {                                                                                               \
        fprintf(stderr, "missing symbol %s\n", #name);                                                         \
        return 2;                                                                                              \
    }
#define OK(call)                                                                                               \
    do {                                                                                                       \
        fmi2Status s_ = (call);                                                                                \
        if (s_ > fmi2Warning) {                                                                                \
            fprintf(stderr, "%s failed (%d) at line %d\n", #call, (int)s_, __LINE__);                        \
            return 1;                                                                                          \
        }                                                                                                      \
    } while (0)

int main(int argc, char** argv) {
    if (argc != 7 && argc != 8) {
        fprintf(stderr, "usage: %s <binary.so> <guid> <cycles> <steps> <nx> <nz> [<delta vr>]\n", argv[0]);
        return 2;
    }
    void* lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        fprintf(stderr, "dlopen: %s\n", dlerror());
        return 2;
    }
    const char* guid = argv[2];
    const int cycles = atoi(argv[3]), steps = atoi(argv[4]);
    const size_t nx = (size_t)atoi(argv[5]), nz = (size_t)atoi(argv[6]);
    if (nx > 64 || nz > 8) return 2;
    LOAD(fmi2Instantiate);
    LOAD(fmi2FreeInstance);
    LOAD(fmi2SetupExperiment);
    LOAD(fmi2EnterInitializationMode);
    LOAD(fmi2ExitInitializationMode);
    LOAD(fmi2Terminate);
    LOAD(fmi2Reset);
    LOAD(fmi2SetReal);
    LOAD(fmi2SetInteger);
    LOAD(fmi2GetReal);
    LOAD(fmi2DoStep);
    LOAD(fmi2GetFMUstate);
    LOAD(fmi2SetFMUstate);
    LOAD(fmi2FreeFMUstate);
    LOAD(fmi2SerializedFMUstateSize);
    LOAD(fmi2SerializeFMUstate);
    LOAD(fmi2DeSerializeFMUstate);
    LOAD(fmi2EnterContinuousTimeMode);
    LOAD(fmi2NewDiscreteStates);
    LOAD(fmi2GetContinuousStates);
    LOAD(fmi2SetContinuousStates);
    LOAD(fmi2GetDerivatives);
    LOAD(fmi2GetEventIndicators);
    LOAD(fmi2SetTime);

    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    const fmi2ValueReference in_vr[2] = {0, 1}, mode_vr[1] = {3};
    const int has_delta = argc == 8;
    const fmi2ValueReference delta_vr[1] = {has_delta ? (fmi2ValueReference)atoi(argv[7]) : 0};
    fmi2ValueReference all_vr[64];
    for (int k = 0; k < 64; ++k) all_vr[k] = (fmi2ValueReference)(k + 4); /* 4..: Real outputs */
    double values[64];
    long total_steps = 0;
    for (int c = 0; c < cycles; ++c) {
        fmi2Component inst = fmi2Instantiate("leakcheck", fmi2CoSimulation, guid, "file:///tmp", &cb, fmi2False,
                                             fmi2False);
        if (!inst) return 1;
        OK(fmi2SetupExperiment(inst, fmi2False, 0.0, 0.0, fmi2False, 0.0));
        OK(fmi2EnterInitializationMode(inst));
        OK(fmi2ExitInitializationMode(inst));
        double t = 0.0;
        for (int k = 0; k < steps; ++k) {
            const double u[2] = {60.0 * ((k + c) % 7 - 3) / 3.0, 2.0 * ((k * 3 + c) % 5 - 2)};
            const fmi2Integer mode[1] = {(k + c) % 4 == 0};
            OK(fmi2SetReal(inst, in_vr, 2, u));
            OK(fmi2SetInteger(inst, mode_vr, 1, mode));
            if (has_delta) {
                const double delta[1] = {k % 2 ? 1e-4 : 0.0};
                OK(fmi2SetReal(inst, delta_vr, 1, delta));
            }
            OK(fmi2DoStep(inst, t, 1e-3, fmi2True));
            t += 1e-3;
            ++total_steps;
            OK(fmi2GetReal(inst, all_vr, 8, values));
        }
        fmi2FMUstate state = NULL, copy = NULL;
        OK(fmi2GetFMUstate(inst, &state));
        size_t size = 0;
        OK(fmi2SerializedFMUstateSize(inst, state, &size));
        fmi2Byte* bytes = (fmi2Byte*)malloc(size);
        OK(fmi2SerializeFMUstate(inst, state, bytes, size));
        OK(fmi2DeSerializeFMUstate(inst, bytes, size, &copy));
        OK(fmi2SetFMUstate(inst, copy));
        free(bytes);
        OK(fmi2FreeFMUstate(inst, &state));
        OK(fmi2FreeFMUstate(inst, &copy));
        OK(fmi2Reset(inst));
        OK(fmi2Terminate(inst));
        fmi2FreeInstance(inst);
    }
    for (int c = 0; c < cycles / 20 + 1; ++c) { /* Model Exchange */
        fmi2Component inst = fmi2Instantiate("leakcheck-me", fmi2ModelExchange, guid, "file:///tmp", &cb, fmi2False,
                                             fmi2True);
        if (!inst) return 1;
        OK(fmi2SetupExperiment(inst, fmi2False, 0.0, 0.0, fmi2False, 0.0));
        OK(fmi2EnterInitializationMode(inst));
        OK(fmi2ExitInitializationMode(inst));
        fmi2EventInfo info;
        OK(fmi2NewDiscreteStates(inst, &info));
        OK(fmi2EnterContinuousTimeMode(inst));
        double x[64], dx[64], z[8];
        OK(fmi2GetContinuousStates(inst, x, nx));
        for (int k = 0; k < 10; ++k) {
            OK(fmi2SetTime(inst, 1e-3 * k));
            OK(fmi2SetContinuousStates(inst, x, nx));
            OK(fmi2GetDerivatives(inst, dx, nx));
            OK(fmi2GetEventIndicators(inst, z, nz));
            OK(fmi2GetReal(inst, all_vr, 8, values));
        }
        OK(fmi2Terminate(inst));
        fmi2FreeInstance(inst);
    }
    dlclose(lib);
    printf("cycles %d, steps %ld\n", cycles, total_steps);
    return 0;
}
