"""Actuators of the co-simulation: one per physical joint, an FMU through fmpy or the ideal built-in.

Physical joints and joint roles
-------------------------------
The six physical joints are :data:`PHYSICAL_JOINTS` (left/right ankle, knee, hip). The model's joint
*roles* 1..6 are stance ankle, stance knee, stance hip, swing hip, swing knee, swing ankle (model.md §1,
(3.28)); the leg exchange after each step (3.47)–(3.48) swaps which physical leg holds the stance roles.
:func:`role_of` maps a physical joint to its role and sign for a given stance leg.

The physical angle is measured distal link relative to proximal link, the convention of the *swing*
roles (θ4 = q3 − q5, θ5 = q4 − q3, θ6 = q_p2 − q4); the stance roles measure the same joint the other
way round (θ1 = q1 − q_p1, ...), so for a stance role ``θ_phys = −θ_role`` and ``Γ_phys = −Γ_role``
(power Γθ̇ is the same). With this sign the physical angle is continuous through the leg exchange:
the new stance knee's θ2⁺ = −θ5⁻ (E of (3.47) swaps q1 ↔ q4, q2 ↔ q3).

Actuators
---------
* :class:`IdealActuator`: torque = torque_ref, no dynamics; lossless and reversible, so
  E_el = E_mech = Σ Γ Δθ (the "electrical-energy-free" reference).
* :class:`FMUActuator`: an FMI 2.0 Co-Simulation FMU with the common interface of ``fmus/README.md``
  (inputs ``torque_ref``, ``omega``, ``theta``, ``mode``; outputs ``torque``, ``P_el``, ``E_el``,
  ``E_mech``, ``E_loss``, ``E_stored``, ...), stepped through fmpy's low-level ``fmi2SetReal`` /
  ``fmi2DoStep`` / ``fmi2GetReal`` with preallocated ctypes arrays (TOOLCHAIN.md: 2.2 µs against
  3.7 µs per step for the wrappers). Per-joint parameter presets come from ``fmus/presets.toml``
  (``[<modelIdentifier>.<ankle|knee|hip>]``), then the caller's overrides.
"""

from __future__ import annotations

import atexit
import ctypes
import hashlib
import os
import shutil
import tempfile
import tomllib
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache, partial
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from multibody.errors import FMUError

ROOT = Path(__file__).resolve().parents[1]
#: Where ``make -C fmus`` puts the FMUs and the per-joint presets.
FMU_BUILD = ROOT / "fmus" / "build"
PRESETS = ROOT / "fmus" / "presets.toml"


@dataclass(frozen=True)
class NamedActuator:
    """An actuator that a study file or the command line names (besides a path to an ``.fmu`` file).

    Attributes:
        name: its name; fmu: its FMU's file in :data:`FMU_BUILD`, None for the ideal built-in;
        description: what it is.
    """

    name: str
    fmu: str | None
    description: str


#: The one registry of named actuators (:class:`NamedActuator`), by name.
ACTUATORS: dict[str, NamedActuator] = {
    a.name: a
    for a in (
        NamedActuator("ideal", None, "torque = demand, lossless (IdealActuator)"),
        NamedActuator("ieha", "IEHA.fmu", "the integrated electro-hydrostatic actuator (fmus/ieha)"),
        NamedActuator("electric", "ElectricDrive.fmu", "the geared electric drive (fmus/electric)"),
    )
}
#: The named actuators that are FMUs: name → FMU file in FMU_BUILD (from :data:`ACTUATORS`).
NAMED_FMUS: dict[str, str] = {n: a.fmu for n, a in ACTUATORS.items() if a.fmu is not None}
#: Every actuator name accepted besides a path to an ``.fmu`` file (from :data:`ACTUATORS`).
ACTUATOR_NAMES: tuple[str, ...] = tuple(ACTUATORS)

PHYSICAL_JOINTS: tuple[str, ...] = ("left_ankle", "left_knee", "left_hip", "right_ankle", "right_knee", "right_hip")
#: Joint kind of each physical joint (the preset table to use).
JOINT_KIND: dict[str, str] = {j: j.split("_")[1] for j in PHYSICAL_JOINTS}

#: Working modes of a physical joint (see :func:`working_modes`).
WORKING_MODES: tuple[str, ...] = ("normal", "storage", "held")

#: Role index (0-based) of each joint kind, for the stance leg and for the swing leg (model.md §1).
_STANCE_ROLE = {"ankle": 0, "knee": 1, "hip": 2}
_SWING_ROLE = {"hip": 3, "knee": 4, "ankle": 5}

