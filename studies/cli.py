"""The ``hydroid`` command line.

``hydroid`` with no arguments runs the main job on the embedded defaults (the model summary).
``hydroid optimize ...`` finds an optimal gait; ``hydroid fmus build`` builds the actuator FMUs.
Bad arguments get a one-line error naming the argument and exit status 2; an infeasible
optimisation exits with status 1 and says why.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
from pathlib import Path

from .summary import model_summary

EXIT_INFEASIBLE = 1
EXIT_USAGE = 2


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors."""

    def error(self, message: str) -> None:  # type: ignore[override]
        print(f"{self.prog}: error: {message}", file=sys.stderr)
        raise SystemExit(EXIT_USAGE)


def _positive_float(name: str):
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got {text!r}") from None
        if not math.isfinite(value) or value <= 0:
            raise argparse.ArgumentTypeError(f"{name} must be positive, got {text}")
        return value

    return parse


def _build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="hydroid", description="Energy-optimal walking gaits for the HYDROID biped.")
    sub = parser.add_subparsers(dest="command", parser_class=_Parser)
    sub.add_parser("summary", help="print the model summary (the default main job)")

    opt = sub.add_parser("optimize", help="optimise a gait-1 or gait-2 step")
    opt.add_argument("--gait", type=int, choices=(1, 2), required=True, help="1 impactless, 2 flat-foot impact")
    opt.add_argument("--speed", type=_positive_float("--speed"), required=True, help="walking speed (m/s)")
    opt.add_argument("--out", type=Path, required=True, help="directory for result.json and trajectory.csv")
    opt.add_argument("--case", default="A", choices=("A", "B1", "B2", "C1", "C2", "D"))
    opt.add_argument("--joint", choices=("ankle", "knee", "hip"), help="spring joint (cases B1, B2)")
    opt.add_argument("--k", type=float, help="fixed spring stiffness (N·m/rad); optimised when omitted")
    opt.add_argument("--k-max", type=_positive_float("--k-max"), help="upper bound of an optimised stiffness")
    opt.add_argument("--knee-angle", type=float, help="fixed knee lock angle β in degrees (C2; optional for D)")
    opt.add_argument("--objective", default="torque", choices=("torque", "energy", "hydraulic", "storage"))
    opt.add_argument("--starts", type=int, default=4, help="number of seeded starts")
    opt.add_argument("--seed", type=int, default=0)
    opt.add_argument("--grid", type=int, default=41, help="samples of the optimisation grid")
    opt.add_argument("--json", action="store_true", help="print the result JSON instead of a summary")

    fmus = sub.add_parser("fmus", help="actuator FMUs")
    fmus_sub = fmus.add_subparsers(dest="fmus_command", parser_class=_Parser, required=True)
    fmus_sub.add_parser("build", help="build fmus/build/*.fmu from the C sources with gcc (make -C fmus)")
    return parser


def _optimize(args: argparse.Namespace) -> int:
    from .gait.cases import DEFAULT_K_MAX, CaseOptions
    from .gait.optimize import OptimizerSettings, optimize_gait

    knee = math.radians(args.knee_angle) if args.knee_angle is not None else None
    case = CaseOptions(
        case=args.case,
        joint=args.joint,
        stiffness=args.k,
        k_max=args.k_max if args.k_max is not None else DEFAULT_K_MAX,
        knee_angle=knee,
    )
    settings = OptimizerSettings(n_grid=args.grid, starts=args.starts, seed=args.seed)

    def progress(k: int, n: int, message: str) -> None:
        print(f"[{k}/{n}] {message}", file=sys.stderr, flush=True)

    result = optimize_gait(args.gait, args.speed, case, args.objective, settings, progress=progress)
    result.save(args.out)
    if args.json:
        print(json.dumps(result.to_json_dict(), indent=2))
    else:
        print(result.summary())
        print(f"  saved to {args.out}")
    if not result.ok:
        print(f"hydroid: {result.status}: {result.message}", file=sys.stderr)
        return EXIT_INFEASIBLE
    return 0


def _fmus_build() -> int:
    fmus_dir = Path(__file__).resolve().parents[1] / "fmus"
    if not (fmus_dir / "Makefile").is_file():
        print(f"hydroid: error: no FMU sources at {fmus_dir} (the build needs the source checkout)", file=sys.stderr)
        return EXIT_USAGE
    done = subprocess.run(["make", "--no-print-directory", "-C", str(fmus_dir), f"PYTHON={sys.executable}"])
    return done.returncode


def main(argv: list[str] | None = None) -> int:
    """Entry point; the main job on the embedded defaults is ``hydroid`` with no arguments."""
    args = _build_parser().parse_args(argv)
    try:
        if args.command in (None, "summary"):
            print(model_summary())
            return 0
        if args.command == "optimize":
            return _optimize(args)
        if args.command == "fmus":
            return _fmus_build()
    except ValueError as exc:
        print(f"hydroid: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    return 0


if __name__ == "__main__":
    sys.exit(main())
