"""One process at a time per study output directory: the lock file ``.hydroid.lock``.

A run (and a report) holds an exclusive ``flock`` on ``<out>/.hydroid.lock``, which names its PID, host and
command. A second one refuses at once with a :class:`~multibody.errors.StoreError` naming the holder, instead of
computing every unit again and removing the first one's temporary folders. The kernel drops an ``flock`` when its
process dies, however it dies, so the lock of a killed run is free: the next run takes it over and says whose it
was. On the same host a lock whose named process is still alive is never taken over (a file system whose ``flock``
does nothing is caught there too). The lock is re-entrant within a process (the CLI holds it around
:func:`~studies.study.runner.run_study`, which takes it too) and its file is removed when released.
"""

from __future__ import annotations

import fcntl
import json
import os
import socket
import sys
from collections.abc import Iterator
from contextlib import contextmanager, suppress
from datetime import UTC, datetime
from pathlib import Path

from multibody.errors import StoreError

LOCK_FILE = ".hydroid.lock"

#: The locks this process holds: resolved path → (file descriptor, depth).
_HELD: dict[Path, tuple[int, int]] = {}


@contextmanager
def store_lock(out: str | Path, command: str = "study run") -> Iterator[Path]:
    """Hold the lock of the output directory ``out`` (created if needed) while the block runs; a StoreError names the
    process that holds it."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    path = (out / LOCK_FILE).resolve()
    if path in _HELD:
        fd, depth = _HELD[path]
        _HELD[path] = (fd, depth + 1)
    else:
        _HELD[path] = (_acquire(path, out, command), 1)
    try:
        yield path
    finally:
        fd, depth = _HELD[path]
        if depth > 1:
            _HELD[path] = (fd, depth - 1)
        else:
            del _HELD[path]
            _release(path, fd)


def _acquire(path: Path, out: Path, command: str) -> int:
    for _ in range(5):  # the file may be removed by its releasing holder between our open and our flock
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _describe(_read_holder(fd))
            os.close(fd)
            other = ", or use another --out" if command == "study run" else ""
            raise StoreError(
                f"{out}: in use by {holder} (lock file {path}); wait for it to end or stop it{other}"
            ) from None
        try:
            same_file = os.fstat(fd).st_ino == os.stat(path).st_ino
        except FileNotFoundError:
            same_file = False
        if not same_file:
            os.close(fd)
            continue
        previous = _read_holder(fd)
        if previous and previous.get("host") == socket.gethostname() and _alive(previous.get("pid")):
            os.close(fd)
            raise StoreError(
                f"{out}: in use by {_describe(previous)} (lock file {path}); if no run is going on there, remove "
                "the lock file"
            )
        if previous:
            print(f"hydroid: taking over the lock of {_describe(previous)}: it is no longer running", file=sys.stderr)
        _write_holder(fd, command)
        return fd
    raise StoreError(f"{out}: cannot take the lock file {path}: it keeps being replaced")


def _release(path: Path, fd: int) -> None:
    with suppress(FileNotFoundError):
        os.unlink(path)
    os.close(fd)


def _read_holder(fd: int) -> dict:
    try:
        data = json.loads(os.pread(fd, 4096, 0).decode("utf-8") or "{}")
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


def _write_holder(fd: int, command: str) -> None:
    holder = {
        "pid": os.getpid(),
        "host": socket.gethostname(),
        "command": f"hydroid {command}",
        "since_utc": datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
    }
    os.ftruncate(fd, 0)
    os.pwrite(fd, json.dumps(holder).encode("utf-8"), 0)


def _describe(holder: dict) -> str:
    if not holder:
        return "another hydroid process (starting)"
    return (
        f"`{holder.get('command', 'hydroid')}` (PID {holder.get('pid', '?')} on host {holder.get('host', '?')}, "
        f"since {holder.get('since_utc', '?')})"
    )


def _alive(pid: object) -> bool:
    """Whether the process ``pid`` of this host exists (and is not this one)."""
    if not isinstance(pid, int) or isinstance(pid, bool) or pid <= 0 or pid == os.getpid():
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, another user's
        return True
    try:  # a zombie (dead, not yet reaped by its parent) exists but holds nothing
        return Path(f"/proc/{pid}/stat").read_text().rpartition(")")[2].split()[0] != "Z"
    except (OSError, IndexError):
        return True
