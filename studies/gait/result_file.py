"""Reading a saved optimisation (``result.json`` + ``trajectory.csv``) with every field checked.

One loader for every reader (``hydroid cosim --result``, ``optimize --seed-from``, the study store and its report):
a file that is not what :meth:`GaitResult.save` writes is refused with an :class:`~multibody.errors.InputError` that
names the file and the problem, never a ``TypeError`` deep inside a reader, and never a half-written or edited
trajectory walked as if it were whole. The checks: the JSON schema and its types; finite numbers (a saved
non-finite value is ``null``, so a ``NaN`` literal is never ours); a known gait, case and status; a positive step
time; and, for a gait, the trajectory's columns, finite samples and a time axis from 0 to ``step_time`` within
:data:`TIME_SPAN_TOLERANCE`.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from multibody.errors import InputError

if TYPE_CHECKING:
    from .result import GaitResult

#: The trajectory's first sample is at t = 0 and its last at t = step_time, each within this (s). The samples are
#: written with 17 significant digits, so a whole file meets it to rounding; a truncated one misses it by at least a
#: grid interval (≈ 5 ms on the default 81-sample trajectory).
TIME_SPAN_TOLERANCE = 1e-6
#: The gaits a result may name (:data:`studies.gait.gaits.GAITS`; literal here so that reading a file does not import
#: the gait models).
KNOWN_GAITS = (1, 2, 3)


def _number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _integer(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _number_or_none(value: Any) -> bool:
    return value is None or _number(value)


def _numbers(value: Any, allow_none: bool = False) -> bool:
    check = _number_or_none if allow_none else _number
    return isinstance(value, list) and all(check(v) for v in value)


def _named_numbers(value: Any, allow_none: bool = False) -> bool:
    check = _number_or_none if allow_none else _number
    return isinstance(value, dict) and all(isinstance(k, str) and check(v) for k, v in value.items())


def _positive(value: Any) -> bool:
    return _number(value) and value > 0


def _stiffnesses(value: Any) -> bool:
    """K_1..K_6 (N·m/rad): six finite numbers ≥ 0."""
    return _numbers(value) and len(value) == 6 and all(k >= 0 for k in value)


def _lock_angle(value: Any) -> bool:
    """β (rad) of a locked knee, in [0, π/2) as :class:`studies.gait.cases.CaseOptions` has it, or null."""
    return value is None or (_number(value) and 0.0 <= value < math.pi / 2)


#: Each field's check and what it expects (the required fields are the dataclass fields without a default).
_FIELDS: dict[str, tuple[Callable[[Any], bool], str]] = {
    "message": (lambda v: isinstance(v, str), "a string"),
    "case": (lambda v: isinstance(v, str), "a case name"),
    "speed": (_positive, "a positive speed (m/s)"),
    "objective": (lambda v: isinstance(v, str), "a criterion name"),
    "case_options": (lambda v: isinstance(v, dict), "an object"),
    "criteria": (lambda v: _named_numbers(v, allow_none=True), "criterion names with numbers"),
    "knee_lock_angle": (_lock_angle, "an angle in [0, π/2) rad or null"),
    "springs": (_stiffnesses, "six stiffnesses ≥ 0"),
    "converged": (lambda v: isinstance(v, bool), "true or false"),
    "iterations": (_integer, "an integer"),
    "starts": (_integer, "an integer"),
    "seed": (_integer, "an integer"),
    "max_violation": (_number_or_none, "a number or null"),
    "worst_constraint": (lambda v: isinstance(v, str), "a string"),
    "wall_time_s": (_number_or_none, "a number or null"),
    "impact": (lambda v: _named_numbers(v, allow_none=True), "impulse labels with numbers"),
    "provenance": (lambda v: isinstance(v, dict), "an object"),
    "double_support_time": (lambda v: v is None or (_number(v) and v >= 0), "a number ≥ 0 or null"),
    "foot_gap": (_number_or_none, "a number or null"),
    "spring_mode": (lambda v: v is None or _integer(v), "an integer or null"),
    "springs_double_support": (lambda v: v is None or _stiffnesses(v), "six stiffnesses ≥ 0 or null"),
    "search": (lambda v: isinstance(v, dict), "an object"),
}


def load_result(directory: str | Path) -> GaitResult:
    """The :class:`GaitResult` saved in ``directory``, every field and the trajectory checked (module docstring); an
    :class:`~multibody.errors.InputError` naming the file and the problem otherwise."""
    from .result import RESULT_FILE, TRAJECTORY_FILE, GaitResult

    src = Path(directory)
    path = src / RESULT_FILE
    if not path.is_file():
        raise InputError(f"no {RESULT_FILE} in {src}")
    data = _read_json(path)
    _check_fields(path, data, {f for f in GaitResult.__dataclass_fields__ if f != "trajectory"}, _required_fields())
    gait_like = data["status"] in _gait_statuses()
    if gait_like:
        for name in ("step_length", "step_time"):
            if not _positive(data[name]):
                raise InputError(f"{path}: {name} must be a positive number for a gait, got {data[name]!r}")
        if not _named_numbers(data["parameters"]):
            raise InputError(f"{path}: parameters must be names with finite numbers, got {_short(data['parameters'])}")
    data["trajectory"] = _read_trajectory(src / TRAJECTORY_FILE, data, gait_like)
    return GaitResult(**data)


def _required_fields() -> set[str]:
    from dataclasses import MISSING, fields

    from .result import GaitResult

    return {f.name for f in fields(GaitResult) if f.default is MISSING and f.default_factory is MISSING}


def _gait_statuses() -> tuple[str, ...]:
    from .result import GAIT_STATUSES

    return GAIT_STATUSES


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text(encoding="utf-8"), parse_constant=_no_constant)
    except UnicodeDecodeError as exc:
        raise InputError(f"{path}: not a text file ({exc.reason})") from None
    except json.JSONDecodeError as exc:
        raise InputError(f"{path}: not valid JSON: {exc}") from None
    except InputError as exc:
        raise InputError(f"{path}: {exc}") from None


def _no_constant(name: str) -> Any:
    """``NaN``, ``Infinity``: never written by :meth:`GaitResult.save` (it writes ``null``)."""
    raise InputError(f"non-finite number {name} (a saved result writes null)")


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _check_fields(path: Path, data: Any, known: set[str], required: set[str]) -> None:
    """The top-level object: an object with the required keys, no unknown ones, each of its type."""
    from .result import STATUSES

    if not isinstance(data, dict):
        raise InputError(f"{path}: expected a JSON object, got {type(data).__name__}")
    if missing := sorted(required - set(data)):
        raise InputError(f"{path}: missing keys {missing}")
    if unknown := sorted(set(data) - known):
        raise InputError(f"{path}: unknown keys {unknown}")
    if data["status"] not in STATUSES:
        raise InputError(f"{path}: status must be one of {', '.join(STATUSES)}, got {_short(data['status'])}")
    if not (_integer(data["gait"]) and data["gait"] in KNOWN_GAITS):
        raise InputError(f"{path}: gait must be one of {', '.join(map(str, KNOWN_GAITS))}, got {_short(data['gait'])}")
    for name in ("step_length", "step_time"):
        if not _number_or_none(data[name]) or (data[name] is not None and data[name] <= 0):
            raise InputError(f"{path}: {name} must be a positive number (or null), got {_short(data[name])}")
    if not _named_numbers(data["parameters"], allow_none=True):
        raise InputError(f"{path}: parameters must be names with numbers, got {_short(data['parameters'])}")
    for name, (check, expected) in _FIELDS.items():
        if name in data and not check(data[name]):
            raise InputError(f"{path}: {name} must be {expected}, got {_short(data[name])}")
    from .cases import CASES

    if data["case"] not in CASES:
        raise InputError(f"{path}: case must be one of {', '.join(CASES)}, got {_short(data['case'])}")


def _read_trajectory(csv: Path, data: dict, gait_like: bool) -> pd.DataFrame:
    """The trajectory file; for a gait its columns, finite samples and time span are checked."""
    if not csv.is_file():
        if gait_like:
            raise InputError(f"no {csv.name} in {csv.parent} (a gait's trajectory)")
        return pd.DataFrame()
    try:
        frame = pd.read_csv(csv)
    except pd.errors.EmptyDataError:
        frame = pd.DataFrame()
    except (ValueError, UnicodeDecodeError, pd.errors.ParserError) as exc:
        raise InputError(f"{csv}: not a trajectory table: {str(exc).splitlines()[0]}") from None
    if gait_like:
        _check_trajectory(csv, frame, data)
    return frame


def _check_trajectory(csv: Path, frame: pd.DataFrame, data: dict) -> None:
    from .result import GAIT3_COLUMNS, TRAJECTORY_COLUMNS

    wanted = TRAJECTORY_COLUMNS + (GAIT3_COLUMNS if data["gait"] == 3 else ())
    if missing := [c for c in wanted if c not in frame.columns]:
        raise InputError(f"{csv}: missing columns {missing[:5]}{' ...' if len(missing) > 5 else ''}")
    if len(frame) < 2:
        raise InputError(f"{csv}: {len(frame)} samples; a step has at least 2")
    numeric = [c for c in frame.columns if c != "phase"]
    values = frame[numeric].apply(pd.to_numeric, errors="coerce").to_numpy(dtype=float)
    if not np.all(np.isfinite(values)):
        row, col = np.argwhere(~np.isfinite(values))[0]
        raise InputError(f"{csv}: {numeric[col]} at sample {row} is not a finite number")
    t = frame["t"].to_numpy(dtype=float)
    if np.any(np.diff(t) < 0):
        raise InputError(f"{csv}: the time t decreases at sample {int(np.argmax(np.diff(t) < 0)) + 1}")
    step_time = float(data["step_time"])
    if abs(t[0]) > TIME_SPAN_TOLERANCE or abs(t[-1] - step_time) > TIME_SPAN_TOLERANCE:
        raise InputError(
            f"{csv}: the trajectory spans t = {t[0]:.6g} to {t[-1]:.6g} s, not the step's 0 to {step_time:.6g} s "
            f"(tolerance {TIME_SPAN_TOLERANCE:g} s): truncated or from another result"
        )
