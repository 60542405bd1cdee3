"""A validated study: :class:`StudySpec` and its parts (:class:`CaseSpec`, :class:`CosimSpec`, :class:`KSweepSpec`).

Built by :func:`studies.study.spec.parse_study`; plain frozen dataclasses, light to import (the optimiser and the
co-simulation are imported only where a case's options or a walk's actuators are built).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

#: ``[cosim] parameters``: per joint kind, FMU parameter names and values (sorted, hashable).
FmuParameters = tuple[tuple[str, tuple[tuple[str, float], ...]], ...]
#: ``[cosim.joints.<kind>] storage_mode, held_mode``: per joint kind, working mode → FMU ``mode`` input (sorted).
JointModes = tuple[tuple[str, tuple[tuple[str, int], ...]], ...]
#: The case codes that lock the stance knee (they have a lock angle β).
KNEE_LOCKED_CASES: tuple[str, ...] = ("C1", "C2", "D")


@dataclass(frozen=True)
class CaseSpec:
    """One case of a study: the optimiser's options, and where a derived value comes from.

    Attributes:
        label: the table name under ``[cases]`` (unique in the study).
        case: the thesis case code (A, B1, B2, B3, C1, C2, D; those of the case's gait).
        joint, stiffness, k_max: spring options (``stiffness`` None: K optimised).
        knee_angle: fixed lock angle β in radians (the file gives degrees), or None.
        knee_angle_from: label of the case whose optima's mean β fixes this case's β.
        start_from: label of a case whose best optimum at each speed is one more start of this case there (a
            nested case: a spring case from the case without it, K = 0, where that optimum is feasible as it is).
        objective: the case's objective (the study's unless overridden).
        mode: spring activation mode (gaits with spring modes only), or None.
        description: free text for the report.
        gait: the case's gait (the study's unless overridden: a comparison of gaits).
    """

    label: str
    case: str
    joint: str | None = None
    stiffness: float | None = None
    k_max: float | None = None
    knee_angle: float | None = None
    knee_angle_from: str | None = None
    start_from: str | None = None
    objective: str = "torque"
    mode: int | None = None
    description: str = ""
    gait: int = 2

    @property
    def knee_locked(self) -> bool:
        """The case locks the stance knee (C1, C2, D): it has a β."""
        return self.case in KNEE_LOCKED_CASES

    def options(self, knee_angle: float | None = None) -> Any:
        """The :class:`studies.gait.cases.CaseOptions`, with a derived β when given."""
        from studies.gait.cases import DEFAULT_K_MAX, CaseOptions

        return CaseOptions(
            case=self.case,
            joint=self.joint,
            stiffness=self.stiffness,
            k_max=self.k_max if self.k_max is not None else DEFAULT_K_MAX,
            knee_angle=knee_angle if knee_angle is not None else self.knee_angle,
            mode=self.mode,
        )

    @property
    def stores_energy(self) -> bool:
        """Chapter 7: a locked stance knee stores energy in its IEHA when the case optimises C_s."""
        return self.knee_locked and self.objective == "storage"


@dataclass(frozen=True)
class CosimSpec:
    """The optional co-simulation of each (case, speed)'s best optimum.

    Attributes:
        actuator: a named actuator (:data:`cosim.actuators.ACTUATORS`) or the absolute path of an FMU with the common
            interface, one instance per physical joint.
        steps: walking steps from the optimised periodic state.
        h: the communication step (s).
        joints: per joint kind (``ankle``, ``knee``, ``hip``), another actuator (a name or an FMU path).
        parameters: per joint kind, FMU parameter values set after the presets (``cosim.ActuatorSpec``), e.g.
            ``{ knee = { tau_direction = 0.1 } }``.
        modes: per joint kind, the FMU ``mode`` input of the storage and held working modes over the model's
            defaults (``cosim.ActuatorSpec.joint_modes``).
        sizing: ``"gait"``: the IEHAs sized from each walked optimum (``CoSimSettings.sizing``); ``"table"``: Table 3.2.
        also_every_joint: walk each optimum a second time with :attr:`actuator` at all six joints (the ``joints``
            choices dropped), so that a study whose walks keep some joints on another actuator still shows what
            its actuator does everywhere (:mod:`studies.study.every_joint`).
        rocking_landing: every walk holds a swing foot that lands on its toe or heel and lets it rock flat
            (``CoSimSettings.rocking_landing``); off by default, as in the co-simulation.
    """

    actuator: str
    steps: int
    h: float = 1e-3
    joints: tuple[tuple[str, str], ...] = ()
    parameters: FmuParameters = ()
    modes: JointModes = ()
    sizing: str = "table"
    also_every_joint: bool = False
    rocking_landing: bool = False

    @property
    def label(self) -> str:
        """``ieha`` or e.g. ``ieha, ankle: electric, knee tau_direction = 0.1``; an FMU path by its file name."""
        params = [f"{kind} {name} = {value:g}" for kind, values in self.parameters for name, value in values]
        modes = [f"{kind} {mode} mode {code}" for kind, values in self.modes for mode, code in values]
        joints = [f"{kind}: {shown_actuator(name)}" for kind, name in self.joints]
        sized = ["sized from the gait"] if self.sizing == "gait" else []
        return ", ".join([shown_actuator(self.actuator), *joints, *params, *modes, *sized])

    def actuator_spec(self):  # -> cosim.ActuatorSpec (imported here: the spec module stays light)
        """The walk's :class:`cosim.ActuatorSpec`: the actuator, its per-joint choices, FMU parameters and modes."""
        from cosim import ActuatorSpec

        return ActuatorSpec(
            self.actuator,
            joints=dict(self.joints) or None,
            parameters={kind: dict(values) for kind, values in self.parameters} or None,
            joint_modes={kind: dict(values) for kind, values in self.modes} or None,
        )

    def every_joint_spec(self):  # -> cosim.ActuatorSpec
        """The second walk's :class:`cosim.ActuatorSpec` (:attr:`also_every_joint`,
        :func:`studies.study.every_joint.every_joint_actuator`)."""
        from .every_joint import every_joint_actuator

        return every_joint_actuator(
            self.actuator,
            dict(self.joints),
            {kind: dict(values) for kind, values in self.parameters},
            {kind: dict(values) for kind, values in self.modes},
        )


