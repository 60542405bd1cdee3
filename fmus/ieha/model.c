/* IEHA: Integrated Electro-Hydraulic Actuator of one HYDROID joint (thesis ch. 6, model.md §7), FMI 2.0 ME + CS.
 *
 * Circuit (gauge pressures, tank = 0):
 *
 *   motor (Ω const, η_m) ── shaft ──┬── pump: Q_p = D_p_max Ω e from line A to line B, e = E/E_max,
 *                                   │   leakage B→A, hydro-mechanical efficiency, idle drag
 *                                   └── storage pump-motor: tank ⇄ accumulator, Q_s = D_s_max Ω u_s
 *   carriage  dE/dt = (x_valve − E)/τ_c   (mechanical feedback: stops when it reaches the valve)
 *   valve     dx_valve/dt = (x_cmd − x_valve)/τ_v  (coil-driven micro-valve)
 *   passive distributor S (spool s ∈ [−1, 1] moving at most 2/T_31 up, 2/T_13 down towards a target set by
 *   a hysteretic relay on p_B − p_A):
 *     S1 (s > s_band):  B → chamber 1, chamber 2 → tank, A ← tank
 *     S2 (|s| ≤ s_band): both chambers blocked; A and B open to the tank (open centre)
 *     S3 (s < −s_band): A → chamber 2, chamber 1 → tank, B ← tank
 *   distributor D: normal (mode 0), or storage (mode 1): chamber ports cut (joint held), A, B → tank,
 *     the motor power goes to the storage pump-motor, which charges the accumulator
 *   rotary actuator: torque = D_a (p_1 − p_2) − friction; chambers (V_c/β) dp/dt = Σ Q ∓ D_a ω
 *   relief valves (all four nodes, and the accumulator) and anti-cavitation check valves from the tank
 *   accumulator: gas, polytropic p_abs = p0 (V0/(V0 − V_acc))^n
 *   torque controller: x_cmd = E_max clamp((D_a ω_lead + Q_leak(p_1 − p_2))/(D_p_max Ω) + K_p (e_τ + ∫e_τ/T_i)),
 *     e_τ = torque_ref − (D_a (p_1 − p_2) − friction): feedforward of the vane flow (ω led by the valve and
 *     carriage lags through a filtered derivative) and of the leakage, plus PI with conditional integration;
 *     in S2, or on the wrong side for the torque sign, it pumps towards the side the torque needs
 *   energy manager: keeps the motor at or below P_limit. Deficit (or, with reuse_in_normal, the whole shaft
 *     demand in normal mode) → the storage unit motors from the accumulator; surplus (storage mode, or
 *     charge_in_normal) → it pumps into the accumulator; by choice (charging, or reuse without a deficit) the
 *     unit is connected only while at least min_storage_efficiency of its flow outruns its own leakage; when
 *     neither can cover the demand, a power regulator caps the pump displacement and the valve command
 *     (limited = 1, warning)
 *
 * Lines A and B are quasi-static (their volume is lumped into the chambers); chambers and accumulator are
 * dynamic. Every branch is a linear (laminar) conductance, frozen over a sub-step.
 *
 * Integration (Co-Simulation): the step is cut into n = ceil(h/h_sub) sub-steps, h_sub =
 * min(h_sub_max, 2 V_c/(β G_dist)). In each sub-step
 *   - valve and carriage: exact solution of the two linear lags for the held command;
 *   - spool: exact solution of its saturated first-order law;
 *   - chambers + lines: the implicit midpoint rule (A-stable and energy-consistent:
 *     ½C(p₁² − p₀²) = C(p₁ − p₀)·p_mid)
 *     with the algebraic line pressures taken at the midpoint, one 4×4 linear solve; relief and
 *     anti-cavitation valves by an active set iterated until consistent;
 *   - accumulator: implicit midpoint on V_acc (scalar Newton), and its energy by the discrete gradient
 *     p_eff = ΔE_acc/ΔV_acc, so ΔE_acc = p_eff ΔV exactly.
 * Each loss is computed from its cause with the efforts used by the step (G Δp_mid², p_mid Q, …), so
 * E_el − E_mech − ΔE_stored − E_loss = 0 to rounding, at any step size. Model Exchange evaluates the same
 * branch laws at the state (the line pressures by the same linear solve with the chambers known).
 */
#include <math.h>
#include <string.h>

#include "fmu_common.h"

enum { N1 = 0, N2 = 1, NA = 2, NB = 3, NNODES = 4, TANK = -1 };
enum { KIND_LEAK, KIND_VALVE };
enum { IN_TORQUE, IN_OMEGA, IN_THETA, IN_MODE };
#define MAX_BRANCH 16
#define MAX_ACTIVE_SET_ITERATIONS 8

typedef struct {
    double tau_ref, omega;
    double tau_f; /* vane friction torque at omega */
    int storage;
} Inputs;

typedef struct {
    int i, j; /* j = TANK for a path to the tank */
    double G;
    int kind;
} Branch;

typedef struct {
    Branch br[MAX_BRANCH];
    int nbr;
    double Qp;   /* pump displacement flow A → B */
    double Qact; /* D_a ω: chamber 1 grows, chamber 2 shrinks */
} Network;

typedef struct {
    double leak, valve, relief; /* loss powers */
    double pump_hyd;            /* hydraulic power produced by the pump displacement, Q_p (p_B − p_A) */
    double act_hyd;             /* hydraulic power given to the vane, D_a ω (p_1 − p_2) */
} NetPower;

typedef struct {
    double u;       /* valve command in units of E_max, after limits */
    double err;     /* torque error */
    int integrate;  /* anti-windup: integrate the error */
    int limited;    /* power limiter binding */
    double margin;  /* e_lim − |u before the limiter| when pumping (event indicator), else 1 */
    double e_lim;   /* displacement stop of the power regulator (units of E_max), applies when pumping */
} Control;

/* ------------------------------------------------------------------------------------------------ */
/* inputs                                                                                           */

static double friction_torque(ModelInstance* inst, double omega);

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
    in->storage = mode > 0.5;
    in->tau_f = friction_torque(inst, in->omega);
    return warned ? fmi2Warning : fmi2OK;
}

/* ------------------------------------------------------------------------------------------------ */
/* components                                                                                       */

static double clamp(double x, double lo, double hi) { return x < lo ? lo : (x > hi ? hi : x); }

/* Openings of the passive distributor for spool position s: S1 side, S3 side, open centre. */
static void openings(ModelInstance* inst, double s, double* o1, double* o3, double* oc) {
    const double sb = M(s_band);
    *o1 = clamp((s - sb) / (1.0 - sb), 0.0, 1.0);
    *o3 = clamp((-s - sb) / (1.0 - sb), 0.0, 1.0);
    *oc = clamp(1.0 - fabs(s) / (sb + M(s_overlap)), 0.0, 1.0);
}

