"""GearedDC: a geared DC motor with a current loop and a holding brake, written with pythonfmu (a third-party FMU
exporter) the way an actuator designer would, with the common interface of fmus/README.md. The tests export it
(``pythonfmu build``), check it (``hydroid fmus check``) and walk it through a study file.

Current loop di/dt = (i_ref − i)/tau_i, integrated exactly over a step with i_ref and ω held; winding v = R i + K_t N ω
(no inductance, so E_stored = 0); gearbox motoring τ = η N K_t i, back-driven N K_t i / η; brake (mode 1) holds with
τ = torque_ref where that opposes the motion, i_ref = 0. Energy: E_el = ∫ v i dt, E_loss = E_loss_joule +
E_loss_gear + E_loss_brake, so E_el − E_mech − E_loss = 0 to rounding. ``BEHAVIOUR`` selects a misbehaving variant for
the tests: ``"error_at"`` makes doStep fail (pythonfmu returns fmi2Discard) from t = ERROR_AT on.
"""

import math

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real
from pythonfmu.enums import Fmi2Status

BEHAVIOUR = "conforming"
ERROR_AT = 0.05

_OUTPUTS = (
    "torque",
    "P_el",
    "E_el",
    "E_mech",
    "E_loss",
    "E_stored",
    "E_unmet",
    "torque_mean",
    "current",
    "E_loss_joule",
    "E_loss_gear",
    "E_loss_brake",
)
_PARAMETERS = {
    "K_t": 0.0549,
    "R": 0.372,
    "N": 100.0,
    "eta": 0.8,
    "tau_i": 5e-4,
    "i_max": 29.5,
    "tau_max": 108.0,
    "tau_brake_max": 162.0,
}


class GearedDC(Fmi2Slave):
    author = "hydroid tests"
    description = "geared DC motor, current loop and holding brake (common actuator interface)"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.torque_ref = self.omega = self.theta = 0.0
        self.mode = 0
        self.limited = 0
        for name in _OUTPUTS:
            setattr(self, name, 0.0)
        for name, value in _PARAMETERS.items():
            setattr(self, name, value)
        for name in ("torque_ref", "omega", "theta"):
            self.register_variable(Real(name, causality=Fmi2Causality.input))
        self.register_variable(Integer("mode", causality=Fmi2Causality.input, variability=Fmi2Variability.discrete))
        for name in _OUTPUTS:
            self.register_variable(Real(name, causality=Fmi2Causality.output))
        self.register_variable(Integer("limited", causality=Fmi2Causality.output, variability=Fmi2Variability.discrete))
        for name in _PARAMETERS:
            self.register_variable(Real(name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.tunable))

    def do_step(self, current_time, step_size):
        if BEHAVIOUR == "error_at" and current_time >= ERROR_AT:
            self.log(f"GearedDC: a deliberate failure at t = {current_time:.4f} s", Fmi2Status.error)
            return False  # pythonfmu returns fmi2Discard
        h, tau, w = step_size, self.tau_i, self.omega
        ref = max(-self.tau_max, min(self.tau_max, self.torque_ref))
        held = self.mode == 1
        nk = self.N * self.K_t
        i_ref = 0.0 if held else (ref / (self.eta * nk) if ref * w >= 0.0 else ref * self.eta / nk)
        limited = abs(i_ref) > self.i_max
        if limited:
            i_ref = math.copysign(self.i_max, i_ref)
            if not self.limited:
                self.log(f"GearedDC: torque_ref = {ref:g} N.m needs more than i_max: capped", Fmi2Status.warning)
        self.limited = int(limited)
        a, b = i_ref, self.current - i_ref
        xh = math.exp(-h / tau)
        int_i = a * h + b * tau * (1.0 - xh)
        int_i2 = a * a * h + 2 * a * b * tau * (1.0 - xh) + b * b * 0.5 * tau * (1.0 - xh * xh)
        p_em = self.K_t * self.N * w * int_i  # electromagnetic work over the step
        motoring = int_i * w >= 0.0
        mech = self.eta * p_em if motoring else p_em / self.eta
        impulse = (self.eta if motoring else 1.0 / self.eta) * nk * int_i
        brake = 0.0
        if held and ref * w <= 0.0:
            brake = max(-self.tau_brake_max, min(self.tau_brake_max, ref))
        brake_work = brake * w * h
        el = self.R * int_i2 + p_em
        demand = ref * w * h
        self.current = a + b * xh
        self.E_el += el
        self.E_mech += mech + brake_work
        self.E_loss_joule += self.R * int_i2
        self.E_loss_gear += p_em - mech
        self.E_loss_brake += -brake_work
        self.E_loss = self.E_loss_joule + self.E_loss_gear + self.E_loss_brake
        if demand > 0.0:
            self.E_unmet += max(0.0, demand - mech - brake_work)
        self.P_el = el / h
        self.torque = (self.eta if self.current * w >= 0.0 else 1.0 / self.eta) * nk * self.current + brake
        self.torque_mean = impulse / h + brake
        return True
