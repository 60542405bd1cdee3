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
import shutil
import tempfile
import tomllib
import zipfile
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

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

#: The outputs every FMU of the common interface has (fmus/README.md "Interface").
COMMON_OUTPUTS: tuple[str, ...] = ("torque", "P_el", "E_el", "E_mech", "E_loss", "E_stored", "E_unmet")
#: An optional output of the common interface: the torque's mean over the last communication step, its angular
#: impulse over the step divided by the step (fmus/README.md "Interface"). The look-ahead coupling applies it over
#: the step where the FMU has it (cosim.fmu_stepping, CoSimSettings.step_mean_torque).
STEP_MEAN_TORQUE = "torque_mean"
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


@dataclass(frozen=True)
class ActuatorSpec:
    """Which actuator drives the joints.

    Attributes:
        name: a name of :data:`ACTUATORS` (``"ideal"``, ``"ieha"``, ``"electric"``) or a path to an FMU with the common
            interface.
        parameters: per joint kind (``"ankle"``, ``"knee"``, ``"hip"``), FMI parameter values applied after
            the presets, e.g. ``{"knee": {"P_limit": 120.0}}``.
        use_presets: apply ``fmus/presets.toml`` for the FMU's model identifier.
        joints: per joint kind, another actuator (a name or an FMU path) than ``name``, e.g.
            ``{"knee": "ieha"}`` with ``name="ideal"``: IEHA knees, ideal ankles and hips.
        mode_inputs: the FMU's integer ``mode`` input for each working mode. Defaults: normal 0,
            storage 1 (IEHA: distributor D blocks the joint and the pump charges the accumulator), held 1
            (electric: the brake holds). For the IEHA "held" is 0: its mode 1 would charge the
            accumulator, and the multibody knee lock carries the joint anyway.
    """

    name: str = "ideal"
    parameters: dict[str, dict[str, float]] | None = None
    use_presets: bool = True
    joints: dict[str, str] | None = None
    mode_inputs: dict[str, int] | None = None

    def name_for(self, kind: str) -> str:
        """The actuator (a name or an FMU path) at the joints of ``kind`` (``"ankle"``, ``"knee"``, ``"hip"``)."""
        return (self.joints or {}).get(kind, self.name)

    def resolve(self, name: str | None = None) -> Path | None:
        """The FMU path of ``name`` (default: :attr:`name`), None for the ideal actuator; a clear error
        when the file is missing."""
        name = self.name if name is None else name
        named = ACTUATORS.get(name)
        if named is not None:
            if named.fmu is None:
                return None
            path = FMU_BUILD / named.fmu
            if not path.is_file():
                raise ActuatorError(f"actuator {name!r}: {path} is missing; build it with `make -C fmus`")
            return path
        path = Path(name)
        if path.suffix != ".fmu":
            raise ActuatorError(
                f"actuator must be one of {', '.join(ACTUATOR_NAMES)} or a path to an .fmu file, got {name!r}"
            )
        if not path.is_file():
            raise ActuatorError(f"actuator: no FMU at {path}")
        return path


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


class _Unpacked:
    """An FMU extracted once per process (removed at exit)."""

    cache: ClassVar[dict[Path, tuple[str, object]]] = {}

    @classmethod
    def get(cls, path: Path) -> tuple[str, Any]:
        from fmpy import extract, read_model_description

        key = path.resolve()
        if key not in cls.cache:
            directory = tempfile.mkdtemp(prefix=f"hydroid_cosim_{path.stem}_")
            atexit.register(shutil.rmtree, directory, ignore_errors=True)
            try:
                md = read_model_description(str(path))
                extract(str(path), directory)
            except Exception as exc:  # fmpy raises several types for broken files
                raise ActuatorError(f"actuator: cannot read the FMU {path}: {exc}") from None
            cls.cache[key] = (directory, md)
        return cls.cache[key]


