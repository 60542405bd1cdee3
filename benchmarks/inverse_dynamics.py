"""Single-support inverse dynamics: the analytic model against Pinocchio's RNEA.

Two things are done, in this order:

1. **Correctness.** The same 7-link planar biped is built independently in
   Pinocchio, as a serial chain of six revolute z joints rooted at the fixed,
   flat stance foot (ankle at world (0, h_p)), with every number read from
   :data:`multibody.HYDROID`. For seeded random states ``(q_ss, q̇, q̈)`` the
   relative joint coordinates θ, θ̇, θ̈ are formed (θ1 = q1, θ2 = q2 − q1,
   θ3 = q5 − q2, θ4 = q3 − q5, θ5 = q4 − q3, θ6 = q_p2 − q4) and
   ``pinocchio.rnea`` must give the torques Γ1..Γ6 of
   ``Biped().single_support(...).torque`` to 1e-9 N·m. The stance-foot
   reaction (R1x, R1y) and the ZMP are cross-checked too, from the spatial
   force Pinocchio transmits through the stance ankle. HYDROID's legs have
   l1 = l2 and s1 = s2, which would hide a shin/thigh mix-up, so the check is
   repeated on a variant with every parameter scaled by a different factor.
   The script exits with status 1 if anything disagrees.

2. **Throughput** in samples/s: our vectorised ``Biped.single_support``
   (torques, reactions and ZMP in one call on ``(n, 6)`` arrays) against
   ``pinocchio.rnea`` called sample by sample from a Python loop (torques
   only), at n = 100 and n = 10,000. Each measurement is a batch of calls
   lasting about ``--batch-seconds``; the best (fastest) of ``--repeats``
   batches is reported, the median ratio is shown alongside.

Run::

    PYTHONPATH=. .venv/bin/python benchmarks/inverse_dynamics.py [--seed S] [--repeats R]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import platform
import statistics
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from multibody import HYDROID, Biped, BipedParameters

#: Agreement required between the two models (N·m for torques, N for forces).
TORQUE_TOLERANCE = 1e-9
FORCE_TOLERANCE = 1e-9
#: ZMP tolerance (m); the ZMP is a ratio of the checked quantities.
ZMP_TOLERANCE = 1e-9
#: Samples used for the correctness check.
CHECK_SAMPLES = 2000
#: Sample counts of the throughput table.
SIZES: tuple[int, ...] = (100, 10_000)
#: Goals of the issue: minimum ratio ours / Pinocchio at each n.
GOALS: dict[int, float] = {100: 1.0, 10_000: 10.0}


def _cpu() -> str:
    """CPU model name (from /proc/cpuinfo where available) and the number of logical cores."""
    name = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as cpuinfo:
            name = next((line.split(":", 1)[1].strip() for line in cpuinfo if line.startswith("model name")), name)
    except OSError:
        pass
    return f"{name}, {os.cpu_count()} logical cores"


def _inertia(mass: float, com: tuple[float, float], izz: float) -> pin.Inertia:
    """Spatial inertia of a planar link: mass, CoM in the joint frame, inertia about the CoM.

    Only I_zz matters for rotations about z; the in-plane moments are set to
    I_zz / 2 each (a thin lamina) so that the inertia is physically valid.
    """
    rotational = np.diag([izz / 2.0, izz / 2.0, izz])
    return pin.Inertia(mass, np.array([com[0], com[1], 0.0]), rotational)


def _translation(x: float, y: float) -> pin.SE3:
    return pin.SE3(np.eye(3), np.array([x, y, 0.0]))


def build_pinocchio_model(p: BipedParameters = HYDROID) -> pin.Model:
    """The single-support biped as a Pinocchio model: six RZ joints from the stance foot.

    Every joint frame sits at the proximal joint of its link (seen from the
    stance foot) and, at θ = 0, is aligned with the world axes, so the frame of
    link k is rotated by the link's absolute angle. Leg levers point along −y
    in their frame (links hang down at zero angle); from the stance foot up to
    the hip the levers therefore point along +y; the torso CoM is +s5 along its
    frame's y axis. The stance foot is fixed (q_p1 = 0): its mass is attached
    to the universe and does not enter the joint torques.
    """
    model = pin.Model()
    model.name = "hydroid_single_support"
    model.gravity.linear = np.array([0.0, -p.g, 0.0])
    com_foot = (p.S_px, -p.S_py)  # foot CoM relative to its ankle, foot frame

    # Stance foot, fixed: ankle 1 at (0, h_p), the foot CoM below and ahead of it.
    model.appendBodyToJoint(0, _inertia(p.m_p, com_foot, p.I_p), _translation(0.0, p.h_p))
    chain = (
        # joint name,   placement in the parent joint frame,  body mass, CoM in the joint frame, I_zz
        ("stance_ankle", _translation(0.0, p.h_p), p.m1, (0.0, p.l1 - p.s1), p.I1),  # shin 1, q1
        ("stance_knee", _translation(0.0, p.l1), p.m2, (0.0, p.l2 - p.s2), p.I2),  # thigh 1, q2
        ("stance_hip", _translation(0.0, p.l2), p.m5, (0.0, p.s5), p.I5),  # torso, q5
        ("swing_hip", _translation(0.0, 0.0), p.m2, (0.0, -p.s2), p.I2),  # thigh 2, q3
        ("swing_knee", _translation(0.0, -p.l3), p.m1, (0.0, -p.s1), p.I1),  # shin 2, q4
        ("swing_ankle", _translation(0.0, -p.l4), p.m_p, com_foot, p.I_p),  # foot 2, q_p2
    )
    parent = 0
    for name, placement, mass, com, izz in chain:
        parent = model.addJoint(parent, pin.JointModelRZ(), placement, name)
        model.appendBodyToJoint(parent, _inertia(mass, com, izz), pin.SE3.Identity())
    return model


def relative_coordinates(q_ss: np.ndarray) -> np.ndarray:
    """θ ``(n, 6)`` from ``q_ss = [q_p2, q1, q2, q3, q4, q5]`` ``(n, 6)``; also maps rates and accelerations.

    Written out from the definitions (q_p1 = 0), independently of the
    project's actuation matrix.
    """
    qp2, q1, q2, q3, q4, q5 = q_ss.T
    return np.stack([q1, q2 - q1, q5 - q2, q3 - q5, q4 - q3, qp2 - q4], axis=1)


def random_states(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Random single-support states: angles in [−π, π], rates in ±5 rad/s, accelerations in ±50 rad/s²."""
    q = rng.uniform(-np.pi, np.pi, (n, 6))
    dq = rng.uniform(-5.0, 5.0, (n, 6))
    ddq = rng.uniform(-50.0, 50.0, (n, 6))
    return q, dq, ddq


