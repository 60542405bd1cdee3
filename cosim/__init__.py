"""cosim: the Exudyn plant coupled to actuator FMUs through fmpy, and the energy accounting (uses multibody).

* :mod:`cosim.reference` — :class:`ReferenceGait`, the tracked gait as plain arrays;
* :mod:`cosim.actuators` — one actuator per physical joint (FMU via fmpy, or ideal), role mapping, the actuator
  registry (names resolve to files, any other value is an FMU path);
* :mod:`cosim.fmu_check` — the conformance check of an FMU against the common interface (``hydroid fmus check``);
* :mod:`cosim.settings` — :class:`CoSimSettings`, :class:`Gains`;
* :mod:`cosim.master` — :func:`run_cosim`, which assembles the controller (:mod:`cosim.controller`) and the FMU
  coupling (:mod:`cosim.coupling` and its parts) into a walk;
* :mod:`cosim.outcome` — :class:`CoSimResult`, :class:`WalkStatus`, :class:`ViolatedCondition`;
* :mod:`cosim.zmp_guard` — the stance-ankle limit that keeps the controller's ZMP inside the foot (4.18);
* :mod:`cosim.energy` — energy balances per physical joint × working mode and for the whole robot;
* :mod:`cosim.diagnosis` — why a walk stopped: its largest actuator torque error, the same walk with ideal actuators;
* :mod:`cosim.output` — CSV/Parquet/PNG files, the FMU log and the JSON summary;
* :mod:`cosim.animation` — the walk as a moving stick figure (GIF or MP4).
"""

from .actuators import ActuatorSpec
from .master import CoSimResult, CoSimSettings, Gains, run_cosim
from .outcome import ViolatedCondition, WalkStatus
from .reference import ReferenceGait

__all__ = [
    "ActuatorSpec",
    "CoSimResult",
    "CoSimSettings",
    "Gains",
    "ReferenceGait",
    "ViolatedCondition",
    "WalkStatus",
    "run_cosim",
]