static int distributor_of(ModelInstance* inst, double s) { return s > M(s_band) ? 1 : (s < -M(s_band) ? 3 : 2); }

/* Spool target (−1: S3, 0: S2, +1: S1), a hysteretic relay on the pilot pressures dp = p_B − p_A: it leaves
 * S2 for S1 (S3) when dp exceeds +dp_switch (falls below −dp_switch) and stays there while p_B − p_A
 * (p_A − p_B) exceeds the centring-spring preload dp_switch/10, i.e. by the sign of p_A − p_B as in §6.3.2.
 * The target is a discrete state: CS updates it at each sub-step, ME at the events of the indicators z3..z6
 * (no sliding mode: re-entering a side needs dp_switch again). */
static double spool_target_update(ModelInstance* inst, double target, double dp, double eps) {
    /* eps > 0 (ME event update only): every threshold is taken eps closer on the side it is crossed from, so
     * an event located by the root finder a rounding short of its threshold still switches (otherwise the
     * indicator has changed sign, no further crossing comes, and the spool would stay where it was) */
    const double sw = M(dp_switch) - eps, hold = 0.1 * M(dp_switch) + eps;
    if (target > 0.5) return dp < -sw ? -1.0 : (dp < hold ? 0.0 : 1.0);
    if (target < -0.5) return dp > sw ? 1.0 : (dp > -hold ? 0.0 : -1.0);
    return dp > sw ? 1.0 : (dp < -sw ? -1.0 : 0.0);
}

/* ME: relaxation of the relay thresholds at an event (see spool_target_update). */
#define EVENT_THRESHOLD_EPS 1e-6

/* ds/dt: towards the target at most 2/T_31 upwards (S3 → S1) and 2/T_13 downwards (S1 → S3). */
static double spool_rate(ModelInstance* inst, double s, double target) {
    return clamp((target - s) / M(tau_spool), -2.0 / M(T_13), 2.0 / M(T_31));
}

/* Exact solution of ds/dt = spool_rate(s, target) over t. */
static double spool_advance(ModelInstance* inst, double s, double target, double t) {
    const double g = target - s;
    if (g == 0.0) return s;
    const double vmax = g > 0.0 ? 2.0 / M(T_31) : 2.0 / M(T_13);
    const double lin = vmax * M(tau_spool); /* distance below which the law is linear */
    double rest = t;
    double s1 = s;
    if (fabs(g) > lin) {
        const double t1 = (fabs(g) - lin) / vmax;
        if (t1 >= t) return s + copysign(vmax * t, g);
        s1 = target - copysign(lin, g);
        rest = t - t1;
    }
    return target - (target - s1) * exp(-rest / M(tau_spool));
}

static void add_branch(Network* net, int i, int j, double G, int kind) {
    if (G <= 0.0) return;
    Branch* b = &net->br[net->nbr++];
    b->i = i;
    b->j = j;
    b->G = G;
    b->kind = kind;
}

static void build_network(ModelInstance* inst, const Inputs* in, double s, double e_norm, Network* net) {
    net->nbr = 0;
    add_branch(net, NB, NA, M(G_leak_pump), KIND_LEAK);
    add_branch(net, N1, N2, M(G_leak_act), KIND_LEAK);
    add_branch(net, NA, TANK, M(G_spool_leak), KIND_LEAK);
    add_branch(net, NB, TANK, M(G_spool_leak), KIND_LEAK);
    if (in->storage) { /* D in storage position: chamber ports cut, pump lines to the tank */
        add_branch(net, NA, TANK, M(G_dist), KIND_VALVE);
        add_branch(net, NB, TANK, M(G_dist), KIND_VALVE);
    } else {
        double o1, o3, oc;
        openings(inst, s, &o1, &o3, &oc);
        const double G = M(G_dist);
        add_branch(net, NB, N1, G * o1, KIND_VALVE);
        add_branch(net, NA, TANK, G * o1, KIND_VALVE);
        add_branch(net, N2, TANK, G * o1, KIND_VALVE);
        add_branch(net, NA, N2, G * o3, KIND_VALVE);
        add_branch(net, NB, TANK, G * o3, KIND_VALVE);
        add_branch(net, N1, TANK, G * o3, KIND_VALVE);
        add_branch(net, NA, TANK, M(G_centre) * oc, KIND_VALVE);
        add_branch(net, NB, TANK, M(G_centre) * oc, KIND_VALVE);
    }
    net->Qp = M(D_p_max) * M(Omega) * e_norm;
    net->Qact = M(D_a) * in->omega;
}

/* Imposed inflows of the nodes (pump and vane displacement). */
static void sources(const Network* net, double src[NNODES]) {
    src[N1] = -net->Qact;
    src[N2] = net->Qact;
    src[NA] = -net->Qp;
    src[NB] = net->Qp;
}

/* Solve A y = b (n ≤ 4) by Gaussian elimination with partial pivoting. */
static void solve_linear(int n, double A[NNODES][NNODES], double b[NNODES], double y[NNODES]) {
    for (int k = 0; k < n; ++k) {
        int piv = k;
        for (int r = k + 1; r < n; ++r)
            if (fabs(A[r][k]) > fabs(A[piv][k])) piv = r;
        if (piv != k) {
            for (int c = 0; c < n; ++c) {
                const double t = A[k][c];
                A[k][c] = A[piv][c];
                A[piv][c] = t;
            }
            const double t = b[k];
            b[k] = b[piv];
            b[piv] = t;
        }
        for (int r = k + 1; r < n; ++r) {
            const double f = A[r][k] / A[k][k];
            if (f == 0.0) continue;
            for (int c = k; c < n; ++c) A[r][c] -= f * A[k][c];
            b[r] -= f * b[k];
        }
    }
    for (int k = n - 1; k >= 0; --k) {
        double acc = b[k];
        for (int c = k + 1; c < n; ++c) acc -= A[k][c] * y[c];
        y[k] = acc / A[k][k];
    }
}

/* Node efforts y. cap2h > 0: implicit midpoint — chambers unknown, y_c the midpoint pressure with
 * (2C/h)(y_c − p_c) = inflow(y). cap2h == 0: the chambers are known (y_c = p_c), only the lines are solved
 * (Model Exchange, outputs). Relief/anti-cavitation valves: active set in *relief / *anticav, iterated. */
