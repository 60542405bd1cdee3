"""The git commit of the code that produced a result (provenance of optimisations, walks and reports)."""

from __future__ import annotations

import functools
import subprocess
from pathlib import Path

#: The source checkout of this package.
ROOT = Path(__file__).resolve().parents[1]


@functools.cache
def git_commit(path: Path = ROOT) -> str:
    """The commit checked out at ``path``, with ``-dirty`` when tracked files have uncommitted changes;
    ``"unknown"`` outside a git checkout. Asked once per process: the code a process imported does
    not change under it, so every optimisation and walk it makes shares the answer."""
    try:
        commit = subprocess.run(
            ["git", "-C", str(path), "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "-C", str(path), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            timeout=5,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return (commit + ("-dirty" if dirty else "")) if commit else "unknown"
