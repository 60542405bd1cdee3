/* SEA: series-elastic actuator for one HYDROID joint (FMI 2.0, ME and CS).
 *
 * A geared DC motor under a stiff velocity loop drives the motor end of a torsion spring k_s whose other end is the
 * joint; the spring deflection is the torque sensor, and the torque loop sets the motor end's speed so that
 *   torque = k_s (phi − theta),   dtorque/dt = K_c (torque_ref − torque)          (normal, mode 0)
 * with phi the gear output angle, so the gear output turns at  dphi/dt = omega + (dtorque/dt) / k_s.
 * Held (mode 1): a brake holds the motor end, dphi/dt = 0, dtorque/dt = −k_s omega, no current.
 * The motor and gear are massless (the velocity loop is taken as ideal): gear output power p = torque dphi/dt;
 * motoring (p ≥ 0) the motor gives p/eta through i = torque/(eta N K_t), back-driven it receives eta p with
 * i = eta torque/(N K_t). Winding: v i = R i² + K_t N dphi/dt i.
 *
 * Energy: E_el = ∫ v i dt (signed), E_loss = E_loss_joule + E_loss_gear, E_stored = torque²/(2 k_s), so
 * E_el − E_mech − ΔE_stored − E_loss = 0. Co-Simulation integrates exactly: with torque_ref and omega held over the
 * step, torque = a + b x and dphi/dt = omega − c x with x = exp(−K_c t); the step is split where the torque or the
 * gear speed changes sign, and every integral is a polynomial in x.
 */
#include <math.h>

#include "fmu_common.h"

enum { IN_TORQUE, IN_MODE };

typedef struct {
    double tau_ref, omega;
    int held, limited;
} Inputs;

static fmi2Status read_inputs(ModelInstance* inst, Inputs* in) {
    int warned = 0;
    in->limited = fabs(M(torque_ref)) > M(tau_max);
    in->tau_ref = clamp_input(inst, &S(clamp_latch), IN_TORQUE, "torque_ref", "N.m", M(torque_ref), -M(tau_max),
                              M(tau_max), &warned);
    in->omega = isfinite(M(omega)) ? M(omega) : 0.0;
    const double mode = clamp_input(inst, &S(clamp_latch), IN_MODE, "mode", "(0 or 1)", (double)M(mode), 0.0, 1.0,
                                    &warned);
    in->held = mode > 0.5;
    return warned ? fmi2Warning : fmi2OK;
}

/* Current per unit torque for the gear power's direction. */
static double current_gain(ModelInstance* inst, double power) {
    const double NK = M(N) * M(K_t);
    return power >= 0.0 ? 1.0 / (M(eta_gear) * NK) : M(eta_gear) / NK;
}

void model_reset(ModelInstance* inst) { (void)inst; }

int model_check_parameters(ModelInstance* inst) {
    int bad = 0;
    CHECK_PARAM(M(k_s) > 0 && isfinite(M(k_s)), "k_s", M(k_s), "N.m/rad", "spring stiffness must be > 0");
    CHECK_PARAM(M(K_c) > 0 && isfinite(M(K_c)), "K_c", M(K_c), "1/s", "torque-loop bandwidth must be > 0");
    CHECK_PARAM(M(K_t) > 0 && isfinite(M(K_t)), "K_t", M(K_t), "N.m/A", "torque constant must be > 0");
    CHECK_PARAM(M(R) >= 0 && isfinite(M(R)), "R", M(R), "Ohm", "resistance must be >= 0");
    CHECK_PARAM(M(N) > 0 && isfinite(M(N)), "N", M(N), "", "gear ratio must be > 0");
    CHECK_PARAM(M(eta_gear) > 0 && M(eta_gear) <= 1, "eta_gear", M(eta_gear), "", "efficiency must be in (0, 1]");
    CHECK_PARAM(M(tau_max) > 0 && isfinite(M(tau_max)), "tau_max", M(tau_max), "N.m", "must be > 0");
    return bad;
}

static void compute_outputs(ModelInstance* inst, double gear_speed) {
    const double tau = M(torque);
    M(E_stored) = 0.5 * tau * tau / M(k_s);
    M(deflection) = tau / M(k_s);
    M(E_loss) = M(E_loss_joule) + M(E_loss_gear);
    M(current) = M(mode) ? 0.0 : current_gain(inst, tau * gear_speed) * tau;
}

void model_initialize(ModelInstance* inst) {
    M(torque) = 0.0;
    M(E_el) = M(E_mech) = M(E_loss_joule) = M(E_loss_gear) = M(E_unmet) = 0.0;
    Inputs in;
    (void)read_inputs(inst, &in);
    M(limited) = in.limited;
    M(P_el) = 0.0;
    compute_outputs(inst, in.omega);
    M(torque_mean) = M(torque);
}

fmi2Status model_tunable_changed(ModelInstance* inst, fmi2ValueReference vr) {
    (void)inst;
    (void)vr;
    return fmi2OK;
}

/* ---- Co-Simulation: exact integration over the step ------------------------------------------- */

typedef struct {
    double el, joule, gear, impulse;
} Parts;