static void solve_network(ModelInstance* inst, const Network* net, const double p_c[2], double cap2h,
                          unsigned* relief, unsigned* anticav, double y[NNODES]) {
    const int known = cap2h == 0.0;
    if (known) { /* the chambers' valves follow their known pressure */
        for (int c = 0; c < 2; ++c) {
            const unsigned bit = 1u << c;
            *relief = p_c[c] > M(p_relief) ? (*relief | bit) : (*relief & ~bit);
            *anticav = p_c[c] < 0.0 ? (*anticav | bit) : (*anticav & ~bit);
        }
    }
    double src[NNODES];
    sources(net, src);
    for (int it = 0; it < MAX_ACTIVE_SET_ITERATIONS; ++it) {
        double A[NNODES][NNODES] = {{0}};
        double b[NNODES];
        for (int n = 0; n < NNODES; ++n) b[n] = src[n];
        for (int k = 0; k < net->nbr; ++k) {
            const Branch* br = &net->br[k];
            A[br->i][br->i] += br->G;
            if (br->j != TANK) {
                A[br->j][br->j] += br->G;
                A[br->i][br->j] -= br->G;
                A[br->j][br->i] -= br->G;
            }
        }
        for (int n = 0; n < NNODES; ++n) {
            if (*relief & (1u << n)) {
                A[n][n] += M(G_relief);
                b[n] += M(G_relief) * M(p_relief);
            }
            if (*anticav & (1u << n)) A[n][n] += M(G_anticav);
        }
        for (int c = 0; c < 2; ++c) {
            if (known) {
                for (int k = 0; k < NNODES; ++k) A[c][k] = 0.0;
                A[c][c] = 1.0;
                b[c] = p_c[c];
            } else {
                A[c][c] += cap2h;
                b[c] += cap2h * p_c[c];
            }
        }
        solve_linear(NNODES, A, b, y);
        unsigned r = *relief, a = *anticav;
        for (int n = known ? 2 : 0; n < NNODES; ++n) {
            const unsigned bit = 1u << n;
            r = y[n] > M(p_relief) ? (r | bit) : (r & ~bit);
            a = y[n] < 0.0 ? (a | bit) : (a & ~bit);
        }
        if (r == *relief && a == *anticav) return;
        *relief = r;
        *anticav = a;
    }
}

/* Flows into the nodes and the power of every element at efforts y (same laws for ME and CS). */
static void network_flows(ModelInstance* inst, const Network* net, const double y[NNODES], unsigned relief,
                          unsigned anticav, double q[NNODES], NetPower* P) {
    double src[NNODES];
    sources(net, src);
    for (int n = 0; n < NNODES; ++n) q[n] = src[n];
    P->leak = P->valve = P->relief = 0.0;
    for (int k = 0; k < net->nbr; ++k) {
        const Branch* br = &net->br[k];
        const double dp = y[br->i] - (br->j == TANK ? 0.0 : y[br->j]);
        const double flow = br->G * dp; /* from i to j */
        q[br->i] -= flow;
        if (br->j != TANK) q[br->j] += flow;
        if (br->kind == KIND_LEAK) P->leak += flow * dp;
        else P->valve += flow * dp;
    }
    for (int n = 0; n < NNODES; ++n) {
        if (relief & (1u << n)) {
            const double flow = M(G_relief) * (y[n] - M(p_relief)); /* to the tank (effort 0) */
            q[n] -= flow;
            P->relief += flow * y[n];
        }
        if (anticav & (1u << n)) {
            const double flow = -M(G_anticav) * y[n]; /* from the tank */
            q[n] += flow;
            P->valve += flow * (0.0 - y[n]);
        }
    }
    P->pump_hyd = net->Qp * (y[NB] - y[NA]);
    P->act_hyd = net->Qact * (y[N1] - y[N2]);
}

/* Load flow through the distributor ports: (into chamber 1 + out of chamber 2)/2. */
static double load_flow(const Network* net, const double y[NNODES]) {
    double into1 = 0.0, outof2 = 0.0;
    for (int k = 0; k < net->nbr; ++k) {
        const Branch* br = &net->br[k];
        if (br->kind != KIND_VALVE) continue;
        const double flow = br->G * (y[br->i] - (br->j == TANK ? 0.0 : y[br->j]));
        if (br->j == N1) into1 += flow;
        if (br->i == N1) into1 -= flow;
        if (br->i == N2) outof2 += flow;
        if (br->j == N2) outof2 -= flow;
    }
    return 0.5 * (into1 + outof2);
}

/* ---- accumulator: p(V) gauge and E(V) = ∫_0^V p dV (relative to its precharge state) ---- */

static double acc_pressure(ModelInstance* inst, double V) {
    return M(p0_acc) * pow(M(V0_acc) / (M(V0_acc) - V), M(n_poly)) - M(p_atm);
}

static double acc_dpdV(ModelInstance* inst, double V) {
    const double Vg = M(V0_acc) - V;
    return M(n_poly) * M(p0_acc) * pow(M(V0_acc) / Vg, M(n_poly)) / Vg;
}

static double acc_energy(ModelInstance* inst, double V) {
    const double n = M(n_poly), r = M(V0_acc) / (M(V0_acc) - V);
    const double gas = fabs(n - 1.0) < 1e-12 ? M(p0_acc) * M(V0_acc) * log(r)
                                             : M(p0_acc) * M(V0_acc) / (n - 1.0) * expm1((n - 1.0) * log(r));
    return gas - M(p_atm) * V;
}

static double chamber_energy(ModelInstance* inst, double p1, double p2) {
    return 0.5 * (M(V_c) / M(beta)) * (p1 * p1 + p2 * p2);
}

static double friction_torque(ModelInstance* inst, double omega) {
    return M(b_visc) * omega + M(T_coulomb) * tanh(omega / M(omega_smooth));
}

/* The friction the torque controller compensates. Moving, it is the seal friction at omega. Near rest the
 * smoothed friction T_c tanh(omega/omega_s) is not yet developed, and compensating it at the measured omega
 * leaves the vane stuck: a demand below T_c then never starts the motion it asks for (the seal acts as a
 * damper T_c/omega_s, e.g. 157 N.m.s/rad at the ankle, against which the joint creeps at omega ~ tau_ref omega_s/T_c).
 * So, blended in over |omega| <~ 2 omega_s by w = exp(-(omega/(2 omega_s))^2), the controller expects the
 * friction of the motion the demand starts, T_c tanh(tau_ref/tau_direction) (break-away compensation). The
 * plant's friction is unchanged (friction_torque); tau_direction = 0 turns the compensation off. */
static double friction_compensation(ModelInstance* inst, double omega, double tau_ref) {
    const double moving = friction_torque(inst, omega);
    if (M(tau_direction) <= 0.0) return moving;
    const double r = omega / (2.0 * M(omega_smooth));
    const double w = exp(-r * r);
    return (1.0 - w) * moving + w * (M(b_visc) * omega + M(T_coulomb) * tanh(tau_ref / M(tau_direction)));
}

