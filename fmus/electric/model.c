/* ElectricDrive: DC motor + gearbox + holding brake for one HYDROID joint (FMI 2.0, ME and CS).
 *
 * Equations (SI, motor side ω_m = N ω):
 *   current loop   di/dt = (i_ref − i) / tau_i                                   (closed-loop lag)
 *   winding        v = R i + L di/dt + K_t ω_m                                   (K_e = K_t in SI)
 *   gearbox        motoring (i ω ≥ 0): τ_m = η N K_t i;   back-driven: τ_m = N K_t i / η
 *   brake (mode 1) τ_b = torque_ref if torque_ref ω ≤ 0 (a brake cannot push), else 0; i_ref = 0
 *   torque = τ_m + τ_b
 * The current reference inverts the gearbox for the predicted power direction
 * (i_ref = torque_ref / (η N K_t) when torque_ref ω ≥ 0, torque_ref η / (N K_t) otherwise), capped at i_max.
 *
 * Energy: v i = R i² + d(L i²/2)/dt + K_t ω_m i. E_el integrates v i (with regen = 0 only its positive part;
 * the negative part is burnt in the braking chopper, E_loss_brake). The gearbox loses (1 − η) of the power
 * passing through it. So E_el − E_mech − ΔE_stored − E_loss = 0 with E_stored = L i²/2.
 *
 * Co-Simulation integrates exactly: with i_ref and ω held over the step, i(t) = a + b x, v(t) = c + d x,
 * x = exp(−t/tau_i). The step is split where i or v i change sign and every energy integral is a closed-form
 * polynomial in x, so the balance closes to rounding and no sub-stepping is needed.
 */
#include <math.h>

#include "fmu_common.h"

enum { IN_TORQUE, IN_OMEGA, IN_THETA, IN_MODE };

typedef struct {
    double tau_ref, omega;
    int held;
} Inputs;

static fmi2Status read_inputs(ModelInstance* inst, Inputs* in) {
    int warned = 0;
    in->tau_ref = clamp_input(inst, &S(clamp_latch), IN_TORQUE, "torque_ref", "N.m", M(torque_ref), -M(tau_max),
                              M(tau_max), &warned);
    in->omega = clamp_input(inst, &S(clamp_latch), IN_OMEGA, "omega", "rad/s", M(omega), -M(omega_max),
                            M(omega_max), &warned);
    (void)clamp_input(inst, &S(clamp_latch), IN_THETA, "theta", "rad", M(theta), M(theta_min), M(theta_max),
                      &warned);
    const double mode = clamp_input(inst, &S(clamp_latch), IN_MODE, "mode", "(0 or 1)", (double)M(mode), 0.0, 1.0,
                                    &warned);
    in->held = mode > 0.5;
    return warned ? fmi2Warning : fmi2OK;
}

/* Current reference for the demanded torque before the limit (held: 0). */
static double current_demand(ModelInstance* inst, const Inputs* in) {
    if (in->held) return 0.0;
    const double NK = M(N) * M(K_t);
    return in->tau_ref * in->omega >= 0.0 ? in->tau_ref / (M(eta_gear) * NK) : in->tau_ref * M(eta_gear) / NK;
}

/* Current reference, capped at i_max; *limited set when the cap is active. */
static double current_reference(ModelInstance* inst, const Inputs* in, int* limited) {
    *limited = 0;
    double i_ref = current_demand(inst, in);
    if (fabs(i_ref) > M(i_max)) {
        i_ref = copysign(M(i_max), i_ref);
        *limited = 1;
    }
    return i_ref;
}

static double motor_torque(ModelInstance* inst, double i, double omega) {
    const double NKi = M(N) * M(K_t) * i;
    return i * omega >= 0.0 ? M(eta_gear) * NKi : NKi / M(eta_gear);
}

static double brake_torque(ModelInstance* inst, const Inputs* in) {
    if (!in->held || in->tau_ref * in->omega > 0.0) return 0.0;
    return fmin(fmax(in->tau_ref, -M(tau_brake_max)), M(tau_brake_max));
}

/* Log the onset of current limiting; return 1 if a warning was logged. */
static int note_limited(ModelInstance* inst, int limited, double tau_ref) {
    const int onset = limited && !S(limited_latch);
    if (onset)
        log_warning(inst, "torque_ref = %g N.m needs more than i_max = %g A: torque capped (demand not met)", tau_ref,
                    M(i_max));
    S(limited_latch) = limited;
    return onset;
}

/* ------------------------------------------------------------------------------------------------ */

void model_reset(ModelInstance* inst) { (void)inst; }