#: The outputs every FMU of the common interface must have (fmus/README.md "Interface"), in this order first.
REQUIRED_OUTPUTS: tuple[str, ...] = ("torque", "P_el", "E_el", "E_mech", "E_loss", "E_stored")
#: The ideal built-in's outputs: the required ones and E_unmet (always 0 J).
COMMON_OUTPUTS: tuple[str, ...] = (*REQUIRED_OUTPUTS, "E_unmet")
#: Outputs the co-simulation uses where an FMU has them (fmus/README.md "Interface"): E_unmet (J, demanded motoring
#: work not delivered; 0 where absent), torque_mean (N·m, the look-ahead's step mean), limited (Integer, a limit is
#: active; recorded in the time series), J_reflected (kg·m², reported), and any E_loss_<kind> (J, joins the loss
#: breakdown of the energy tables).
OPTIONAL_OUTPUTS: tuple[str, ...] = ("E_unmet", "torque_mean", "limited", "J_reflected")
#: An optional output of the common interface: the torque's mean over the last communication step, its angular
#: impulse over the step divided by the step (fmus/README.md "Interface"). The look-ahead coupling applies it over
#: the step where the FMU has it (cosim.fmu_stepping, CoSimSettings.step_mean_torque).
STEP_MEAN_TORQUE = "torque_mean"
#: An optional input and output pair (fmus/README.md "Interface"): given a rate perturbation δ > 0
#: (``sensitivity_delta``), the FMU's step also reports −∂torque_mean/∂ω over it by central difference
#: (``torque_mean_rate_sensitivity``), the interface damper's probe without its FMI calls (cosim.interface_damping).
RATE_SENSITIVITY = ("sensitivity_delta", "torque_mean_rate_sensitivity")
COMMON_INPUTS: tuple[str, ...] = ("torque_ref", "omega", "theta")


def role_of(joint: str, stance_leg: str) -> tuple[int, float]:
    """The role index (0..5) of a physical joint and the sign ``θ_phys = s·θ_role`` (module docstring).

    Args:
        joint: one of :data:`PHYSICAL_JOINTS`.
        stance_leg: ``"left"`` or ``"right"``.
    """
    leg, kind = joint.split("_")
    if leg == stance_leg:
        return _STANCE_ROLE[kind], -1.0
    return _SWING_ROLE[kind], 1.0


def role_maps(stance_leg: str) -> tuple[np.ndarray, np.ndarray]:
    """``(index (6,), sign (6,))`` such that physical joint j has role ``index[j]`` and sign ``sign[j]``."""
    pairs = [role_of(j, stance_leg) for j in PHYSICAL_JOINTS]
    return np.array([p[0] for p in pairs]), np.array([p[1] for p in pairs])


def working_modes(stance_leg: str, knee_locked: bool, storage: bool) -> tuple[str, ...]:
    """Working mode of each physical joint during a single-support step (issue #7, model.md §6).

    The stance knee is ``"storage"`` when it is locked and stores (chapter 7, case B2), ``"held"`` when it
    is locked without storage; every other joint (and the stance knee of an unlocked gait) is ``"normal"``.
    """
    modes = []
    for joint in PHYSICAL_JOINTS:
        role, _ = role_of(joint, stance_leg)
        if role == 1 and knee_locked:
            modes.append("storage" if storage else "held")
        else:
            modes.append("normal")
    return tuple(modes)


class ActuatorError(RuntimeError):
    """An actuator could not be loaded or stepped (the message names the FMU and the call).

    A RuntimeError, not :class:`multibody.errors.FMUError` (a ValueError): the study runner records a ValueError
    raised while it resolves a walk (``build_digest`` of a missing FMU) as that unit's error and goes on, and the
    command line prints a ValueError as a usage error (exit 2), where a missing FMU stops the study today.
    """


class FMUStatusError(ActuatorError, FMUError):
    """An FMI call returned fmi2Discard, fmi2Error or fmi2Fatal: the message names the FMU, the joint, the call, the
    status and the FMU's own last log message. Inside a walk it ends the walk with status ``actuator_failure`` and
    this reason; outside one (an :class:`FMUActuator` stepped directly) it is also a
    :class:`multibody.errors.FMUError`, which the command line exits with status 3."""