def load_presets(model_identifier: str, path: Path = PRESETS) -> dict[str, dict[str, float]]:
    """``{kind: {parameter: value}}`` for one model identifier from ``fmus/presets.toml`` (empty if absent)."""
    if not path.is_file():
        return {}
    data = tomllib.loads(path.read_text())
    return {kind: dict(values) for kind, values in data.get(model_identifier, {}).items()}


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
        missing = [n for n in (*COMMON_INPUTS, "mode", *COMMON_OUTPUTS) if n not in variables]
        if missing:
            raise ActuatorError(f"actuator: {path.name} lacks the common interface variables {missing}")
        self.messages: list[tuple[str, str]] = []
        self._logger = fmi2CallbackLoggerTYPE(self._log)
        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = self._logger
        libc = ctypes.CDLL(None)
        libc.calloc.restype = ctypes.c_void_p
        self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(libc.calloc)
        self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(libc.free)
        self.fmu = FMU2Slave(
            guid=md.guid, unzipDirectory=directory, modelIdentifier=self.model_identifier, instanceName=joint
        )
        real_outputs = [
            v.name
            for v in md.modelVariables
            if v.causality == "output" and v.type == "Real" and v.name not in COMMON_OUTPUTS
        ]
        #: every Real output: the common ones first, then the model's own.
        self.output_names: tuple[str, ...] = (*COMMON_OUTPUTS, *real_outputs)
        #: the FMU has the optional STEP_MEAN_TORQUE output
        self.has_step_mean = STEP_MEAN_TORQUE in self.output_names
        self._torque_at = 0  # the output torque() returns: 0 (torque) or the step mean's (use_step_mean)
        self.int_output_names = tuple(
            v.name for v in md.modelVariables if v.causality == "output" and v.type in ("Integer", "Enumeration")
        )
        self._initialise(variables, parameters, start_time)
        self.J_reflected = (
            float(self.fmu.getReal([variables["J_reflected"].valueReference])[0]) if "J_reflected" in variables else 0.0
        )
        self._bind(variables, md)
        self._get_outputs()

    def _initialise(self, variables: dict, parameters: dict[str, float], start_time: float) -> None:
        """Instantiate the FMU and set its parameters in initialisation mode."""
        path, joint = self.path, self.joint
        try:
            self.fmu.instantiate(callbacks=self._callbacks)
            self.fmu.setupExperiment(startTime=start_time)
            self.fmu.enterInitializationMode()
            for name, value in parameters.items():
                var = variables.get(name)
                if var is None or var.causality not in ("parameter", "input"):
                    raise ActuatorError(f"actuator {path.name}, joint {joint}: no parameter named {name!r}")
                if var.type == "Real":
                    self.fmu.setReal([var.valueReference], [float(value)])
                else:
                    self.fmu.setInteger([var.valueReference], [int(value)])
            self.fmu.exitInitializationMode()
        except ActuatorError:
            raise
        except Exception as exc:
            raise ActuatorError(f"actuator {path.name}, joint {joint}: initialisation failed: {exc}") from None

    def _bind(self, variables: dict, md: object) -> None:
        """The preallocated ctypes buffers of the inputs and outputs, the FMU-state slots and the raw FMI calls."""
        vr_in = [variables[n].valueReference for n in COMMON_INPUTS]
        vr_out = [variables[n].valueReference for n in self.output_names]
        vr_int = [variables[n].valueReference for n in self.int_output_names]
        self._vr_in = (ctypes.c_uint * 3)(*vr_in)
        self._in = (ctypes.c_double * 3)()
        self._vr_out = (ctypes.c_uint * len(vr_out))(*vr_out)
        self._out = (ctypes.c_double * len(vr_out))()
        self._vr_int = (ctypes.c_uint * max(len(vr_int), 1))(*vr_int)
        self._int = (ctypes.c_int * max(len(vr_int), 1))()
        self._vr_mode = (ctypes.c_uint * 1)(variables["mode"].valueReference)
        self._mode_value = (ctypes.c_int * 1)(0)
        self._mode = 0
        #: the FMU can roll back a step (needed by the look-ahead coupling of cosim.coupling)
        self.can_rollback = bool(md.coSimulation.canGetAndSetFMUstate)  # type: ignore[attr-defined]
        self._state = ctypes.c_void_p()
        self._probe_state = ctypes.c_void_p()  # a second slot, for the interface damper's probe
        # Raw FMI calls (the shared library's functions, typed by fmpy): fmpy's wrappers raise on a bad
        # status, these return it, so a failed step becomes a status of the walk.
        dll = self.fmu.dll
        self._set_real = dll.fmi2SetReal
        self._get_real = dll.fmi2GetReal
        self._do_step = dll.fmi2DoStep
        self._set_integer = dll.fmi2SetInteger
        self._get_integer = dll.fmi2GetInteger
        self._get_state = dll.fmi2GetFMUstate
        self._set_state = dll.fmi2SetFMUstate
        self._free_state = dll.fmi2FreeFMUstate
        self._c = self.fmu.component

    def _log(self, env: object, instance: bytes, status: int, category: bytes, message: bytes) -> None:
        if len(self.messages) < 100:
            self.messages.append(
                (_STATUS[status] if 0 <= status < 6 else str(status), message.decode(errors="replace"))
            )

    def set_inputs(self, torque_ref: float, omega: float, theta: float, mode: int) -> None:
        self._in[0], self._in[1], self._in[2] = torque_ref, omega, theta
        self._set_real(self._c, self._vr_in, 3, self._in)
        if mode != self._mode:
            self._mode_value[0] = mode
            self._set_integer(self._c, self._vr_mode, 1, self._mode_value)
            self._mode = mode

    def step(self, t: float, h: float, delta_theta: float) -> None:
        status = self._do_step(self._c, t, h, 1)
        if status > 1:  # Discard, Error, Fatal
            last = self.messages[-1][1] if self.messages else ""
            raise ActuatorError(
                f"actuator {self.path.name}, joint {self.joint}: doStep({t:.6f}, {h:.3e}) returned "
                f"{_STATUS[status]} {last}".rstrip()
            )
        self._get_outputs()

    def save_state(self, slot: int = 0) -> None:
        """Keep the FMU state (fmi2GetFMUstate into one reused buffer per slot: 0 for the step's rollback, 1 for
        the interface damper's probe)."""
        if self._get_state(self._c, ctypes.byref(self._probe_state if slot else self._state)) > 1:
            raise ActuatorError(f"actuator {self.path.name}, joint {self.joint}: fmi2GetFMUstate failed")

    def restore_state(self, slot: int = 0, read_outputs: bool = True) -> None:
        """Go back to the state kept by :meth:`save_state` in ``slot``; ``read_outputs=False`` skips reading the
        outputs back (the caller steps the FMU next)."""
        if self._set_state(self._c, self._probe_state if slot else self._state) > 1:
            raise ActuatorError(f"actuator {self.path.name}, joint {self.joint}: fmi2SetFMUstate failed")
        if read_outputs:
            self._get_outputs()

    def _get_outputs(self) -> None:
        self._get_real(self._c, self._vr_out, len(self.output_names), self._out)

    def use_step_mean(self, on: bool) -> None:
        """Whether :meth:`torque` is the torque's mean over the last step (STEP_MEAN_TORQUE, which the FMU must
        have) or its value at the step's end (``torque``, the default)."""
        if on and not self.has_step_mean:
            raise ActuatorError(f"actuator {self.path.name}: no output {STEP_MEAN_TORQUE!r} (mean torque over a step)")
        self._torque_at = self.output_names.index(STEP_MEAN_TORQUE) if on else 0

    def torque(self) -> float:
        """The torque that acts on the joint over the last step (:meth:`use_step_mean`)."""
        return self._out[self._torque_at]

    def outputs(self) -> np.ndarray:
        return np.frombuffer(self._out, dtype=np.float64).copy()  # type: ignore[call-overload]  # a ctypes buffer

    def integer_outputs(self) -> np.ndarray:
        if not self.int_output_names:
            return np.zeros(0, dtype=int)
        self._get_integer(self._c, self._vr_int, len(self.int_output_names), self._int)
        return np.array(self._int[: len(self.int_output_names)], dtype=int)

    def close(self) -> None:
        try:
            for state in (self._state, self._probe_state):
                if state:
                    self._free_state(self._c, ctypes.byref(state))
            self.fmu.terminate()
            self.fmu.freeInstance()
        except Exception:  # already freed or failed: nothing left to release
            pass