int model_check_parameters(ModelInstance* inst) {
    int bad = 0;
    CHECK_PARAM(M(K_t) > 0 && isfinite(M(K_t)), "K_t", M(K_t), "N.m/A", "torque constant must be > 0");
    CHECK_PARAM(M(R) >= 0 && isfinite(M(R)), "R", M(R), "Ohm", "resistance must be >= 0");
    CHECK_PARAM(M(L) >= 0 && isfinite(M(L)), "L", M(L), "H", "inductance must be >= 0");
    CHECK_PARAM(M(N) > 0 && isfinite(M(N)), "N", M(N), "", "gear ratio must be > 0");
    CHECK_PARAM(M(eta_gear) > 0 && M(eta_gear) <= 1, "eta_gear", M(eta_gear), "", "efficiency must be in (0, 1]");
    CHECK_PARAM(M(J_rotor) >= 0 && isfinite(M(J_rotor)), "J_rotor", M(J_rotor), "kg.m2", "inertia must be >= 0");
    CHECK_PARAM(M(tau_i) > 0 && isfinite(M(tau_i)), "tau_i", M(tau_i), "s", "current-loop time constant must be > 0");
    CHECK_PARAM(M(i_max) > 0 && isfinite(M(i_max)), "i_max", M(i_max), "A", "current limit must be > 0");
    CHECK_PARAM(M(regen) == 0 || M(regen) == 1, "regen", M(regen), "", "must be 0 or 1");
    CHECK_PARAM(M(tau_brake_max) >= 0 && isfinite(M(tau_brake_max)), "tau_brake_max", M(tau_brake_max), "N.m",
          "brake capacity must be >= 0");
    CHECK_PARAM(M(tau_max) > 0 && isfinite(M(tau_max)), "tau_max", M(tau_max), "N.m", "must be > 0");
    CHECK_PARAM(M(omega_max) > 0 && isfinite(M(omega_max)), "omega_max", M(omega_max), "rad/s", "must be > 0");
    CHECK_PARAM(M(theta_min) < M(theta_max) && isfinite(M(theta_min)) && isfinite(M(theta_max)), "theta_min",
          M(theta_min), "rad", "must be finite and below theta_max");
    return bad;
}

static void compute_outputs(ModelInstance* inst, const Inputs* in, double didt) {
    const double i = M(current);
    M(torque) = motor_torque(inst, i, in->omega) + brake_torque(inst, in);
    M(voltage) = M(R) * i + M(L) * didt + M(K_t) * M(N) * in->omega;
    M(E_stored) = 0.5 * M(L) * i * i;
    M(E_loss) = M(E_loss_joule) + M(E_loss_gear) + M(E_loss_brake);
}

/* ME and initialisation: no step to average over, the mean is the instantaneous torque. */
static void instantaneous_mean(ModelInstance* inst) { M(torque_mean) = M(torque); }

void model_initialize(ModelInstance* inst) {
    M(J_reflected) = M(J_rotor) * M(N) * M(N);
    M(current) = 0.0;
    M(E_el) = M(E_mech) = M(E_loss_joule) = M(E_loss_gear) = M(E_loss_brake) = M(E_unmet) = 0.0;
    Inputs in;
    (void)read_inputs(inst, &in);
    int limited;
    (void)current_reference(inst, &in, &limited);
    M(limited) = limited;
    M(P_el) = 0.0;
    compute_outputs(inst, &in, 0.0);
    instantaneous_mean(inst);
}

fmi2Status model_tunable_changed(ModelInstance* inst, fmi2ValueReference vr) {
    (void)inst;
    (void)vr;
    return fmi2OK;
}

/* ---- Co-Simulation: exact integration over the step ------------------------------------------- */

/* ∫ x^k dt over [t1, t2] for x = exp(−t/τ), given x1 = x(t1), x2 = x(t2). */
typedef struct {
    double I0, I1, I2;
} Moments;

static Moments moments(double tau, double t1, double t2, double x1, double x2) {
    Moments m = {t2 - t1, tau * (x1 - x2), 0.5 * tau * (x1 * x1 - x2 * x2)};
    return m;
}