def resolve_actuator(name: str, base: Path | None = None) -> Path | None:
    """The one registry lookup: a name of :data:`ACTUATORS` resolves to its file in :data:`FMU_BUILD` (None for the
    ideal built-in), any other value is a path to an FMU (relative to ``base`` when given, e.g. a study file's folder).

    Raises:
        ActuatorError: a named FMU not built, a value that is neither a name nor an ``.fmu`` path, a missing file.
    """
    named = ACTUATORS.get(name)
    if named is not None:
        if named.fmu is None:
            return None
        path = FMU_BUILD / named.fmu
        if not path.is_file():
            raise ActuatorError(f"actuator {name!r}: {path} is missing; build it with `make -C fmus`")
        return path
    path = Path(name).expanduser()
    if base is not None and not path.is_absolute():
        path = base / path
    if path.suffix != ".fmu":
        raise ActuatorError(
            f"actuator must be one of {', '.join(ACTUATOR_NAMES)} or a path to an .fmu file, got {name!r}"
        )
    if not path.is_file():
        raise ActuatorError(f"actuator: no FMU at {path}")
    return path


#: The joint kinds an actuator is chosen for; each has a stance and a swing role.
JOINT_KINDS: tuple[str, ...] = ("ankle", "knee", "hip")


@dataclass(frozen=True)
class ActuatorSpec:
    """Which actuator drives the joints.

    Attributes:
        name: a name of :data:`ACTUATORS` (``"ideal"``, ``"ieha"``, ``"electric"``) or a path to an FMU with the common
            interface.
        parameters: per joint kind (``"ankle"``, ``"knee"``, ``"hip"``), FMI parameter values applied after
            the presets, e.g. ``{"knee": {"P_limit": 120.0}}``; a physical joint's own (``"right_knee"``) after those.
        use_presets: apply ``fmus/presets.toml`` for the FMU's model identifier.
        joints: per joint kind, another actuator (a name or an FMU path) than ``name``, e.g.
            ``{"knee": "ieha"}`` with ``name="ideal"``: IEHA knees, ideal ankles and hips.
        mode_inputs: the FMU's integer ``mode`` input for each working mode. Defaults: normal 0,
            storage 1 (IEHA: distributor D blocks the joint and the pump charges the accumulator), held 1
            (electric: the brake holds). For the IEHA "held" is 0: its mode 1 would charge the
            accumulator, and the multibody knee lock carries the joint anyway.
        joint_modes: per joint kind, working mode → ``mode`` input over :attr:`mode_inputs`, e.g.
            ``{"knee": {"storage": 1, "held": 2}}`` (a study's ``[cosim.joints.knee] storage_mode``, ``held_mode``).
    """

    name: str = "ideal"
    parameters: dict[str, dict[str, float]] | None = None
    use_presets: bool = True
    joints: dict[str, str] | None = None
    mode_inputs: dict[str, int] | None = None
    joint_modes: dict[str, dict[str, int]] | None = None

    def name_for(self, kind: str) -> str:
        """The actuator (a name or an FMU path) at the joints of ``kind`` (``"ankle"``, ``"knee"``, ``"hip"``)."""
        return (self.joints or {}).get(kind, self.name)

    def kinds_driven_by(self, name: str) -> list[str]:
        """The joint kinds of :data:`JOINT_KINDS` whose actuator is ``name`` (e.g. the IEHA's, which gait sizing
        sizes)."""
        return [kind for kind in JOINT_KINDS if self.name_for(kind) == name]

    def resolve(self, name: str | None = None) -> Path | None:
        """The FMU path of ``name`` (default: :attr:`name`), None for the ideal actuator (:func:`resolve_actuator`)."""
        return resolve_actuator(self.name if name is None else name)

    def modes_for(self, kind: str, model_identifier: str | None) -> dict[str, int]:
        """The ``mode`` input of each working mode at the joints of ``kind``: the defaults of the model
        (:func:`default_mode_inputs`), then :attr:`mode_inputs`, then :attr:`joint_modes` of ``kind``."""
        return default_mode_inputs(model_identifier) | (self.mode_inputs or {}) | (self.joint_modes or {}).get(kind, {})


class IdealActuator:
    """torque = torque_ref, lossless: E_el = E_mech = Σ torque·Δθ (module docstring)."""

    output_names: tuple[str, ...] = COMMON_OUTPUTS
    can_rollback = True
    model_identifier = "ideal"

    def __init__(self, joint: str) -> None:
        self.joint = joint
        self.torque_ref = 0.0
        self.e_mech = 0.0
        self.mode = 0
        self._kept = 0.0

    def save_state(self) -> None:
        self._kept = self.e_mech

    def restore_state(self) -> None:
        self.e_mech = self._kept

    def set_inputs(self, torque_ref: float, omega: float, theta: float, mode: int) -> None:
        self.torque_ref, self.mode = float(torque_ref), int(mode)

    def step(self, t: float, h: float, delta_theta: float) -> None:
        """Advance over [t, t + h]; the joint turned by ``delta_theta`` under the held torque."""
        self.e_mech += self.torque_ref * delta_theta
        self._p = self.torque_ref * delta_theta / h if h > 0 else 0.0

    def torque(self) -> float:
        return self.torque_ref

    def outputs(self) -> np.ndarray:
        p = getattr(self, "_p", 0.0)
        return np.array([self.torque_ref, p, self.e_mech, self.e_mech, 0.0, 0.0, 0.0])

    def close(self) -> None:
        pass


