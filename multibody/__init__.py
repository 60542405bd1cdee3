"""multibody: the HYDROID biped model.

Parameters (:data:`HYDROID`), the analytic Lagrange model (:class:`Biped`) and
the Exudyn model (:mod:`multibody.exudyn_model`, :mod:`multibody.exudyn_simulation`,
imported on demand). Nothing here imports from ``cosim`` or ``studies``.
"""

from .biped import Biped
from .impacts import IMPACT_KINDS, ImpactResult
from .kinematics import (
    DOUBLE_SUPPORT_COORDINATES,
    GENERAL_COORDINATES,
    SINGLE_SUPPORT_COORDINATES,
    leg_exchange_matrix,
)
from .parameters import HYDROID, JOINT_NAMES, BipedParameters, JointLimits
from .springs import Springs
from .support_dynamics import DoubleSupportDynamics, SingleSupportDynamics

__all__ = [
    "DOUBLE_SUPPORT_COORDINATES",
    "GENERAL_COORDINATES",
    "HYDROID",
    "IMPACT_KINDS",
    "JOINT_NAMES",
    "SINGLE_SUPPORT_COORDINATES",
    "Biped",
    "BipedParameters",
    "DoubleSupportDynamics",
    "ImpactResult",
    "JointLimits",
    "SingleSupportDynamics",
    "Springs",
    "leg_exchange_matrix",
]