def shown_actuator(actuator: str) -> str:
    """An actuator as a report shows it: a name as it is, an FMU path by its file name."""
    return Path(actuator).name if actuator.endswith(".fmu") else actuator


@dataclass(frozen=True)
class KSweepSpec:
    """The preliminary study of §5.5 (gaits with spring modes): the basic optimum re-evaluated with springs, K swept,
    not re-optimised."""

    case: str
    speeds: tuple[float, ...]
    joints: tuple[str, ...]
    modes: tuple[int, ...]
    stiffnesses: tuple[float, ...]


@dataclass(frozen=True)
class StudySpec:
    """A validated study file (its keys are documented in :mod:`studies.study.spec`).

    Attributes:
        path: the study file (the report names it; the manifest keeps its text).
        name: names the results store (``units/<name>``) and the report.
        gait, objective: the study's, for the cases that do not set their own.
        reference: the label of the case savings are computed against, at the same speed.
        saving_criterion: the criterion of the savings (``"objective"``: each case's own).
        starts, seed: each (case, speed)'s search: its starts and the seed of its design and hops.
        warm_start, warm_start_down: one more start at each speed from the previous / the next speed's best optimum.
        speeds: the speed grid (m/s), ascending.
        cases: the cases by label, in file order.
        optimizer: OptimizerSettings fields set by ``[optimizer]`` (the others keep the optimiser's defaults).
        cosim, k_sweep: ``[cosim]`` and ``[k_sweep]``, None when absent.
        stick_speed: the speed of the gait figures (None: the middle speed with an optimum).
        title: the report's heading after the study's name.
        reduced_speeds, reduced_steps, reduced_n_grid, reduced_grid_refinements: ``[reduced]`` (:meth:`reduced`);
            ``reduced_speeds`` None: no reduced variant.
        variant: ``"full"``, or ``"reduced"`` for the variant :meth:`reduced` returns.
        nesting_closure: re-seed every case from the other cases' optima until the nesting holds (on by default: a
            case dearer than a case it contains has a local optimum).
        text: the file's text as it was read: the manifest keeps it, so that a file edited while its study runs
            does not claim to be what ran ("": a spec made in code, whose manifest reads the file).
    """

    path: Path
    name: str
    gait: int
    objective: str
    reference: str
    saving_criterion: str
    starts: int
    seed: int
    warm_start: bool
    speeds: tuple[float, ...]
    cases: dict[str, CaseSpec]
    optimizer: dict[str, Any] = field(default_factory=dict)
    cosim: CosimSpec | None = None
    k_sweep: KSweepSpec | None = None
    stick_speed: float | None = None
    title: str = ""
    reduced_speeds: tuple[float, ...] | None = None
    reduced_steps: int = 2
    reduced_n_grid: int | None = None
    reduced_grid_refinements: int | None = None
    variant: str = "full"
    warm_start_down: bool = False
    nesting_closure: bool = True
    text: str = field(default="", repr=False, compare=False)

    def reduced(self) -> StudySpec:
        """The study's reduced variant (``[reduced]``): its speeds, one start, no hops and no warm start, fewer
        walking steps, optionally a coarser grid; named ``<name>-reduced`` so that its results never mix
        with the full study's. The nesting closure stays (one local solve per re-seed)."""
        if self.reduced_speeds is None:
            raise ValueError(f"{self.path}: no [reduced] table: the study has no reduced variant")
        speeds = self.reduced_speeds
        cosim = dataclasses.replace(self.cosim, steps=self.reduced_steps) if self.cosim is not None else None
        sweep = self.k_sweep
        if sweep is not None:
            kept = tuple(v for v in sweep.speeds if any(math.isclose(v, s) for s in speeds)) or speeds[:1]
            sweep = dataclasses.replace(sweep, speeds=kept)
        stick = self.stick_speed if self.stick_speed in speeds else None
        return dataclasses.replace(
            self,
            name=f"{self.name}-reduced",
            speeds=speeds,
            starts=1,
            warm_start=False,
            warm_start_down=False,
            optimizer={
                **self.optimizer,
                "hops": 0,
                **({"n_grid": self.reduced_n_grid} if self.reduced_n_grid else {}),
                **(
                    {"grid_refinements": self.reduced_grid_refinements}
                    if self.reduced_grid_refinements is not None
                    else {}
                ),
            },
            cosim=cosim,
            k_sweep=sweep,
            stick_speed=stick,
            reduced_speeds=None,
            variant="reduced",
        )

    def order(self) -> list[str]:
        """Case labels in an order where every case comes after the cases it derives from."""
        return resolution_order(self.cases)


def resolution_order(cases: dict[str, CaseSpec]) -> list[str]:
    """The labels of ``cases``, each after the cases it takes its β or a start from (``knee_angle_from``,
    ``start_from``); a ValueError naming the cycle when they derive from each other."""
    order: list[str] = []
    state: dict[str, int] = {}

    def visit(label: str, chain: list[str]) -> None:
        if state.get(label) == 2:
            return
        if state.get(label) == 1:
            raise ValueError("cases derive from each other in a cycle: " + " → ".join([*chain, label]))
        state[label] = 1
        for source in (cases[label].knee_angle_from, cases[label].start_from):
            if source is not None:
                visit(source, [*chain, label])
        state[label] = 2
        order.append(label)

    for label in cases:
        visit(label, [])
    return order
