"""The model summary printed by the main job until the study runner exists."""

from __future__ import annotations

import numpy as np

from multibody import HYDROID, JOINT_NAMES, Biped, BipedParameters

#: The documented pose of the summary: both feet flat a step d apart (annex B.1), the hip
#: midway above them, torso upright, robot at rest. x_h, y_h are from the stance ankle.
SUMMARY_POSE = {"x_h": 0.15, "y_h": 0.74, "q5": 0.0, "d": 0.30}


def model_summary(params: BipedParameters = HYDROID) -> str:
    """Total mass and one single-support inverse-dynamics evaluation at :data:`SUMMARY_POSE`, at rest."""
    biped = Biped(params)
    pose = SUMMARY_POSE
    q = biped.flat_feet_configuration(pose["x_h"], pose["y_h"], pose["q5"], pose["d"])
    zero = np.zeros_like(q)
    result = biped.single_support(q, zero, zero)
    lines = [
        "HYDROID biped model (multibody.HYDROID)",
        f"  {biped.summary()}",
        f"  weight {params.weight:.2f} N",
        "",
        "Inverse dynamics in single support, robot at rest (dq = ddq = 0):",
        "  pose: both feet flat, step d = {d} m, hip at x_h = {x_h} m, y_h = {y_h} m above the stance ankle, "
        "q5 = {q5} rad".format(**SUMMARY_POSE),
        "  q_ss = [q_p2, q1, q2, q3, q4, q5] = [" + ", ".join(f"{v:.4f}" for v in q[0]) + "] rad",
    ]
    torques = zip(JOINT_NAMES, result.torque[0], strict=True)
    lines += [f"  Γ{i + 1} {name:<13s} {t:9.3f} N·m" for i, (name, t) in enumerate(torques)]
    lines += [
        f"  R1 = ({result.grf[0, 0]:.3f}, {result.grf[0, 1]:.3f}) N   (3.11)",
        f"  ZMP = {result.zmp[0]:.4f} m from the stance ankle   (3.14)",
    ]
    return "\n".join(lines)
