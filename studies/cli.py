"""The ``hydroid`` command line."""

from __future__ import annotations

import argparse
import sys

from .summary import model_summary


def _build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="hydroid", description=__doc__)
    sub = parser.add_subparsers(dest="command")
    sub.add_parser("summary", help="print the model summary (the default main job)")
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point; the main job on the embedded defaults is ``hydroid`` with no arguments."""
    args = _build_parser().parse_args(argv)
    try:
        if args.command in (None, "summary"):
            print(model_summary())
        return 0
    except ValueError as exc:
        print(f"hydroid: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