/* Normal mode over [0, h]: torque = a + b x, gear speed = omega − c x, x = exp(−K_c t). */
static Parts torque_loop_step(ModelInstance* inst, double a, double b, double omega, double h) {
    const double kc = M(K_c), c = kc * b / M(k_s), xh = exp(-kc * h);
    double cut[4] = {0.0, h, h, h};
    int ncut = 1;
    const double roots[2] = {b != 0.0 ? -a / b : -1.0, c != 0.0 ? omega / c : -1.0};
    for (int k = 0; k < 2; ++k)
        if (roots[k] > xh && roots[k] < 1.0) cut[ncut++] = -log(roots[k]) / kc;
    if (ncut == 3 && cut[2] < cut[1]) {
        const double t = cut[1];
        cut[1] = cut[2];
        cut[2] = t;
    }
    cut[ncut++] = h;
    Parts p = {0.0, 0.0, 0.0, 0.0};
    for (int k = 0; k + 1 < ncut; ++k) {
        const double t1 = cut[k], t2 = cut[k + 1];
        if (t2 <= t1) continue;
        const double x1 = exp(-kc * t1), x2 = exp(-kc * t2), xm = exp(-0.5 * kc * (t1 + t2));
        const double I0 = t2 - t1, I1 = (x1 - x2) / kc, I2 = 0.5 * (x1 * x1 - x2 * x2) / kc;
        const double int_tau = a * I0 + b * I1;
        const double int_tau2 = a * a * I0 + 2.0 * a * b * I1 + b * b * I2;
        const double out = a * omega * I0 + (b * omega - a * c) * I1 - b * c * I2; /* ∫ torque dphi/dt */
        const double power_mid = (a + b * xm) * (omega - c * xm);
        const double g = current_gain(inst, power_mid);
        const double em = power_mid >= 0.0 ? out / M(eta_gear) : M(eta_gear) * out;
        const double joule = M(R) * g * g * int_tau2;
        p.el += joule + em;
        p.joule += joule;
        p.gear += em - out;
        p.impulse += int_tau;
    }
    return p;
}

fmi2Status model_do_step(ModelInstance* inst, double h) {
    Inputs in;
    fmi2Status status = read_inputs(inst, &in);
    const double tau0 = M(torque);
    Parts p = {0.0, 0.0, 0.0, 0.0};
    double tau1, speed1;
    if (in.held) { /* the brake holds the motor end: the spring follows the joint */
        tau1 = tau0 - M(k_s) * in.omega * h;
        p.impulse = tau0 * h - 0.5 * M(k_s) * in.omega * h * h;
        speed1 = 0.0;
    } else {
        const double a = in.tau_ref, b = tau0 - in.tau_ref, xh = exp(-M(K_c) * h);
        p = torque_loop_step(inst, a, b, in.omega, h);
        tau1 = a + b * xh;
        speed1 = in.omega - M(K_c) * b * xh / M(k_s);
    }
    const double mech = in.omega * p.impulse;
    const double demand = in.tau_ref * in.omega * h;
    if (demand > 0.0) M(E_unmet) += fmax(0.0, demand - mech);
    M(torque) = tau1;
    M(E_el) += p.el;
    M(E_mech) += mech;
    M(E_loss_joule) += p.joule;
    M(E_loss_gear) += p.gear;
    M(P_el) = p.el / h;
    M(limited) = in.limited;
    M(torque_mean) = p.impulse / h;
    compute_outputs(inst, speed1);
    return status;
}

/* ---- Model Exchange --------------------------------------------------------------------------- */

void model_derivatives(ModelInstance* inst, double dx[]) {
    Inputs in;
    (void)read_inputs(inst, &in);
    const double tau = M(torque);
    const double dtau = in.held ? -M(k_s) * in.omega : M(K_c) * (in.tau_ref - tau);
    const double speed = in.held ? 0.0 : in.omega + dtau / M(k_s);
    const double out = tau * speed;
    const double g = current_gain(inst, out);
    const double em = in.held ? 0.0 : (out >= 0.0 ? out / M(eta_gear) : M(eta_gear) * out);
    const double joule = in.held ? 0.0 : M(R) * g * g * tau * tau;
    const double p_demand = in.tau_ref * in.omega;
    M(der_torque) = dtau;
    M(der_E_el) = joule + em;
    M(der_E_mech) = tau * in.omega;
    M(der_E_loss_joule) = joule;
    M(der_E_loss_gear) = em - (in.held ? 0.0 : out);
    M(der_E_unmet) = p_demand > 0.0 ? fmax(0.0, (in.tau_ref - tau) * in.omega) : 0.0;
    const char* base = (const char*)&inst->M;
    for (int k = 0; k < MODEL_NX; ++k) dx[k] = *(const double*)(base + DER_OFFSET[k]);
}

void model_outputs(ModelInstance* inst) {
    double dx[MODEL_NX];
    model_derivatives(inst, dx);
    Inputs in;
    (void)read_inputs(inst, &in);
    M(P_el) = M(der_E_el);
    M(limited) = in.limited;
    compute_outputs(inst, in.held ? 0.0 : in.omega + M(der_torque) / M(k_s));
    M(torque_mean) = M(torque);
}

/* z0 changes sign with the torque: the current's gain switches with the gear power's direction. */
void model_event_indicators(ModelInstance* inst, double z[]) { z[0] = M(torque); }

int model_event_update(ModelInstance* inst) {
    (void)inst;
    return 0;
}