def default_mode_inputs(model_identifier: str | None) -> dict[str, int]:
    """The FMU ``mode`` input of each working mode (see :class:`ActuatorSpec`)."""
    held = 0 if model_identifier == "IEHA" else 1
    return {"normal": 0, "storage": 1, "held": held}


def make_actuators(spec: ActuatorSpec, start_time: float = 0.0) -> tuple[list, list[dict[str, int]], str]:
    """One actuator per physical joint, the mode-input map of each, and a description.

    Raises:
        ActuatorError: a missing or broken FMU, an unknown parameter or joint kind, a failed initialisation.
    """
    choice = spec.joints or {}
    extra = spec.parameters or {}
    for kind in (*choice, *extra):
        if kind not in _STANCE_ROLE:
            raise ActuatorError(f"actuator: joint kind must be ankle, knee or hip, got {kind!r}")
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
                modes.append(default_mode_inputs(None) | (spec.mode_inputs or {}))
                names[kind] = "ideal"
                continue
            _, md = _Unpacked.get(path)
            ident = md.coSimulation.modelIdentifier if md.coSimulation is not None else ""
            presets = load_presets(ident) if spec.use_presets else {}
            params = {**presets.get(kind, {}), **extra.get(kind, {})}
            acts.append(FMUActuator(path, joint, params, start_time))
            modes.append(default_mode_inputs(ident) | (spec.mode_inputs or {}))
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
    "IdealActuator",
    "NamedActuator",
    "make_actuators",
    "role_maps",
    "role_of",
    "working_modes",
]
