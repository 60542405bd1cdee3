"""Output folders: checked before any work, written through temporary files, never emptied of what hydroid did not
write.

Every command that writes a folder calls :func:`check_output` before it computes anything: ``optimize --out``,
``cosim --out``, ``study run --out``, ``study report DIR`` and ``study report --publish DEST``. The folder must be
new, empty, or one that the same command wrote (it holds one of the command's :attr:`OutputKind.signature` names);
its nearest existing ancestor must be a folder this process can create files in (tried, not inferred from the mode
bits, which root ignores). A folder that fails is refused with an :class:`~multibody.errors.InputError` naming it.
The commands write only their own names; files they stage go through :func:`staged` (a temporary folder inside
the destination, each file then renamed into place), so a reader never sees half a file and a killed run leaves
its own hidden ``.tmp-*`` folder, nothing half-written under a real name. Only a publish removes files: the ones the
previous publish listed as its own (:func:`remove_stale`).
"""

from __future__ import annotations

import fnmatch
import os
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

from multibody.errors import InputError

#: The prefix of the temporary folders and files of :func:`staged` and of the store (``.tmp-<name>-<random>``).
TEMP_PREFIX = ".tmp-"


@dataclass(frozen=True)
class OutputKind:
    """What one command writes into its output folder.

    Attributes:
        option: the option that names the folder, for the messages (``"optimize --out"``).
        signature: a folder this command wrote holds one of these names.
        names: when set, the only names the folder may hold (a publish, which removes its earlier files): anything
            else is someone else's, and the folder is refused; ``nested``: the files a sub-folder of ``names`` may
            hold (fnmatch patterns).
    """

    option: str
    signature: tuple[str, ...]
    names: tuple[str, ...] | None = None
    nested: dict[str, tuple[str, ...]] = field(default_factory=dict)


OPTIMIZE = OutputKind("optimize --out", ("result.json",))
COSIM = OutputKind("cosim --out", ("summary.json", "gait", "result.json"))
STUDY = OutputKind("study run --out", ("manifest.json", "units", ".hydroid.lock"))
REPORT = OutputKind("study report", ("manifest.json",))
PUBLISH = OutputKind(
    "study report --publish",
    ("provenance.json",),
    names=("report.md", "results.csv", "k_sweep.csv", "provenance.json", "figures"),
    nested={"figures": ("*.png", "*.gif")},
)


def check_output(path: str | Path, kind: OutputKind) -> Path:
    """``path`` as a folder ``kind``'s command may write into (module docstring); an InputError names why not."""
    path = Path(path)
    where = f"{kind.option} {path}"
    if path.exists() and not path.is_dir():
        raise InputError(f"{where}: is a file, not a directory")
    base = next((p for p in (path, *path.parents) if p.exists() or p.is_symlink()), Path("."))
    if not base.is_dir():
        raise InputError(f"{where}: {base} is a file, not a directory")
    try:
        fd, probe = tempfile.mkstemp(prefix=f"{TEMP_PREFIX}probe-", dir=base)
    except OSError as exc:
        raise InputError(f"{where}: cannot write in {base}: {exc.strerror or exc}") from None
    os.close(fd)
    os.unlink(probe)
    if path.is_dir():
        _check_contents(path, kind, where)
    return path


def _check_contents(path: Path, kind: OutputKind, where: str) -> None:
    entries = sorted(p.name for p in path.iterdir() if not p.name.startswith(TEMP_PREFIX))
    if entries and not any(name in entries for name in kind.signature):
        raise InputError(
            f"{where}: holds files hydroid did not write there ({_some(entries)}); give a new or empty folder"
        )
    if kind.names is None:
        return
    foreign = [e for e in entries if e not in kind.names]
    for sub, patterns in kind.nested.items():
        if (path / sub).is_dir():
            foreign += [
                f"{sub}/{p.name}"
                for p in sorted((path / sub).iterdir())
                if not (p.is_file() and _matches(p.name, patterns)) and not p.name.startswith(TEMP_PREFIX)
            ]
        elif (path / sub).exists():
            foreign.append(sub)
    if foreign:
        raise InputError(
            f"{where}: holds files hydroid did not write there ({_some(foreign)}); it would replace the folder's "
            "files, so it refuses: remove them or give a new folder"
        )


def _matches(name: str, patterns: tuple[str, ...]) -> bool:
    return any(fnmatch.fnmatch(name, pattern) for pattern in patterns)


def _some(names: list[str]) -> str:
    return ", ".join(names[:3]) + (f" and {len(names) - 3} more" if len(names) > 3 else "")


@contextmanager
def staged(dest: str | Path) -> Iterator[Path]:
    """A temporary folder inside ``dest`` (created if needed) to write the output into; when the block ends without
    an exception each file in it is renamed into the same place under ``dest`` (``os.replace``: atomic), replacing a
    file of the same name. The temporary folder, ours alone, is removed either way."""
    dest = Path(dest)
    dest.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=TEMP_PREFIX, dir=dest))
    try:
        yield tmp
        _move_into(tmp, dest)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _move_into(src: Path, dest: Path) -> None:
    for item in sorted(src.iterdir()):
        target = dest / item.name
        if item.is_dir():
            target.mkdir(exist_ok=True)
            _move_into(item, target)
        else:
            os.replace(item, target)


def written_files(folder: str | Path) -> list[str]:
    """Every file under ``folder``, as paths relative to it (``figures/a.png``), sorted."""
    root = Path(folder)
    return sorted(str(p.relative_to(root)) for p in root.rglob("*") if p.is_file())


def remove_stale(dest: str | Path, previous: list[str], current: list[str], kind: OutputKind) -> list[str]:
    """Remove from ``dest`` the files of ``previous`` (what the command wrote there before) that ``current`` no
    longer has; only names of ``kind`` (:attr:`OutputKind.names`, :attr:`OutputKind.nested`) are touched. Returns
    what was removed."""
    dest = Path(dest)
    removed = []
    for rel in sorted(set(previous) - set(current)):
        parts = Path(rel).parts
        ours = (len(parts) == 1 and parts[0] in (kind.names or ())) or (
            len(parts) == 2 and parts[0] in kind.nested and _matches(parts[1], kind.nested[parts[0]])
        )
        target = dest / rel
        if ours and target.is_file() and not target.is_symlink():
            target.unlink()
            removed.append(rel)
    return removed
