"""The HYDROID parameter set: values of Table 3.1/3.2, validation, derived robots."""

from __future__ import annotations

import dataclasses
import math

import pytest

from multibody import HYDROID, BipedParameters, JointLimits


def test_table_values_and_total_mass() -> None:
    assert HYDROID.total_mass == pytest.approx(45.052, abs=1e-12)  # model.md §2
    assert HYDROID.l_p == pytest.approx(0.0900, abs=1e-12)  # assumption l_p = L_p/2 − S_px
    assert HYDROID.toe_length == pytest.approx(0.1170, abs=1e-12)
    assert HYDROID.l3 == HYDROID.l2 and HYDROID.l4 == HYDROID.l1
    assert HYDROID.limits.torque_max == (157.0, 108.0, 150.0, 150.0, 108.0, 157.0)
    assert HYDROID.limits.dtheta_max[1] == pytest.approx(math.radians(401))
    assert HYDROID.limits.theta_max[0] == pytest.approx(math.radians(30))
    assert HYDROID.mu == 0.9 and HYDROID.g == 9.81


def test_frozen_and_replace() -> None:
    with pytest.raises(dataclasses.FrozenInstanceError):
        HYDROID.m5 = 1.0  # type: ignore[misc]
    heavier = dataclasses.replace(HYDROID, m5=35.0)
    assert heavier.total_mass == pytest.approx(45.052 - 29.27 + 35.0)
    assert HYDROID.m5 == 29.27


@pytest.mark.parametrize("field", ["m_p", "m1", "m2", "m5", "l1", "l2", "L_p", "h_p", "I1", "I5", "s5", "g", "mu"])
def test_non_positive_values_name_the_field(field: str) -> None:
    with pytest.raises(ValueError, match=rf"BipedParameters\.{field}\b"):
        dataclasses.replace(HYDROID, **{field: -1.0})
    with pytest.raises(ValueError, match=rf"BipedParameters\.{field}\b"):
        dataclasses.replace(HYDROID, **{field: 0.0})


def test_inconsistent_geometry_is_refused() -> None:
    with pytest.raises(ValueError, match="l_p"):
        dataclasses.replace(HYDROID, l_p=0.3)
    with pytest.raises(ValueError, match="s1"):
        dataclasses.replace(HYDROID, s1=0.5)
    with pytest.raises(ValueError, match="finite"):
        dataclasses.replace(HYDROID, m1=float("nan"))


def test_joint_limits_validation() -> None:
    with pytest.raises(ValueError, match="theta_min"):
        JointLimits(theta_min=(0.0,) * 6, theta_max=(0.0,) * 6)
    with pytest.raises(ValueError, match="torque_max"):
        JointLimits(torque_max=(1.0,) * 5)
    with pytest.raises(ValueError, match="dtheta_max"):
        JointLimits(dtheta_max=(-1.0,) * 6)
    with pytest.raises(ValueError, match="limits"):
        BipedParameters(limits="none")  # type: ignore[arg-type]