fmi2Status model_do_step(ModelInstance* inst, double h) {
    Inputs in;
    fmi2Status status = read_inputs(inst, &in);
    int limited;
    const double tau = M(tau_i);
    const double omega_m = M(N) * in.omega;
    const double a = current_reference(inst, &in, &limited);
    const double b = M(current) - a;
    const double c = M(R) * a + M(K_t) * omega_m;
    const double d = (M(R) - M(L) / tau) * b;
    const double xh = exp(-h / tau);
    if (note_limited(inst, limited, in.tau_ref)) status = fmi2Warning;

    /* split points: roots of i(t) and v(t) inside (0, h) */
    double cut[4] = {0.0, h, h, h};
    int ncut = 1;
    const double roots[2] = {b != 0.0 ? -a / b : -1.0, d != 0.0 ? -c / d : -1.0};
    for (int k = 0; k < 2; ++k)
        if (roots[k] > xh && roots[k] < 1.0) cut[ncut++] = -tau * log(roots[k]);
    if (ncut == 3 && cut[2] < cut[1]) {
        const double t = cut[1];
        cut[1] = cut[2];
        cut[2] = t;
    }
    cut[ncut++] = h;

    const double eta = M(eta_gear), Kw = M(K_t) * omega_m;
    double joule = 0, gear = 0, mech = 0, el = 0, chopper = 0, impulse = 0;
    for (int k = 0; k + 1 < ncut; ++k) {
        const double t1 = cut[k], t2 = cut[k + 1];
        if (t2 <= t1) continue;
        const double x1 = exp(-t1 / tau), x2 = exp(-t2 / tau), xm = exp(-0.5 * (t1 + t2) / tau);
        const Moments m = moments(tau, t1, t2, x1, x2);
        const double int_i = a * m.I0 + b * m.I1;
        const double int_i2 = a * a * m.I0 + 2.0 * a * b * m.I1 + b * b * m.I2;
        const double int_vi = c * a * m.I0 + (c * b + d * a) * m.I1 + d * b * m.I2;
        const double i_mid = a + b * xm, v_mid = c + d * xm;
        joule += M(R) * int_i2;
        const double p_em = Kw * int_i; /* electromagnetic work delivered by the motor */
        const double NK_int_i = M(N) * M(K_t) * int_i; /* the motor's angular impulse at the gear's input */
        if (i_mid * in.omega >= 0.0) {  /* motoring: the gear passes eta of it to the joint */
            mech += eta * p_em;
            gear += (1.0 - eta) * p_em;
            impulse += eta * NK_int_i; /* as motor_torque: the sign of i is constant on a segment */
        } else { /* back-driven: the joint gives p_em/eta, the motor receives p_em */
            mech += p_em / eta;
            impulse += NK_int_i / eta;
            gear += (1.0 / eta - 1.0) * (-p_em);
        }
        if (M(regen) || v_mid * i_mid >= 0.0) el += int_vi;
        else chopper += -int_vi;
    }
    const double tau_b = brake_torque(inst, &in);
    const double brake_work = tau_b * in.omega * h; /* ≤ 0: the brake only dissipates */
    mech += brake_work;

    const double i1 = a + b * xh;
    const double didt1 = -b / tau * xh;
    const double demand = in.tau_ref * in.omega * h;
    if (demand > 0.0) M(E_unmet) += fmax(0.0, demand - mech);

    M(current) = i1;
    M(E_el) += el;
    M(E_mech) += mech;
    M(E_loss_joule) += joule;
    M(E_loss_gear) += gear;
    M(E_loss_brake) += chopper - brake_work;
    M(P_el) = el / h;
    M(limited) = limited;
    compute_outputs(inst, &in, didt1);
    M(torque_mean) = impulse / h + tau_b;
    return status;
}

/* ---- Model Exchange --------------------------------------------------------------------------- */

void model_derivatives(ModelInstance* inst, double dx[]) {
    Inputs in;
    (void)read_inputs(inst, &in);
    int limited;
    const double i = M(current);
    const double i_ref = current_reference(inst, &in, &limited);
    const double didt = (i_ref - i) / M(tau_i);
    const double omega_m = M(N) * in.omega;
    const double v = M(R) * i + M(L) * didt + M(K_t) * omega_m;
    const double p_el = v * i;
    const double p_em = M(K_t) * omega_m * i;
    const double eta = M(eta_gear);
    const double tau_b = brake_torque(inst, &in);
    const double p_mech_motor = i * in.omega >= 0.0 ? eta * p_em : p_em / eta;
    const double p_gear = i * in.omega >= 0.0 ? (1.0 - eta) * p_em : (1.0 / eta - 1.0) * (-p_em);
    const double p_mech = p_mech_motor + tau_b * in.omega;
    const double torque = motor_torque(inst, i, in.omega) + tau_b;
    const double p_demand = in.tau_ref * in.omega;

    M(der_current) = didt;
    M(der_E_el) = (M(regen) || p_el >= 0.0) ? p_el : 0.0;
    M(der_E_mech) = p_mech;
    M(der_E_loss_joule) = M(R) * i * i;
    M(der_E_loss_gear) = p_gear;
    M(der_E_loss_brake) = ((M(regen) || p_el >= 0.0) ? 0.0 : -p_el) - tau_b * in.omega;
    M(der_E_unmet) = p_demand > 0.0 ? fmax(0.0, (in.tau_ref - torque) * in.omega) : 0.0;
    const char* base = (const char*)&inst->M;
    for (int k = 0; k < MODEL_NX; ++k) dx[k] = *(const double*)(base + DER_OFFSET[k]);
}

void model_outputs(ModelInstance* inst) {
    double dx[MODEL_NX];
    model_derivatives(inst, dx);
    Inputs in;
    (void)read_inputs(inst, &in);
    M(P_el) = M(der_E_el);
    compute_outputs(inst, &in, M(der_current));
    instantaneous_mean(inst);
}

/* z0 changes sign where the current limit starts or stops capping the reference. */
void model_event_indicators(ModelInstance* inst, double z[]) {
    Inputs in;
    (void)read_inputs(inst, &in);
    z[0] = M(i_max) - fabs(current_demand(inst, &in));
}

int model_event_update(ModelInstance* inst) {
    Inputs in;
    (void)read_inputs(inst, &in);
    int limited;
    (void)current_reference(inst, &in, &limited);
    (void)note_limited(inst, limited, in.tau_ref);
    const int changed = limited != M(limited);
    M(limited) = limited;
    return changed;
}