/* ---- shaft powers (ideal hydraulic → shaft) ---- */

static double machine_shaft(double ideal, double eta) { return ideal >= 0.0 ? ideal / eta : ideal * eta; }
static double motor_electric(double shaft, double eta) { return shaft >= 0.0 ? shaft / eta : shaft * eta; }

/* ---- torque controller with power limiter ---- */

/* The side the hydraulic torque tau_h needs: 1 (S1, positive), 3 (S3, negative), or the present one d within the
 * dead band. Connected (d = 1 or 3), the band to cross to the other side is widened by the torque an S2 passage of
 * side_hold_time costs: the vane moving at omega compresses the blocked chambers by beta D_a |omega| t / V_c. */
static int wanted_side(ModelInstance* inst, int d, double tau_h, double omega) {
    double band = 0.005 * M(tau_max);
    const int opposite = (d == 1 && tau_h < 0.0) || (d == 3 && tau_h > 0.0);
    if (opposite) band += M(beta) * M(D_a) * M(D_a) * fabs(omega) * M(side_hold_time) / M(V_c);
    return fabs(tau_h) > band ? (tau_h > 0.0 ? 1 : 3) : d;
}

static void controller(ModelInstance* inst, const Inputs* in, double p1, double p2, double pA, double pB, double s,
                       double V, double pacc, Control* c) {
    double u;
    c->err = 0.0;
    c->integrate = 0;
    c->limited = 0;
    c->margin = 1.0;
    c->e_lim = HUGE_VAL;
    if (in->storage) u = 0.0; /* joint held: the pump idles */
    else if (M(control) == 1) u = M(valve_cmd_manual);
    else {
        /* the friction expected at the rate predicted friction_lead ahead (omega_f's filtered derivative): the
         * hydraulic torque then reverses with the seal friction when the motion does, not an S2 passage later */
        const double omega_ahead = in->omega + M(friction_lead) * (in->omega - M(omega_f)) / M(tau_omega_filter);
        const double tau_f_hat = friction_compensation(inst, omega_ahead, in->tau_ref);
        c->err = in->tau_ref - (M(D_a) * (p1 - p2) - tau_f_hat); /* on the joint torque */
        const int d = distributor_of(inst, s);
        double tau_h_ref = in->tau_ref + tau_f_hat; /* hydraulic torque needed */
        const int want = wanted_side(inst, d, tau_h_ref, in->omega);
        if (M(side_hold_time) > 0.0 && d == want && d != 2 && (d == 1 ? tau_h_ref < 0.0 : tau_h_ref > 0.0)) {
            /* held on its side against a small opposite demand (side_hold_time): aim at the pilot hold pressure,
             * which keeps the distributor there, instead of draining the side into S2 */
            const double hold = 0.2 * M(dp_switch) * M(D_a);
            tau_h_ref = d == 1 ? hold : -hold;
            c->err = tau_h_ref - M(D_a) * (p1 - p2);
        }
        /* vane flow feedforward, led by the valve and carriage lags with the filtered derivative of omega */
        const double omega_dot = (in->omega - M(omega_f)) / M(tau_omega_filter);
        const double ff = M(D_a) * (in->omega + (M(tau_valve) + M(tau_carriage)) * omega_dot) / (M(D_p_max) * M(Omega));
        if (d == 2 && want == 2) {
            u = M(K_p) * c->err; /* no torque asked for: hold (S2) unless the error grows */
        } else if (d == 2 || d != want) {
            /* Actuator cut off (S2), or connected on the wrong side for the torque sign: pump towards the side
             * of the needed torque whatever the present error (in S2 the vane may lock in any torque), with
             * at least enough flow to open S2's centre by 1.5 dp_switch, plus the vane flow when it drains
             * the connected chamber (on the wrong side, feeding it would hold the distributor there). */
            const double dir = want == 1 ? 1.0 : -1.0;
            /* connected on the wrong side, the pilot pressure builds across that side's open paths (A or B to the
             * tank, G_dist at full opening), not across the centre: with the side hold, the flow for 1.5 dp_switch
             * there (else the command hovers at the threshold and the spool cycles S1 <-> S3) */
            double o1, o3, oc;
            openings(inst, s, &o1, &o3, &oc);
            const double G_pilot = d != 2 && M(side_hold_time) > 0.0 ? M(G_dist) * (d == 1 ? o1 : o3) : M(G_centre);
            const double pilot = 1.5 * M(dp_switch) * fmax(G_pilot, M(G_centre)) / (M(D_p_max) * M(Omega));
            u = dir * fmax(pilot, dir * M(K_p) * c->err);
            if (d != 2) u += want == 1 ? fmax(ff, 0.0) : fmin(ff, 0.0);
        } else {
            /* feedforward: the vane flow D_a ω plus the leakage at the present load pressure (p_1 − p_2) */
            const double leak = (M(G_leak_pump) + M(G_leak_act) + M(G_spool_leak)) * (p1 - p2);
            u = ff + leak / (M(D_p_max) * M(Omega)) + M(K_p) * (c->err + M(ctrl_I) / M(ctrl_Ti));
        }
        /* anti-windup: integrate only near the reference (|error| < 5 pct of tau_max), and never while the
         * command saturates or the actuator is cut off (S2) */
        c->integrate = distributor_of(inst, s) != 2 && fabs(c->err) < 0.05 * M(tau_max) &&
                       !((u > 1.0 && c->err > 0.0) || (u < -1.0 && c->err < 0.0));
    }
    u = clamp(u, -1.0, 1.0);
    const double dp = pB - pA;
    if (!in->storage) { /* when pumping, the motor and the accumulator cap the hydraulic power */
        const double from_acc = M(eta_hm_storage) * M(D_s_max) * M(Omega) * fmax(pacc, 0.0) *
                                clamp(V / (0.01 * M(V0_acc)), 0.0, 1.0);
        const double shaft = M(P_limit) * M(eta_motor) - M(T_drag) * M(Omega) + from_acc;
        const double e_lim = fmax(shaft, 0.0) * M(eta_hm_pump) / (M(D_p_max) * M(Omega) * fabs(dp));
        c->e_lim = e_lim;
        if (u * dp > 0.0) c->margin = e_lim - fabs(u);
        if (u * dp > 0.0 && fabs(u) > e_lim) {
            u = copysign(e_lim, u);
            c->limited = 1;
            if (c->err * u > 0.0) c->integrate = 0;
        }
    }
    c->u = u;
}

/* Effective pump displacement: the power regulator's stop caps |e| at e_lim while the pump pumps
 * (e (p_B − p_A) > 0), instantly; the carriage itself keeps following the valve. */