def pinocchio_single_support(
    model: pin.Model, data: pin.Data, p: BipedParameters, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Torques ``(n, 6)``, stance-foot reaction ``(n, 2)`` and ZMP ``(n,)`` from Pinocchio, sample by sample.

    The reaction comes from the spatial force f_1 transmitted through the
    stance ankle (joint 1) into the rest of the robot: the fixed foot is in
    static balance, so the ground wrench on it is f_1 (in the world frame)
    plus the foot's own weight. The ZMP is where that wrench's moment about a
    ground point vanishes, x = M_O / R_y with M_O its moment about the origin.
    """
    th, dth, ddth = relative_coordinates(q), relative_coordinates(dq), relative_coordinates(ddq)
    n = q.shape[0]
    torque = np.empty((n, 6))
    grf = np.empty((n, 2))
    moment = np.empty(n)
    foot_weight_moment = p.S_px * p.m_p * p.g  # minus the moment of the foot's weight about the origin
    for i in range(n):
        torque[i] = pin.rnea(model, data, th[i], dth[i], ddth[i])
        # rnea updates liMi but not oMi; joint 1's parent is the universe, so liMi[1] is its world placement.
        f_world = data.liMi[1].act(data.f[1])  # about the world origin, world axes
        grf[i] = f_world.linear[0], f_world.linear[1] + p.m_p * p.g
        moment[i] = f_world.angular[2] + foot_weight_moment
    return torque, grf, moment / grf[:, 1]


def distinct_variant(p: BipedParameters = HYDROID) -> BipedParameters:
    """``p`` with its k-th numeric field scaled by 1 + 0.03 (k + 1): no two lengths (or masses) coincide.

    HYDROID's shin and thigh have the same length and CoM offset, so swapping
    them in either model would go unnoticed; on this variant it would not.
    """
    numeric = [f.name for f in dataclasses.fields(p) if isinstance(getattr(p, f.name), float)]
    return dataclasses.replace(p, **{name: getattr(p, name) * (1.0 + 0.03 * (k + 1)) for k, name in enumerate(numeric)})


def check(params: BipedParameters, label: str, seed: int) -> bool:
    """Compare torques, reactions and ZMP of both models of ``params`` on random states; print, return agreement."""
    biped = Biped(params)
    model = build_pinocchio_model(params)
    rng = np.random.default_rng(seed)
    q, dq, ddq = random_states(rng, CHECK_SAMPLES)
    ours = biped.single_support(q, dq, ddq)
    data = model.createData()
    torque, grf, zmp = pinocchio_single_support(model, data, biped.params, q, dq, ddq)

    # The ZMP is meaningless where the foot is (nearly) unloaded; compare it only where R1y is sizeable.
    loaded = np.abs(grf[:, 1]) > 0.1 * biped.params.weight
    rows = (
        ("torque Γ1..Γ6", "N·m", np.abs(ours.torque - torque), TORQUE_TOLERANCE, np.abs(torque).max()),
        ("reaction R1x, R1y", "N", np.abs(ours.grf - grf), FORCE_TOLERANCE, np.abs(grf).max()),
        ("ZMP x (|R1y| > 0.1 mg)", "m", np.abs(ours.zmp - zmp)[loaded], ZMP_TOLERANCE, np.abs(zmp[loaded]).max()),
    )
    print(f"Correctness, {label}: {CHECK_SAMPLES} random single-support states (seed {seed}), Pinocchio RNEA vs Biped")
    ok = True
    for quantity, unit, diff, tol, scale in rows:
        worst = float(diff.max())
        good = worst <= tol
        ok &= good
        verdict = "ok" if good else "DISAGREES"
        stats = f"max |diff| = {worst:.3e} {unit:<3} (tolerance {tol:.0e}, max |value| {scale:.3g})"
        print(f"  {quantity:<24} {stats}  {verdict}")
    if not ok:
        worst = np.abs(ours.torque - torque).max(axis=0)
        print("  max |Γ difference| per joint (N·m): " + ", ".join(f"Γ{i + 1} {d:.3e}" for i, d in enumerate(worst)))
    return ok


@dataclass(frozen=True)
class Timing:
    """Throughput of one implementation at one n: samples/s of every repeat."""

    rates: tuple[float, ...]

    @property
    def best(self) -> float:
        return max(self.rates)

    @property
    def median(self) -> float:
        return statistics.median(self.rates)


def measure(call: Callable[[], object], n: int, repeats: int, batch_seconds: float) -> Timing:
    """Samples/s of ``call`` (which processes n samples): ``repeats`` batches of about ``batch_seconds`` each."""
    call()  # warm-up (caches, lazy imports)
    start = time.perf_counter()
    call()
    once = time.perf_counter() - start
    calls = max(1, round(batch_seconds / max(once, 1e-9)))
    rates = []
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(calls):
            call()
        elapsed = time.perf_counter() - start
        rates.append(calls * n / elapsed)
    return Timing(tuple(rates))


def pinocchio_loop(model: pin.Model, data: pin.Data, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray) -> np.ndarray:
    """How a user computes Γ with Pinocchio for n samples: convert to θ, then rnea row by row."""
    th, dth, ddth = relative_coordinates(q), relative_coordinates(dq), relative_coordinates(ddq)
    out = np.empty_like(th)
    rnea = pin.rnea
    for i in range(th.shape[0]):
        out[i] = rnea(model, data, th[i], dth[i], ddth[i])
    return out


def benchmark(biped: Biped, model: pin.Model, seed: int, repeats: int, batch_seconds: float) -> None:
    """Print the throughput table and whether the goals of the issue are met."""
    data = model.createData()
    print()
    print(
        f"Throughput: best of {repeats} batches of ~{batch_seconds:g} s each (samples/s); "
        "'median' is the ratio of the median rates"
    )
    columns = f"{'n':>7}  {'ours [samples/s]':>17}  {'pinocchio [samples/s]':>22}  {'ratio':>7}  {'median':>7}"
    header = f"  {columns}  goal (ratio)"
    print(header)
    print("  " + "-" * (len(header) - 2))
    verdicts = []
    for n in SIZES:
        q, dq, ddq = random_states(np.random.default_rng(seed + n), n)
        ours = measure(lambda q=q, dq=dq, ddq=ddq: biped.single_support(q, dq, ddq), n, repeats, batch_seconds)
        theirs = measure(lambda q=q, dq=dq, ddq=ddq: pinocchio_loop(model, data, q, dq, ddq), n, repeats, batch_seconds)
        ratio, median_ratio = ours.best / theirs.best, ours.median / theirs.median
        goal = GOALS[n]
        met = ratio >= goal
        verdicts.append((n, goal, ratio, met))
        print(
            f"  {n:>7}  {ours.best:>17,.0f}  {theirs.best:>22,.0f}  {ratio:>6.1f}x  {median_ratio:>6.1f}x"
            f"  ≥ {goal:g}x {'met' if met else 'NOT met'}"
        )
    print()
    for n, goal, ratio, met in verdicts:
        status = "met" if met else "NOT met"
        print(f"Goal at n = {n:,}: ours ≥ {goal:g}× Pinocchio: {status} (measured {ratio:.1f}×)")


def main(argv: list[str] | None = None) -> int:
    """Run the correctness check, then (if it passes) the throughput benchmark."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=0, help="seed of the random states (default 0)")
    parser.add_argument("--repeats", type=int, default=7, help="timed batches per measurement (default 7)")
    parser.add_argument(
        "--batch-seconds", type=float, default=0.3, help="approximate duration of one timed batch (default 0.3)"
    )
    args = parser.parse_args(argv)
    if args.repeats < 1:
        parser.error("--repeats must be at least 1")
    if args.batch_seconds <= 0:
        parser.error("--batch-seconds must be positive")

    print(f"Python {platform.python_version()}, numpy {np.__version__}, pinocchio {pin.__version__}; {_cpu()}")
    agree = check(HYDROID, "HYDROID", args.seed)
    agree &= check(distinct_variant(HYDROID), "distinct-parameter variant", args.seed)
    if not agree:
        print(
            "ERROR: Pinocchio's RNEA and multibody.Biped.single_support disagree (see above); "
            "no benchmark run. One of the two models is wrong.",
            file=sys.stderr,
        )
        return 1
    benchmark(Biped(HYDROID), build_pinocchio_model(HYDROID), args.seed, args.repeats, args.batch_seconds)
    return 0


if __name__ == "__main__":
    sys.exit(main())
