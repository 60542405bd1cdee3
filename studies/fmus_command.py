"""``hydroid fmus check PATH``: the conformance check of an actuator FMU against the common interface
(:mod:`cosim.fmu_check`). PATH is a file or a named actuator (``ieha``, ``electric``). One verdict per item; the exit
status is 0 when nothing fails (warnings allowed), 1 when an item fails, 2 for a PATH that is neither.
"""

from __future__ import annotations

import argparse
import json
import sys

EXIT_FAILED = 1


def add_parser(fmus_sub: argparse._SubParsersAction) -> None:
    """Add ``check`` under ``hydroid fmus``."""
    check = fmus_sub.add_parser("check", help="check that an FMU has the common actuator interface and behaves")
    check.add_argument("path", help="an .fmu file, or ieha / electric")
    check.add_argument("--static", action="store_true", help="only the static checks (no instance is run)")
    check.add_argument("--json", action="store_true", help="print the findings as JSON")
    check.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Run ``hydroid fmus check`` (module docstring)."""
    from cosim.actuators import ActuatorError, resolve_actuator
    from cosim.fmu_check import Verdict, check
    from multibody.errors import InputError

    try:
        path = resolve_actuator(args.path)
    except ActuatorError as exc:
        raise InputError(str(exc)) from None
    if path is None:
        raise InputError("fmus check: the ideal actuator is built in, there is no FMU to check")
    found = check(path, run=not args.static)
    if args.json:
        print(json.dumps([{"item": f.item, "verdict": str(f.verdict), "detail": f.detail} for f in found], indent=2))
    else:
        print(f"{path}:")
        for finding in found:
            print(f"  {finding.line()}")
    failed = [f for f in found if f.verdict == Verdict.FAIL]
    warned = [f for f in found if f.verdict == Verdict.WARN]
    verdict = "FAILS" if failed else "conforms"
    print(f"{path.name} {verdict}: {len(failed)} failed, {len(warned)} warnings, {len(found)} items", file=sys.stderr)
    return EXIT_FAILED if failed else 0
