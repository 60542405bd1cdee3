"""``hydroid cosim``: walk an optimised gait in co-simulation with an actuator, write its energy balance.

``cosim`` may not import ``studies`` (README "Layout"), so this glue converts a :class:`GaitResult`
(loaded with ``--result DIR`` or optimised first with ``--gait G --case C --speed V``) into a
:class:`cosim.ReferenceGait` and runs :func:`cosim.run_cosim`. Files: ``timeseries``,
``energy_joints``, ``energy_robot`` (CSV + Parquet), ``summary.json``, ``energy_balance.png``,
``torque_tracking.png``. The exit status is 0 when the walk completes, 1 for a fall or another stop
(the status and reason are printed, with the largest actuator torque error before the stop, and with
``--compare-ideal`` the status of the same walk with the ideal actuator at every joint: :mod:`cosim.diagnosis`),
2 for bad arguments, 130 for Ctrl-C (``studies.cli``). ``--out`` is checked before anything is computed
(:mod:`studies.output_guard`) and the files are staged, then renamed into it.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from .gait.search import DEFAULT_HOPS, DEFAULT_STARTS

EXIT_STOPPED = 1


def add_parser(sub: argparse._SubParsersAction, positive_float) -> None:
    """Add the ``cosim`` subcommand to the ``hydroid`` parser."""
    from .gait.cases import CASES, JOINTS
    from .gait.criteria import objective_names
    from .gait.gaits import GAITS

    cos = sub.add_parser("cosim", help="walk an optimised gait in co-simulation with actuator FMUs")
    src = cos.add_mutually_exclusive_group(required=True)
    src.add_argument("--result", type=Path, help="a saved optimisation (result.json + trajectory.csv)")
    src.add_argument("--gait", type=int, choices=tuple(GAITS), help="optimise this gait first (with --case, --speed)")
    cos.add_argument("--case", choices=CASES, help="with --gait: the case (default A)")
    cos.add_argument("--joint", choices=JOINTS, help="with --gait: the spring joint (cases B1, B2)")
    cos.add_argument("--speed", type=positive_float("--speed"), help="with --gait: walking speed (m/s)")
    cos.add_argument("--objective", choices=objective_names(), help="with --gait: the criterion (default torque)")
    cos.add_argument(
        "--starts",
        type=int,
        help=f"with --gait: the search's starts (default {DEFAULT_STARTS}, then basin hopping; 1: one local solve)",
    )
    cos.add_argument(
        "--storage",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="the locked stance knee stores energy (default: on for --objective storage)",
    )
    cos.add_argument("--actuator", default="ieha", help="ieha, electric, ideal or a path to an FMU (.fmu)")
    cos.add_argument(
        "--joint-actuator",
        action="append",
        default=[],
        metavar="KIND=ACTUATOR",
        help="another actuator for one joint kind, e.g. knee=ieha (repeatable)",
    )
    cos.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="KIND.NAME=VALUE",
        help="an FMU parameter for one joint kind, e.g. knee.P_limit=60 (repeatable)",
    )
    cos.add_argument(
        "--sizing",
        choices=("gait", "table"),
        default=None,
        help="IEHAs sized from the walked gait (the default with an IEHA) or from Table 3.2 (fmus/presets.toml)",
    )
    cos.add_argument(
        "--rocking-landing",
        action="store_true",
        help="a swing foot that lands on its toe or heel, off flat, is held there and rocks flat (else a fall)",
    )
    cos.add_argument("--steps", type=int, default=4, help="walking steps")
    cos.add_argument("--h", type=positive_float("--h"), default=1e-3, help="communication step (s)")
    cos.add_argument("--out", type=Path, required=True, help="output directory")
    cos.add_argument("--json", action="store_true", help="print the summary JSON")
    cos.add_argument(
        "--compare-ideal",
        action="store_true",
        help="when the walk stops, walk it again with the ideal actuator at every joint (summary: ideal_actuator_walk)",
    )
    cos.add_argument("--quiet", action="store_true", help="no progress bar")
    cos.add_argument("--animate", type=Path, metavar="FILE", help="also draw the walk as a stick figure (.gif or .mp4)")


def _reference(args: argparse.Namespace):
    from .gait.result import GaitResult

    if args.result is not None:
        given = [
            f"--{name}" for name in ("case", "joint", "speed", "objective", "starts") if getattr(args, name) is not None
        ]
        if given:
            raise ValueError(
                f"{', '.join(given)}: only with --gait; the optimum of --result has its own case, speed and criterion"
            )
        result = GaitResult.load(args.result)
    else:
        if args.speed is None:
            raise ValueError("--gait needs --speed")
        from .gait.cases import CaseOptions

        case, objective = args.case or "A", args.objective or "torque"
        starts = DEFAULT_STARTS if args.starts is None else args.starts
        if args.storage and not CaseOptions(case, joint=args.joint).knee_locked:
            raise _no_knee_to_store_in(case)
        from .gait.optimize import OptimizerSettings, optimize_gait

        print(f"optimising gait {args.gait}, case {case}, v = {args.speed} m/s ...", file=sys.stderr, flush=True)
        result = optimize_gait(
            args.gait,
            args.speed,
            CaseOptions(case, joint=args.joint),
            objective,
            OptimizerSettings(starts=starts, hops=0 if starts == 1 else DEFAULT_HOPS),
        )
        result.save(Path(args.out) / "gait")
    return reference_gait(result, args.storage)


def reference_gait(result, storage: bool | None = None):
    """The :class:`cosim.ReferenceGait` of an optimal :class:`GaitResult`; a ValueError names what is wrong.

    Args:
        result: the optimum to walk.
        storage: the locked stance knee stores energy (IEHA mode 1); None: on when the gait was
            optimised for C_s (``objective == "storage"``) with a locked knee. Only a knee-locked gait can store:
            True for another is a ValueError.
    """
    from cosim import ReferenceGait

    if not result.is_gait:
        raise ValueError(f"the result is not a gait ({result.status}: {result.message}); nothing to walk")
    locked = result.knee_lock_angle is not None
    if storage and not locked:
        raise _no_knee_to_store_in(result.case)
    storage = (result.objective == "storage") if storage is None else bool(storage)
    return ReferenceGait.from_trajectory(
        result.trajectory,
        result.step_length,
        knee_locked=locked,
        storage=storage and locked,
        springs=tuple(result.springs),
        label=f"gait {result.gait}, case {result.case}, v = {result.speed:g} m/s",
    )


def _no_knee_to_store_in(case: str) -> ValueError:
    """The error of ``--storage`` asked of a case whose stance knee is never locked."""
    return ValueError(f"--storage: case {case} has no locked stance knee to store in (C1, C2, D lock it)")


class _Bar:
    """The walk's progress point: stops the walk on a Ctrl-C (:mod:`studies.interrupts`) and, when ``shown``, draws
    a one-line progress bar on stderr."""

    def __init__(self, total: float, steps: int, shown: bool = True) -> None:
        self.total, self.steps, self.shown = total, steps, shown

    def __call__(self, t: float, done: int) -> None:
        from .interrupts import raise_if_interrupted

        raise_if_interrupted()
        if not self.shown:
            return
        frac = min(1.0, t / self.total) if self.total > 0 else 1.0
        n = int(30 * frac)
        print(f"\r[{'#' * n}{'.' * (30 - n)}] t = {t:6.3f} s, step {done}/{self.steps}", end="", file=sys.stderr)


def _actuator_spec(args: argparse.Namespace):
    """The :class:`cosim.ActuatorSpec` of the arguments; a bad name or parameter is a ValueError."""
    from cosim import ActuatorSpec
    from cosim.actuators import ActuatorError

    kinds = ("ankle", "knee", "hip")
    joints: dict[str, str] = {}
    for item in args.joint_actuator:
        kind, _, name = item.partition("=")
        if kind not in kinds or not name:
            raise ValueError(f"--joint-actuator must be KIND=ACTUATOR with KIND in {kinds}, got {item!r}")
        joints[kind] = name
    params: dict[str, dict[str, float]] = {}
    for item in args.param:
        key, _, value = item.partition("=")
        kind, _, name = key.partition(".")
        try:
            number = float(value)
        except ValueError:
            raise ValueError(f"--param must be KIND.NAME=VALUE with a number, got {item!r}") from None
        if kind not in kinds or not name:
            raise ValueError(f"--param must be KIND.NAME=VALUE with KIND in {kinds}, got {item!r}")
        params.setdefault(kind, {})[name] = number
    spec = ActuatorSpec(args.actuator, parameters=params or None, joints=joints or None)
    try:
        for name in {args.actuator, *joints.values()}:
            spec.resolve(name)
    except ActuatorError as exc:
        raise ValueError(str(exc)) from None
    from cosim.fmu_check import check_actuator_spec

    check_actuator_spec(spec)  # the static checks, before any output exists: a named error, exit 2
    return spec


def _sizing(args: argparse.Namespace, spec) -> str:
    """``--sizing``: ``gait`` by default where a joint is an IEHA (only IEHAs are sized), else ``table``; ``gait``
    asked of a walk without an IEHA is a ValueError, not a summary that claims a sizing nothing had."""
    ieha = bool(spec.kinds_driven_by("ieha"))
    if args.sizing == "gait" and not ieha:
        raise ValueError("--sizing gait: only IEHA joints are sized from the gait, and this walk drives none with one")
    return args.sizing or ("gait" if ieha else "table")


def run(args: argparse.Namespace) -> int:
    """Run ``hydroid cosim`` (module docstring)."""
    from cosim import CoSimSettings, run_cosim
    from cosim.diagnosis import IDEAL_WALK, ideal_walk_summary, torque_shortfall
    from cosim.output import FMU_LOG, save

    from .output_guard import COSIM, check_output, staged

    if args.steps < 1:
        raise ValueError(f"--steps must be ≥ 1, got {args.steps}")
    if not (math.isfinite(args.h) and 1e-5 <= args.h <= 1e-2):
        raise ValueError(f"--h must be in [1e-5, 1e-2] s, got {args.h}")
    check_output(args.out, COSIM)
    spec = _actuator_spec(args)
    sizing = _sizing(args, spec)
    if args.animate is not None:
        from cosim.animation import check_target

        check_target(args.animate)
    reference = _reference(args)
    shown = not args.quiet and sys.stderr.isatty()
    bar = _Bar(args.steps * reference.step_time, args.steps, shown)
    settings = CoSimSettings(
        h=args.h, n_steps=args.steps, actuator=spec, progress=bar, sizing=sizing, rocking_landing=args.rocking_landing
    )
    result = run_cosim(reference, settings)
    if shown:
        print(file=sys.stderr)
    ideal = None
    if args.compare_ideal and not result.completed:
        if not args.quiet:
            print("walking it again with the ideal actuator at every joint ...", file=sys.stderr)
        ideal = ideal_walk_summary(result)
    with staged(args.out) as tmp:
        summary = save(result, tmp, extra=None if ideal is None else {IDEAL_WALK: ideal})
    if args.animate is not None and len(result.timeseries):
        from cosim.animation import animate

        animate(result.timeseries, args.animate, f"{reference.label}, {result.actuator}")
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        periodic = summary.get("periodic_energy_per_metre_J_per_m") if summary.get("periodic") else None
        warnings = summary.get("fmu_warnings") or 0
        print(
            f"{reference.label}, actuator {result.actuator}: {result.status} after {result.steps_completed} steps "
            f"({result.distance_m:.3f} m) at t = {result.t_status:.4f} s\n"
            f"  E_el = {summary.get('E_el_J', float('nan')):.3f} J, "
            f"{summary.get('energy_per_metre_J_per_m') or float('nan'):.3f} J/m"
            + (f" (periodic gait {periodic:.3f} J/m)" if periodic is not None else "")
            + f", CoT = {summary.get('cost_of_transport') or float('nan'):.4f}, "
            f"robot balance residual {summary['robot']['residual_rel']:.2e}\n"
            + (f"  {warnings} FMU warning(s), listed in {FMU_LOG}\n" if warnings else "")
            + f"  saved to {args.out}"
        )
    if result.status != "completed":
        print(f"hydroid: {result.status}: {result.reason} (t = {result.t_status:.4f} s)", file=sys.stderr)
        if (shortfall := torque_shortfall(result)) is not None:
            print(f"  {shortfall.describe()}", file=sys.stderr)
        if ideal is not None:
            said = ideal["status"] if ideal["status"] == "completed" else f"{ideal['status']}: {ideal['reason']}"
            print(f"  with the ideal actuator at every joint: {said}", file=sys.stderr)
        return EXIT_STOPPED
    return 0