static double effective_displacement(double e, double pA, double pB, double e_lim) {
    return e * (pB - pA) > 0.0 ? clamp(e, -e_lim, e_lim) : e;
}

/* ---- energy manager: storage pump-motor command u_s (> 0 charges) ---- */

static double manager(ModelInstance* inst, const Inputs* in, double e_norm, double pA, double pB, double V,
                      double pacc) {
    if (pacc <= 0.0) return 0.0;
    const double ideal = M(D_p_max) * M(Omega) * e_norm * (pB - pA);
    const double shaft = machine_shaft(ideal, M(eta_hm_pump)) + M(T_drag) * M(Omega);
    const double deficit = shaft - M(P_limit) * M(eta_motor);
    const double full = M(D_s_max) * M(Omega) * pacc; /* ideal power of the unit at full displacement */
    /* normal mode: the unit motors from the accumulator and covers the deficit above P_limit, or with
     * reuse_in_normal = 1 the whole shaft demand (the stored energy is spent first, in the next swing);
     * it can give at most η_s·full, tapered over the last 1 pct of V0 */
    const double cover = M(reuse_in_normal) ? shaft : deficit;
    const double leak = M(G_leak_storage) * pacc; /* the unit's leakage while connected */
    if (!in->storage && cover > 0.0) {
        const double u = -fmin(cover, M(eta_hm_storage) * full * clamp(V / (0.01 * M(V0_acc)), 0.0, 1.0)) /
                         (M(eta_hm_storage) * full);
        /* a deficit above P_limit is always covered; the optional reuse (reuse_in_normal, no deficit) only while
         * at least min_storage_efficiency of what leaves the accumulator reaches the shaft */
        const double flow = -u * M(D_s_max) * M(Omega);
        return deficit > 0.0 || flow >= M(min_storage_efficiency) * (flow + leak) ? u : 0.0;
    }
    if ((in->storage || M(charge_in_normal)) && deficit < 0.0) {
        const double u = fmin(1.0, -deficit * M(eta_hm_storage) / full) *
                         clamp((M(p_acc_max) - pacc) / (0.01 * M(p_acc_max)), 0.0, 1.0);
        /* it charges only while at least min_storage_efficiency of its flow reaches the accumulator, otherwise it
         * stays disconnected (the taper alone would hold it connected at zero net flow near p_acc_max, its leak
         * turned into heat by the motor) */
        const double flow = M(D_s_max) * M(Omega) * u;
        return u > 0.0 && flow - leak >= M(min_storage_efficiency) * flow ? u : 0.0;
    }
    return 0.0;
}

/* ------------------------------------------------------------------------------------------------ */

void model_reset(ModelInstance* inst) {
    S(cached_h) = -1.0;
    S(cached_V) = -1.0;
    S(last_distributor) = 2;
}