_STATUS = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")
#: Log messages kept per FMU instance (a walk's log file lists them; the warnings are all counted).
MAX_MESSAGES = 10000
#: A failed call's message names at most this many of the FMU's error messages (the latest ones).
NAMED_ERRORS = 5


class _Unpacked:
    """An FMU extracted once per process into ``hydroid_cosim_<pid>_<name>_*`` in the temporary directory, removed
    at exit; the folders of processes that were killed before their exit are removed by the next extraction."""

    cache: ClassVar[dict[Path, tuple[str, object]]] = {}

    @classmethod
    def get(cls, path: Path) -> tuple[str, Any]:
        from fmpy import extract, read_model_description

        key = path.resolve()
        if key not in cls.cache:
            _remove_orphaned_extractions()
            directory = tempfile.mkdtemp(prefix=f"{_EXTRACTED}{os.getpid()}_{path.stem}_")
            atexit.register(shutil.rmtree, directory, ignore_errors=True)
            try:
                md = read_model_description(str(path))
                extract(str(path), directory)
            except Exception as exc:  # fmpy raises several types for broken files
                raise ActuatorError(f"actuator: cannot read the FMU {path}: {exc}") from None
            cls.cache[key] = (directory, md)
        return cls.cache[key]


_EXTRACTED = "hydroid_cosim_"


def _remove_orphaned_extractions() -> None:
    """Remove the FMU folders (:class:`_Unpacked`) of this host's processes that no longer exist (killed, so their
    exit handler never ran)."""
    for folder in Path(tempfile.gettempdir()).glob(f"{_EXTRACTED}*_*_*"):
        pid = folder.name.removeprefix(_EXTRACTED).split("_", 1)[0]
        if not pid.isdigit() or int(pid) == os.getpid():
            continue
        try:
            os.kill(int(pid), 0)
        except ProcessLookupError:
            shutil.rmtree(folder, ignore_errors=True)
        except OSError:  # exists (another user's) or cannot tell: leave it
            pass


def load_presets(model_identifier: str, path: Path = PRESETS) -> dict[str, dict[str, float]]:
    """``{kind: {parameter: value}}`` for one model identifier from ``fmus/presets.toml`` (empty if absent)."""
    if not path.is_file():
        return {}
    stat = path.stat()
    data = _parsed_presets(path, stat.st_mtime_ns, stat.st_size)
    return {kind: dict(values) for kind, values in data.get(model_identifier, {}).items()}


@lru_cache(maxsize=8)
def _parsed_presets(path: Path, mtime_ns: int, size: int) -> dict:
    """The presets file parsed, once per version of it (a walk asks for it once per joint)."""
    return tomllib.loads(path.read_text())


@lru_cache(maxsize=32)
def _fmu_digest(path: Path, mtime_ns: int, size: int) -> str:
    """sha256 of an FMU archive's members (names and bytes; not the zip's dates, which change with every build)."""
    digest = hashlib.sha256()
    try:
        with zipfile.ZipFile(path) as archive:
            for name in sorted(archive.namelist()):
                digest.update(name.encode() + b"\0" + archive.read(name) + b"\0")
    except (OSError, zipfile.BadZipFile) as exc:
        raise ActuatorError(f"actuator: cannot read the FMU {path}: {exc}") from None
    return digest.hexdigest()


def build_digest(names: list[str] | tuple[str, ...], presets: Path = PRESETS) -> str:
    """One digest of what the named actuators compute with: each FMU's content and the preset tables.

    A study's walks are keyed by it, so rebuilding an FMU from changed sources, or changing the sizing
    rules behind ``fmus/presets.toml``, re-runs the walks instead of reusing results of another actuator
    (the ideal actuator contributes its name only). A missing FMU gets the clear error of
    :meth:`ActuatorSpec.resolve`.
    """
    digest = hashlib.sha256()
    for name in sorted(set(names)):
        path = ActuatorSpec(name).resolve()
        if path is None:
            digest.update(f"{name}\0".encode())
            continue
        stat = path.stat()
        digest.update(f"{name}\0{_fmu_digest(path.resolve(), stat.st_mtime_ns, stat.st_size)}\0".encode())
    digest.update(presets.read_bytes() if presets.is_file() else b"no presets")
    return digest.hexdigest()[:16]