#define CHECK(cond, name, what)                                                                                    \
    do {                                                                                                           \
        if (!(cond)) {                                                                                             \
            log_error(inst, "invalid parameter %s = %g: %s", #name, (double)M(name), what);                        \
            ++bad;                                                                                                 \
        }                                                                                                          \
    } while (0)
#define POSITIVE(name) CHECK(M(name) > 0.0 && isfinite(M(name)), name, "must be finite and > 0")
#define NONNEG(name) CHECK(M(name) >= 0.0 && isfinite(M(name)), name, "must be finite and >= 0")
#define EFFICIENCY(name) CHECK(M(name) > 0.0 && M(name) <= 1.0, name, "an efficiency must be in (0, 1]")

static int check_tunables(ModelInstance* inst) {
    int bad = 0;
    NONNEG(P_limit);
    CHECK(M(charge_in_normal) == 0 || M(charge_in_normal) == 1, charge_in_normal, "must be 0 or 1");
    CHECK(M(reuse_in_normal) == 0 || M(reuse_in_normal) == 1, reuse_in_normal, "must be 0 or 1");
    CHECK(!(M(reuse_in_normal) && M(charge_in_normal)), reuse_in_normal,
          "charge_in_normal and reuse_in_normal exclude each other (normal mode either charges or spends)");
    CHECK(M(control) == 0 || M(control) == 1, control, "must be 0 (torque control) or 1 (manual valve)");
    CHECK(fabs(M(valve_cmd_manual)) <= 1.0, valve_cmd_manual, "must be in [-1, 1]");
    return bad;
}

int model_check_parameters(ModelInstance* inst) {
    int bad = check_tunables(inst);
    POSITIVE(Omega);
    EFFICIENCY(eta_motor);
    POSITIVE(D_p_max);
    POSITIVE(E_max);
    EFFICIENCY(eta_hm_pump);
    NONNEG(G_leak_pump);
    NONNEG(T_drag);
    POSITIVE(tau_valve);
    POSITIVE(tau_carriage);
    POSITIVE(G_dist);
    NONNEG(G_centre);
    POSITIVE(G_spool_leak);
    CHECK(M(s_band) > 0.0 && M(s_band) < 1.0, s_band, "must be in (0, 1)");
    CHECK(M(s_overlap) >= 0.0 && M(s_band) + M(s_overlap) <= 1.0, s_overlap,
          "must be >= 0 with s_band + s_overlap <= 1");
    NONNEG(dp_switch);
    POSITIVE(T_13);
    POSITIVE(T_31);
    POSITIVE(tau_spool);
    POSITIVE(D_a);
    POSITIVE(V_c);
    POSITIVE(beta);
    NONNEG(G_leak_act);
    NONNEG(b_visc);
    NONNEG(T_coulomb);
    NONNEG(tau_direction);
    NONNEG(side_hold_time);
    NONNEG(friction_lead);
    POSITIVE(omega_smooth);
    NONNEG(J_act);
    POSITIVE(p_relief);
    POSITIVE(G_relief);
    POSITIVE(G_anticav);
    POSITIVE(V0_acc);
    POSITIVE(p_atm);
    CHECK(M(p0_acc) > M(p_atm) && isfinite(M(p0_acc)), p0_acc, "absolute precharge must exceed p_atm");
    CHECK(M(n_poly) >= 1.0 && M(n_poly) <= 2.0, n_poly, "polytropic exponent must be in [1, 2]");
    CHECK(M(V_acc_start) >= 0.0 && M(V_acc_start) < 0.9 * M(V0_acc), V_acc_start, "must be in [0, 0.9*V0_acc)");
    POSITIVE(p_relief_acc);
    POSITIVE(G_relief_acc);
    CHECK(M(p_acc_max) > M(p0_acc) - M(p_atm) && M(p_acc_max) <= M(p_relief_acc), p_acc_max,
          "must lie between the gauge precharge and p_relief_acc");
    POSITIVE(D_s_max);
    EFFICIENCY(eta_hm_storage);
    CHECK(M(min_storage_efficiency) >= 0.0 && M(min_storage_efficiency) <= 1.0, min_storage_efficiency,
          "must be in [0, 1]");
    NONNEG(G_leak_storage);
    POSITIVE(ctrl_bandwidth);
    POSITIVE(ctrl_Ti);
    POSITIVE(tau_max);
    POSITIVE(omega_max);
    CHECK(isfinite(M(theta_min)) && isfinite(M(theta_max)) && M(theta_min) < M(theta_max), theta_min,
          "must be finite and below theta_max");
    POSITIVE(h_sub_max);
    POSITIVE(tau_omega_filter);
    return bad;
}

fmi2Status model_tunable_changed(ModelInstance* inst, fmi2ValueReference vr) {
    (void)vr;
    return check_tunables(inst) ? fmi2Error : fmi2OK;
}

/* Line pressures and the other algebraic outputs at the current state. */
static double me_lines(ModelInstance* inst, const Inputs* in, Network* net, double y[NNODES], unsigned* relief,
                       unsigned* anticav, Control* c);

static void algebraic_outputs(ModelInstance* inst, const Inputs* in) {
    Network net;
    double y[NNODES];
    unsigned relief, anticav;
    Control c;
    (void)me_lines(inst, in, &net, y, &relief, &anticav, &c);
    M(p_A) = y[NA];
    M(p_B) = y[NB];
    M(Q_load) = load_flow(&net, y);
    M(p_acc) = acc_pressure(inst, M(V_acc));
    M(torque) = M(D_a) * (M(p_1) - M(p_2)) - in->tau_f;
    M(torque_mean) = M(torque); /* ME and initialisation; a CS step sets its mean after this */
    M(E_stored) = acc_energy(inst, M(V_acc)) + chamber_energy(inst, M(p_1), M(p_2));
    M(E_loss) = M(E_loss_motor) + M(E_loss_pump) + M(E_loss_leak) + M(E_loss_valve) + M(E_loss_relief) +
                M(E_loss_friction);
}

void model_initialize(ModelInstance* inst) {
    M(J_reflected) = M(J_act);
    M(K_p) = M(ctrl_bandwidth) * (M(V_c) / M(beta)) / (M(D_a) * M(D_p_max) * M(Omega));
    M(h_sub) = fmin(M(h_sub_max), 2.0 * M(V_c) / (M(beta) * M(G_dist)));
    M(p_1) = M(p_2) = 0.0;
    M(V_acc) = M(V_acc_start);
    M(x_valve) = M(eccentricity) = M(spool) = M(ctrl_I) = 0.0;
    M(omega_f) = fmin(fmax(M(omega), -M(omega_max)), M(omega_max));
    M(E_el) = M(E_mech) = M(E_loss_motor) = M(E_loss_pump) = M(E_loss_leak) = M(E_loss_valve) = 0.0;
    M(E_loss_relief) = M(E_loss_friction) = M(E_acc_in) = M(E_acc_out) = M(E_unmet) = 0.0;
    M(P_el) = 0.0;
    Inputs in;
    (void)read_inputs(inst, &in);
    S(last_mode) = in.storage;
    algebraic_outputs(inst, &in);
    M(distributor) = distributor_of(inst, M(spool));
    S(last_distributor) = M(distributor);
    Control c;
    controller(inst, &in, M(p_1), M(p_2), M(p_A), M(p_B), M(spool), M(V_acc), M(p_acc), &c);
    M(limited) = c.limited;
}

/* Report the onset of power limiting (at most once per WARN_INTERVAL of simulated time; the onsets in
 * between are counted in the next report). Returns 1 if a warning was logged. */
#define WARN_INTERVAL 1.0
static int note_limited(ModelInstance* inst, int limited, const Inputs* in) {
    const int onset = limited && !S(limited_latch);
    S(limited_latch) = limited;
    if (!onset) return 0;
    if (S(limit_reports) > 0 && inst->time - S(last_limit_report) < WARN_INTERVAL) {
        ++S(limit_onsets);
        return 0;
    }
    log_warning(inst,
                "t = %g s: power demand not met: torque_ref = %g N.m at omega = %g rad/s needs more than "
                "P_limit = %g W plus the accumulator can give (p_acc = %g Pa, V_acc = %g m3); pump displacement capped (%d more "
                "onsets since the last report)",
                inst->time, in->tau_ref, in->omega, M(P_limit), acc_pressure(inst, M(V_acc)), M(V_acc),
                S(limit_onsets));
    S(last_limit_report) = inst->time;
    ++S(limit_reports);
    S(limit_onsets) = 0;
    return 1;
}

static void note_events(ModelInstance* inst, const Inputs* in) {
    if (in->storage != S(last_mode))
        log_event(inst, "t = %g s: distributor D -> %s mode", inst->time, in->storage ? "storage" : "normal");
    S(last_mode) = in->storage;
    if (M(distributor) != S(last_distributor))
        log_event(inst, "t = %g s: passive distributor S%d -> S%d", inst->time, S(last_distributor), M(distributor));
    S(last_distributor) = M(distributor);
}

/* ---- Co-Simulation ---------------------------------------------------------------------------- */

static void cache_substep(ModelInstance* inst, double h) {
    if (h == S(cached_h)) return;
    const double tv = M(tau_valve), tc = M(tau_carriage);
    S(ev) = exp(-h / tv);
    S(ec) = exp(-h / tc);
    S(ew) = exp(-h / M(tau_omega_filter));
    S(mean_c) = tc * (1.0 - S(ec)) / h;
    if (fabs(tv - tc) > 1e-9 * tc) {
        const double f = tv / (tv - tc);
        S(kap) = f * (S(ev) - S(ec));
        S(mean_k) = f * (tv * (1.0 - S(ev)) - tc * (1.0 - S(ec))) / h;
    } else { /* equal time constants: (t/τ) e^(−t/τ) */
        S(kap) = h / tc * S(ec);
        S(mean_k) = (tc * (1.0 - S(ec)) - h * S(ec)) / h;
    }
    S(cached_h) = h;
}

/* One accumulator sub-step; returns the ideal hydraulic energy given to it by the storage unit. */
static double accumulator_substep(ModelInstance* inst, double u_s, double h) {
    const double V = M(V_acc);
    const double p0 = V == S(cached_V) ? S(cached_pacc) : acc_pressure(inst, V);
    const int connected = u_s != 0.0;
    if (!connected && p0 <= M(p_relief_acc)) return 0.0; /* isolated and below the relief: nothing moves */
    double dVd = M(D_s_max) * M(Omega) * u_s * h;          /* displaced by the unit (into the accumulator) */
    if (V + dVd < 0.0) dVd = -V;
    const double Gl = connected ? M(G_leak_storage) : 0.0;
    double Vn = V + dVd;
    double dVl = 0.0, dVr = 0.0;
    for (int it = 0; it < 20; ++it) { /* Newton on Vn − V − dVd + h q_out((V + Vn)/2) = 0 */
        const double Vm = 0.5 * (V + Vn), pm = acc_pressure(inst, Vm);
        const double over = pm - M(p_relief_acc);
        dVl = h * Gl * pm;
        dVr = over > 0.0 ? h * M(G_relief_acc) * over : 0.0;
        const double f = Vn - V - dVd + dVl + dVr;
        const double fp = 1.0 + 0.5 * h * (Gl + (over > 0.0 ? M(G_relief_acc) : 0.0)) * acc_dpdV(inst, Vm);
        const double step = f / fp;
        Vn = clamp(Vn - step, 0.0, 0.95 * M(V0_acc));
        if (fabs(step) < 1e-15 * M(V0_acc)) break;
    }
    { /* outflows at the converged midpoint; mass balance exact */
        const double pm = acc_pressure(inst, 0.5 * (V + Vn));
        dVl = h * Gl * pm;
        dVr = pm > M(p_relief_acc) ? h * M(G_relief_acc) * (pm - M(p_relief_acc)) : 0.0;
        Vn = V + dVd - dVl - dVr;
        if (Vn < 0.0) { /* cannot give more than it holds: the unit displaces less */
            dVd -= Vn;
            Vn = 0.0;
        }
    }
    const double dV = Vn - V;
    const double dE = acc_energy(inst, Vn) - acc_energy(inst, V);
    const double p_eff = fabs(dV) > 1e-14 * M(V0_acc) ? dE / dV : acc_pressure(inst, V); /* discrete gradient */
    M(V_acc) = Vn;
    M(E_loss_leak) += p_eff * dVl;
    M(E_loss_relief) += p_eff * dVr;
    return p_eff * dVd;
}

fmi2Status model_do_step(ModelInstance* inst, double h) {
    Inputs in;
    fmi2Status status = read_inputs(inst, &in);
    const int n = (int)ceil(h / M(h_sub) - 1e-9);
    const double hs = h / (n > 0 ? n : 1);
    cache_substep(inst, hs);
    const double cap2h = 2.0 * (M(V_c) / M(beta)) / hs;
    const double tau_f = in.tau_f;
    double pA = M(p_A), pB = M(p_B);
    double E_el0 = M(E_el);
    double impulse = 0.0; /* ∫ torque dt over the step, midpoint torque of each sub-step (as E_mech) */
    int limited_any = 0;

    for (int k = 0; k < (n > 0 ? n : 1); ++k) {
        const double p1 = M(p_1), p2 = M(p_2), V = M(V_acc);
        if (V != S(cached_V)) { /* p_acc only changes with V_acc: skip the pow() while the accumulator rests */
            S(cached_V) = V;
            S(cached_pacc) = acc_pressure(inst, V);
        }
        const double pacc = S(cached_pacc);
        Control c;
        controller(inst, &in, p1, p2, pA, pB, M(spool), V, pacc, &c);
        const double e0 = effective_displacement(M(eccentricity) / M(E_max), pA, pB, c.e_lim);
        limited_any |= c.limited || e0 != M(eccentricity) / M(E_max);
        const double u_s = manager(inst, &in, e0, pA, pB, V, pacc);

        /* valve and carriage: exact for the held command; omega filter: exact for the held omega */
        const double xc = c.u * M(E_max);
        const double dv = M(x_valve) - xc, de = M(eccentricity) - xc;
        const double e_raw_mean = (xc + de * S(mean_c) + dv * S(mean_k)) / M(E_max);
        const double e_mean = effective_displacement(e_raw_mean, pA, pB, c.e_lim);
        M(x_valve) = xc + dv * S(ev);
        M(eccentricity) = xc + de * S(ec) + dv * S(kap);
        M(omega_f) = in.omega + (M(omega_f) - in.omega) * S(ew);

        /* spool: exact; the openings are frozen at its mid-sub-step position */
        S(spool_target) = spool_target_update(inst, S(spool_target), pB - pA, 0.0);
        const double target = S(spool_target);
        const double s_mid = spool_advance(inst, M(spool), target, 0.5 * hs);
        M(spool) = spool_advance(inst, M(spool), target, hs);

        /* chambers and lines: implicit midpoint */
        Network net;
        build_network(inst, &in, s_mid, e_mean, &net);
        const double pc[2] = {p1, p2};
        double y[NNODES], q[NNODES];
        solve_network(inst, &net, pc, cap2h, &S(relief_on), &S(anticav_on), y);
        NetPower P;
        network_flows(inst, &net, y, S(relief_on), S(anticav_on), q, &P);
        M(p_1) = 2.0 * y[N1] - p1;
        M(p_2) = 2.0 * y[N2] - p2;
        pA = y[NA];
        pB = y[NB];

        /* accumulator and storage unit */
        const double acc_ideal = accumulator_substep(inst, u_s, hs);
        const double acc_shaft = machine_shaft(acc_ideal, M(eta_hm_storage));
        if (acc_ideal >= 0.0) M(E_acc_in) += acc_ideal;
        else M(E_acc_out) -= acc_ideal;

        /* shaft, motor */
        const double pump_ideal = P.pump_hyd * hs;
        const double pump_shaft = machine_shaft(pump_ideal, M(eta_hm_pump));
        const double drag = M(T_drag) * M(Omega) * hs;
        const double shaft = pump_shaft + drag + acc_shaft;
        const double el = motor_electric(shaft, M(eta_motor));
        M(E_el) += el;
        M(E_loss_motor) += el - shaft;
        M(E_loss_pump) += (pump_shaft - pump_ideal) + drag + (acc_shaft - acc_ideal);
        M(E_loss_leak) += P.leak * hs;
        M(E_loss_valve) += P.valve * hs;
        M(E_loss_relief) += P.relief * hs;

        /* vane */
        const double tau_mid = M(D_a) * (y[N1] - y[N2]) - tau_f;
        M(E_mech) += (P.act_hyd - tau_f * in.omega) * hs;
        impulse += tau_mid * hs;
        M(E_loss_friction) += tau_f * in.omega * hs;
        if (in.tau_ref * in.omega > 0.0) M(E_unmet) += fmax(0.0, (in.tau_ref - tau_mid) * in.omega) * hs;

        if (c.integrate) M(ctrl_I) += c.err * hs;
        if (k + 1 < n) { /* the next sub-step starts from the lines at this one's end state, as the next step does */
            Network end;
            double ye[NNODES];
            unsigned relief, anticav;
            Control ce;
            (void)me_lines(inst, &in, &end, ye, &relief, &anticav, &ce);
            pA = ye[NA];
            pB = ye[NB];
        }
    }
    M(P_el) = (M(E_el) - E_el0) / h;
    M(distributor) = distributor_of(inst, M(spool));
    algebraic_outputs(inst, &in);
    M(torque_mean) = impulse / h;
    M(limited) = limited_any;
    if (note_limited(inst, limited_any, &in)) status = fmi2Warning;
    note_events(inst, &in);
    return status;
}

/* ---- Model Exchange --------------------------------------------------------------------------- */

/* ME: the effective displacement depends on the line pressures, which depend on it: two passes. */
static double me_lines(ModelInstance* inst, const Inputs* in, Network* net, double y[NNODES], unsigned* relief,
                       unsigned* anticav, Control* c) {
    const double pc[2] = {M(p_1), M(p_2)};
    const double e_raw = M(eccentricity) / M(E_max);
    double e = e_raw;
    for (int pass = 0; pass < 2; ++pass) {
        build_network(inst, in, M(spool), e, net);
        *relief = S(relief_on);
        *anticav = S(anticav_on);
        solve_network(inst, net, pc, 0.0, relief, anticav, y);
        controller(inst, in, M(p_1), M(p_2), y[NA], y[NB], M(spool), M(V_acc), acc_pressure(inst, M(V_acc)), c);
        const double e_new = effective_displacement(e_raw, y[NA], y[NB], c->e_lim);
        if (e_new == e) break;
        e = e_new;
    }
    return e;
}

void model_derivatives(ModelInstance* inst, double dx[]) {
    Inputs in;
    (void)read_inputs(inst, &in);
    Network net;
    double y[NNODES], q[NNODES];
    unsigned relief, anticav;
    Control c;
    const double e = me_lines(inst, &in, &net, y, &relief, &anticav, &c);
    NetPower P;
    network_flows(inst, &net, y, relief, anticav, q, &P);
    const double C = M(V_c) / M(beta);
    const double V = M(V_acc), pacc = acc_pressure(inst, V);

    const double u_s = manager(inst, &in, e, y[NA], y[NB], V, pacc);
    M(der_omega_f) = (in.omega - M(omega_f)) / M(tau_omega_filter);

    /* accumulator */
    const double Qd = M(D_s_max) * M(Omega) * u_s;
    const double Ql = u_s != 0.0 ? M(G_leak_storage) * pacc : 0.0;
    const double Qr = pacc > M(p_relief_acc) ? M(G_relief_acc) * (pacc - M(p_relief_acc)) : 0.0;
    const double acc_ideal = pacc * Qd;
    const double acc_shaft = machine_shaft(acc_ideal, M(eta_hm_storage));

    const double pump_shaft = machine_shaft(P.pump_hyd, M(eta_hm_pump));
    const double drag = M(T_drag) * M(Omega);
    const double shaft = pump_shaft + drag + acc_shaft;
    const double el = motor_electric(shaft, M(eta_motor));
    const double tau_f = in.tau_f;
    const double torque = M(D_a) * (M(p_1) - M(p_2)) - tau_f;

    M(der_p_1) = q[N1] / C;
    M(der_p_2) = q[N2] / C;
    M(der_V_acc) = Qd - Ql - Qr;
    M(der_x_valve) = (c.u * M(E_max) - M(x_valve)) / M(tau_valve);
    M(der_eccentricity) = (M(x_valve) - M(eccentricity)) / M(tau_carriage);
    M(der_spool) = spool_rate(inst, M(spool), S(spool_target));
    M(der_ctrl_I) = c.integrate ? c.err : 0.0;
    M(der_E_el) = el;
    M(der_E_mech) = P.act_hyd - tau_f * in.omega;
    M(der_E_loss_motor) = el - shaft;
    M(der_E_loss_pump) = (pump_shaft - P.pump_hyd) + drag + (acc_shaft - acc_ideal);
    M(der_E_loss_leak) = P.leak + pacc * Ql;
    M(der_E_loss_valve) = P.valve;
    M(der_E_loss_relief) = P.relief + pacc * Qr;
    M(der_E_loss_friction) = tau_f * in.omega;
    M(der_E_acc_in) = fmax(acc_ideal, 0.0);
    M(der_E_acc_out) = fmax(-acc_ideal, 0.0);
    M(der_E_unmet) = in.tau_ref * in.omega > 0.0 ? fmax(0.0, (in.tau_ref - torque) * in.omega) : 0.0;
    const char* base = (const char*)&inst->M;
    for (int k = 0; k < MODEL_NX; ++k) dx[k] = *(const double*)(base + DER_OFFSET[k]);
}

void model_outputs(ModelInstance* inst) {
    double dx[MODEL_NX];
    model_derivatives(inst, dx);
    Inputs in;
    (void)read_inputs(inst, &in);
    M(P_el) = M(der_E_el);
    algebraic_outputs(inst, &in);
}

/* z0, z1: the spool crosses the S2 band edges; z2: the power limiter starts or stops binding;
 * z3..z6: the pilot pressure p_B − p_A crosses the thresholds of the spool target (±dp_switch, ±dp_switch/10). */
void model_event_indicators(ModelInstance* inst, double z[]) {
    Inputs in;
    (void)read_inputs(inst, &in);
    if (inst->dirty) model_outputs(inst), inst->dirty = 0;
    z[0] = M(spool) - M(s_band);
    z[1] = M(spool) + M(s_band);
    Control c;
    controller(inst, &in, M(p_1), M(p_2), M(p_A), M(p_B), M(spool), M(V_acc), M(p_acc), &c);
    z[2] = c.margin;
    const double dp = M(p_B) - M(p_A), sw = M(dp_switch);
    z[3] = dp - sw;
    z[4] = dp + sw;
    z[5] = dp - 0.1 * sw;
    z[6] = dp + 0.1 * sw;
}

int model_event_update(ModelInstance* inst) {
    Inputs in;
    (void)read_inputs(inst, &in);
    algebraic_outputs(inst, &in);
    S(spool_target) = spool_target_update(inst, S(spool_target), M(p_B) - M(p_A),
                                          EVENT_THRESHOLD_EPS * M(dp_switch));
    M(distributor) = distributor_of(inst, M(spool));
    Control c;
    controller(inst, &in, M(p_1), M(p_2), M(p_A), M(p_B), M(spool), M(V_acc), M(p_acc), &c);
    M(limited) = c.limited;
    (void)note_limited(inst, c.limited, &in);
    note_events(inst, &in);
    return 0;
}