class FMUActuator:
    """One Co-Simulation instance of an FMU with the common interface, for one physical joint.

    Every FMI call's status is checked: fmi2Warning is counted (:attr:`warnings`), fmi2Discard, fmi2Error and
    fmi2Fatal raise :class:`FMUStatusError` naming the call with the FMU's own last log message. The FMU's log
    messages are kept with the time of the step they came from (:attr:`messages`).

    Args:
        path: the ``.fmu`` file.
        joint: the physical joint (instance name, preset kind).
        parameters: FMI parameter values set before initialisation.
        start_time: the experiment start (s).
    """

    def __init__(self, path: Path, joint: str, parameters: dict[str, float], start_time: float = 0.0) -> None:
        from fmpy.fmi2 import (
            FMU2Slave,
            fmi2CallbackAllocateMemoryTYPE,
            fmi2CallbackFreeMemoryTYPE,
            fmi2CallbackFunctions,
            fmi2CallbackLoggerTYPE,
        )

        directory, md = _Unpacked.get(path)
        if md.coSimulation is None:
            raise ActuatorError(f"actuator: {path.name} has no Co-Simulation interface")
        self.path, self.joint = path, joint
        self.model_identifier = md.coSimulation.modelIdentifier
        variables = {v.name: v for v in md.modelVariables}
        missing = [n for n in (*COMMON_INPUTS, "mode", *REQUIRED_OUTPUTS) if n not in variables]
        if missing:
            raise ActuatorError(f"actuator: {path.name} lacks the common interface variables {missing}")
        #: the FMU's log messages: (t, status, message), t the start of the step (or the start time) they came from
        self.messages: list[tuple[float, str, str]] = []
        #: log messages and call statuses at fmi2Warning
        self.warnings = 0
        self.t_now = start_time
        self._logger = fmi2CallbackLoggerTYPE(self._log)
        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = self._logger
        libc = ctypes.CDLL(None)
        libc.calloc.restype = ctypes.c_void_p
        self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(libc.calloc)
        self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(libc.free)
        self._c = None
        try:
            self.fmu = FMU2Slave(
                guid=md.guid, unzipDirectory=directory, modelIdentifier=self.model_identifier, instanceName=joint
            )
        except Exception as exc:  # no binary for this platform, or one that cannot be loaded
            raise ActuatorError(f"actuator {path.name}: cannot load its binary: {exc}") from None
        outputs = [v for v in md.modelVariables if v.causality == "output"]
        real_outputs = [v.name for v in outputs if v.type == "Real" and v.name not in REQUIRED_OUTPUTS]
        self.real_output_names: tuple[str, ...] = (*REQUIRED_OUTPUTS, *real_outputs)
        self.int_output_names = tuple(v.name for v in outputs if v.type in ("Integer", "Enumeration", "Boolean"))
        #: every output: the required Real ones first, then the model's own Real ones, then its Integer ones
        #: (e.g. ``limited``, as floats)
        self.output_names: tuple[str, ...] = (*self.real_output_names, *self.int_output_names)
        #: the FMU has the optional STEP_MEAN_TORQUE output
        self.has_step_mean = STEP_MEAN_TORQUE in self.output_names
        #: the FMU has the optional RATE_SENSITIVITY pair (and the step mean it differences)
        delta_in = variables.get(RATE_SENSITIVITY[0])
        self.has_rate_sensitivity = (
            self.has_step_mean
            and delta_in is not None
            and delta_in.causality == "input"
            and delta_in.type == "Real"
            and RATE_SENSITIVITY[1] in self.real_output_names
        )
        self._torque_at = 0  # the output torque() returns: 0 (torque) or the step mean's (use_step_mean)
        try:
            self._initialise(variables, parameters, start_time)
            self.J_reflected = 0.0
            if "J_reflected" in variables:
                vr = variables["J_reflected"].valueReference
                self.J_reflected = float(self._call(lambda: self.fmu.getReal([vr]), "fmi2GetReal(J_reflected)")[0])
            self._bind(variables, md)
            self._get_outputs()
        except BaseException:
            self.close()
            raise

    def _call(self, call: Callable[[], Any], what: str = "") -> Any:
        """An fmpy wrapper call (they raise on a status above fmi2Warning) as :class:`FMUStatusError`."""
        try:
            return call()
        except ActuatorError:
            raise
        except Exception as exc:
            raise FMUStatusError(self._named(what or "FMI call", str(exc))) from None

    def _named(self, call: str, problem: str) -> str:
        """The message of a failed call: FMU, joint, call, problem, and what the FMU logged: its last
        :data:`NAMED_ERRORS` error messages (a failed initialisation logs each bad parameter, then a summary), else
        its last message."""
        errors = [m for _t, level, m in self.messages if level in ("Error", "Fatal")][-NAMED_ERRORS:]
        shown = errors or [m for _t, _level, m in self.messages[-1:]]
        logged = f"; the FMU logged: {' | '.join(shown)}" if shown else ""
        return f"actuator {self.path.name}, joint {self.joint}: {call} {problem}{logged}"

    def _check(self, status: int, call: str, logged: int) -> None:
        """Raise on fmi2Discard/Error/Fatal; count an fmi2Warning that logged nothing since ``logged`` messages."""
        if status == 1:
            if len(self.messages) == logged:
                self.warnings += 1
        elif status:
            name = _STATUS[status] if 0 <= status < len(_STATUS) else str(status)
            raise FMUStatusError(self._named(call, f"returned fmi2{name}"))

    def _initialise(self, variables: dict, parameters: dict[str, float], start_time: float) -> None:
        """Instantiate the FMU and set its parameters in initialisation mode."""
        path, joint = self.path, self.joint
        self._call(lambda: self.fmu.instantiate(callbacks=self._callbacks, loggingOn=True), "fmi2Instantiate")
        self._c = self.fmu.component
        self._call(lambda: self.fmu.setupExperiment(startTime=start_time), "fmi2SetupExperiment")
        self._call(self.fmu.enterInitializationMode, "fmi2EnterInitializationMode")
        for name, value in parameters.items():
            var = variables.get(name)
            if var is None or var.causality not in ("parameter", "input"):
                raise ActuatorError(f"actuator {path.name}, joint {joint}: no parameter named {name!r}")
            self._call(partial(self._set_parameter, var, value), f"setting {name} = {value!r}:")
        self._call(self.fmu.exitInitializationMode, "fmi2ExitInitializationMode")

    def _set_parameter(self, var: Any, value: float) -> None:
        if var.type == "Real":
            self.fmu.setReal([var.valueReference], [float(value)])
        elif var.type == "Boolean":
            self.fmu.setBoolean([var.valueReference], [bool(value)])
        else:
            self.fmu.setInteger([var.valueReference], [int(value)])

    def _bind(self, variables: dict, md: object) -> None:
        """The preallocated ctypes buffers of the inputs and outputs, the FMU-state slots and the raw FMI calls."""
        inputs = (*COMMON_INPUTS, RATE_SENSITIVITY[0]) if self.has_rate_sensitivity else COMMON_INPUTS
        vr_in = [variables[n].valueReference for n in inputs]
        vr_out = [variables[n].valueReference for n in self.real_output_names]
        vr_int = [variables[n].valueReference for n in self.int_output_names]
        self._n_in = len(vr_in)
        self._vr_in = (ctypes.c_uint * self._n_in)(*vr_in)
        self._in = (ctypes.c_double * self._n_in)()
        self._rate_sensitivity_at = (
            self.real_output_names.index(RATE_SENSITIVITY[1]) if self.has_rate_sensitivity else -1
        )
        self._n_real = len(vr_out)
        self._vr_out = (ctypes.c_uint * len(vr_out))(*vr_out)
        self._out = (ctypes.c_double * len(vr_out))()
        self._out_view = np.ctypeslib.as_array(self._out)
        self._vr_torque = (ctypes.c_uint * 1)(vr_out[self._torque_at])  # the output torque() returns, alone
        self._torque_value = (ctypes.c_double * 1)()
        self._n_int = len(vr_int)
        self._vr_int = (ctypes.c_uint * max(len(vr_int), 1))(*vr_int)
        self._int = (ctypes.c_int * max(len(vr_int), 1))()
        self._int_view = np.ctypeslib.as_array(self._int)
        self._vr_mode = (ctypes.c_uint * 1)(variables["mode"].valueReference)
        self._mode_value = (ctypes.c_int * 1)(0)
        self._mode = 0
        #: the FMU can roll back a step (needed by the look-ahead coupling of cosim.coupling)
        self.can_rollback = bool(md.coSimulation.canGetAndSetFMUstate)  # type: ignore[attr-defined]
        self._state = ctypes.c_void_p()
        self._probe_state = ctypes.c_void_p()  # a second slot, for the interface damper's probe
        # Raw FMI calls (the shared library's functions, typed by fmpy): fmpy's wrappers raise on a bad
        # status, these return it, checked by _check.
        dll = self.fmu.dll
        self._set_real = dll.fmi2SetReal
        self._get_real = dll.fmi2GetReal
        self._do_step = dll.fmi2DoStep
        self._set_integer = dll.fmi2SetInteger
        self._get_integer = dll.fmi2GetInteger
        self._get_state = dll.fmi2GetFMUstate
        self._set_state = dll.fmi2SetFMUstate
        self._free_state = dll.fmi2FreeFMUstate

    def _log(self, env: object, instance: bytes, status: int, category: bytes, message: bytes) -> None:
        name = _STATUS[status] if 0 <= status < len(_STATUS) else str(status)
        if name == "Warning":
            self.warnings += 1
        if len(self.messages) < MAX_MESSAGES:
            self.messages.append((self.t_now, name, (message or b"").decode(errors="replace")))

    def set_inputs(self, torque_ref: float, omega: float, theta: float, mode: int, delta: float = 0.0) -> None:
        """The inputs of the coming step; ``delta`` > 0 asks an FMU with :attr:`has_rate_sensitivity` for
        :meth:`rate_sensitivity` over it (0: not computed; ignored by the others)."""
        logged = len(self.messages)
        self._in[0], self._in[1], self._in[2] = torque_ref, omega, theta
        if self._n_in == 4:
            self._in[3] = delta
        status = self._set_real(self._c, self._vr_in, self._n_in, self._in)
        if status:
            self._check(status, "fmi2SetReal(torque_ref, omega, theta)", logged)
        if mode != self._mode:
            self._mode_value[0] = mode
            status = self._set_integer(self._c, self._vr_mode, 1, self._mode_value)
            if status:
                self._check(status, f"fmi2SetInteger(mode = {mode})", logged)
            self._mode = mode

    def step(self, t: float, h: float, delta_theta: float) -> None:
        self.t_now = t
        logged = len(self.messages)
        status = self._do_step(self._c, t, h, 1)
        if status:
            self._check(status, f"fmi2DoStep({t:.6f}, {h:.3e})", logged)
        self._get_outputs()

    def save_state(self, slot: int = 0) -> None:
        """Keep the FMU state (fmi2GetFMUstate into one reused buffer per slot: 0 for the step's rollback, 1 for
        the interface damper's probe)."""
        status = self._get_state(self._c, ctypes.byref(self._probe_state if slot else self._state))
        if status:
            self._check(status, "fmi2GetFMUstate", len(self.messages))

    def restore_state(self, slot: int = 0, read_outputs: bool = True) -> None:
        """Go back to the state kept by :meth:`save_state` in ``slot``; ``read_outputs=False`` skips reading the
        outputs back (the caller steps the FMU next)."""
        status = self._set_state(self._c, self._probe_state if slot else self._state)
        if status:
            self._check(status, "fmi2SetFMUstate", len(self.messages))
        if read_outputs:
            self._get_outputs()

    def probe_torques(self, t: float, h: float, inputs: tuple, omegas: tuple[float, ...]) -> list[float]:
        """The torque (:meth:`torque`) over [t, t + h] at each joint rate of ``omegas``, each stepped from the state
        saved in slot 0 with ``inputs`` (torque_ref, ω, θ, mode; ω replaced) and restored after (the interface
        damper's probes, :mod:`cosim.interface_damping`): only that output is read. The FMU is left at the saved
        state, its inputs with it (an FMU state holds its input values, FMI 2.0 §2.1.8)."""
        c, values, torques = self._c, self._in, []
        torque_ref, _, theta, _ = inputs
        self.t_now = t
        for omega in omegas:
            logged = len(self.messages)
            values[0], values[1], values[2] = torque_ref, omega, theta
            status = self._set_real(c, self._vr_in, 3, values)
            if status:
                self._check(status, "fmi2SetReal(torque_ref, omega, theta)", logged)
            status = self._do_step(c, t, h, 1)
            if status:
                self._check(status, f"fmi2DoStep({t:.6f}, {h:.3e})", logged)
            status = self._get_real(c, self._vr_torque, 1, self._torque_value)
            if status:
                self._check(status, "fmi2GetReal(torque)", logged)
            status = self._set_state(c, self._state)
            if status:
                self._check(status, "fmi2SetFMUstate", logged)
            torques.append(self._torque_value[0])
        return torques

    def _get_outputs(self) -> None:
        status = self._get_real(self._c, self._vr_out, self._n_real, self._out)
        if status:
            self._check(status, "fmi2GetReal(outputs)", len(self.messages))

    def use_step_mean(self, on: bool) -> None:
        """Whether :meth:`torque` is the torque's mean over the last step (STEP_MEAN_TORQUE, which the FMU must
        have) or its value at the step's end (``torque``, the default)."""
        if on and not self.has_step_mean:
            raise ActuatorError(f"actuator {self.path.name}: no output {STEP_MEAN_TORQUE!r} (mean torque over a step)")
        self._torque_at = self.output_names.index(STEP_MEAN_TORQUE) if on else 0
        self._vr_torque[0] = self._vr_out[self._torque_at]

    def torque(self) -> float:
        """The torque that acts on the joint over the last step (:meth:`use_step_mean`)."""
        return self._out[self._torque_at]

    def rate_sensitivity(self) -> float:
        """−∂torque_mean/∂ω over the last step, computed by the FMU where it was asked (``set_inputs(delta=…)``)."""
        return self._out[self._rate_sensitivity_at]

    def outputs(self) -> np.ndarray:
        """Every output (:attr:`output_names`) after the last step (the Integer ones read here: the probes and redone
        steps of the look-ahead coupling read only the Real ones)."""
        if not self._n_int:
            return self._out_view.copy()
        status = self._get_integer(self._c, self._vr_int, self._n_int, self._int)
        if status:
            self._check(status, "fmi2GetInteger(outputs)", len(self.messages))
        values = np.empty(self._n_real + self._n_int)
        values[: self._n_real] = self._out_view
        values[self._n_real :] = self._int_view[: self._n_int]
        return values

    def close(self) -> None:
        if self._c is None:
            return
        try:
            for state in (getattr(self, "_state", None), getattr(self, "_probe_state", None)):
                if state:
                    self.fmu.dll.fmi2FreeFMUstate(self._c, ctypes.byref(state))
            self.fmu.terminate()
            self.fmu.freeInstance()
        except Exception:  # already freed or failed: nothing left to release
            pass
        self._c = None


def default_mode_inputs(model_identifier: str | None) -> dict[str, int]:
    """The FMU ``mode`` input of each working mode (see :class:`ActuatorSpec`)."""
    held = 0 if model_identifier == "IEHA" else 1
    return {"normal": 0, "storage": 1, "held": held}


def _require_conforming(path: Path) -> None:
    """The static checks of :mod:`cosim.fmu_check` (cached by file), as an :class:`ActuatorError`: an FMU whose
    ``mode`` is Real, say, is refused before any FMI call could crash on it."""
    from .fmu_check import FMUCheckError, require_conforming

    try:
        require_conforming(path)
    except FMUCheckError as exc:
        raise ActuatorError(str(exc)) from None


def make_actuators(spec: ActuatorSpec, start_time: float = 0.0) -> tuple[list, list[dict[str, int]], str]:
    """One actuator per physical joint, the mode-input map of each, and a description.

    Raises:
        ActuatorError: a missing or broken FMU, an unknown parameter or joint kind, a failed initialisation.
    """
    choice = spec.joints or {}
    extra = spec.parameters or {}
    for kind in (*choice, *extra, *(spec.joint_modes or {})):
        if kind not in _STANCE_ROLE and not (kind in extra and kind in PHYSICAL_JOINTS):  # a joint's own parameters
            raise ActuatorError(f"actuator: joint kind must be ankle, knee or hip, got {kind!r}")
    for kind, mapping in (spec.joint_modes or {}).items():
        unknown = sorted(set(mapping) - set(WORKING_MODES))
        if unknown:
            raise ActuatorError(f"actuator: {kind}: working modes are {', '.join(WORKING_MODES)}; got {unknown}")
    acts: list = []
    modes: list[dict[str, int]] = []
    names: dict[str, str] = {}
    try:
        for joint in PHYSICAL_JOINTS:
            kind = JOINT_KIND[joint]
            name = spec.name_for(kind)
            path = spec.resolve(name)
            if path is None:
                acts.append(IdealActuator(joint))
                modes.append(spec.modes_for(kind, None))
                names[kind] = "ideal"
                continue
            _require_conforming(path)
            _, md = _Unpacked.get(path)
            ident = md.coSimulation.modelIdentifier if md.coSimulation is not None else ""
            presets = load_presets(ident) if spec.use_presets else {}
            params = {**presets.get(kind, {}), **extra.get(kind, {}), **extra.get(joint, {})}
            acts.append(FMUActuator(path, joint, params, start_time))
            modes.append(spec.modes_for(kind, ident))
            names[kind] = f"{ident} ({path.name})"
    except BaseException:
        for a in acts:
            a.close()
        raise
    kinds = set(names.values())
    description = kinds.pop() if len(kinds) == 1 else ", ".join(f"{k}: {v}" for k, v in names.items())
    return acts, modes, description


__all__ = [
    "ACTUATORS",
    "ACTUATOR_NAMES",
    "NAMED_FMUS",
    "PHYSICAL_JOINTS",
    "WORKING_MODES",
    "ActuatorError",
    "ActuatorSpec",
    "FMUActuator",
    "FMUStatusError",
    "IdealActuator",
    "NamedActuator",
    "make_actuators",
    "resolve_actuator",
    "role_maps",
    "role_of",
    "working_modes",
]
