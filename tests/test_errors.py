"""Bad input gets a ValueError that names the argument and what was expected."""

from __future__ import annotations

import numpy as np
import pytest

from multibody import HYDROID, Biped


@pytest.mark.parametrize(
    "call,match",
    [
        (
            lambda b: b.single_support(np.zeros((3, 5)), np.zeros((3, 6)), np.zeros((3, 6))),
            r"q: expected shape \(n, 6\)",
        ),
        (lambda b: b.single_support(np.zeros((3, 6)), np.zeros((2, 6)), np.zeros((3, 6))), "sample counts differ"),
        (lambda b: b.single_support(np.zeros(6), np.full(6, np.nan), np.zeros(6)), "dq: non-finite value in sample 0"),
        (lambda b: b.single_support(np.zeros((1, 2, 6)), np.zeros(6), np.zeros(6)), "q: expected shape"),
        (lambda b: b.single_support(["a"] * 6, np.zeros(6), np.zeros(6)), "q: expected numbers"),
        (lambda b: b.single_support(np.zeros(6), np.zeros(6), np.zeros(6), springs=5), "springs must be"),
        (lambda b: b.mass_matrix(np.zeros((4, 6))), r"q: expected shape \(n, 9\)"),
        (lambda b: b.mass_matrix(np.zeros(9), support="triple"), "support must be one of"),
        (lambda b: b.impact("bounce", np.zeros(9), np.zeros(9)), "kind must be one of 'flat', 'heel'"),
        (lambda b: b.impact("flat", np.zeros(9), np.zeros(8)), r"dq: expected shape \(n, 9\)"),
        (lambda b: b.double_support(np.zeros(7), np.zeros(7), np.zeros(7), R2x=np.inf), "R2x: non-finite"),
        (lambda b: b.forward_dynamics(np.zeros(6), np.zeros(6), np.zeros(5)), r"torque: expected shape \(n, 6\)"),
        (lambda b: b.foot_jacobian(np.zeros(9), 3), "foot must be 1 or 2"),
        (lambda b: b.knee_jacobian(0), "leg must be 1 or 2"),
        (lambda b: b.positions(np.zeros(9), points=("nose",)), "unknown point 'nose'"),
        (lambda b: b.to_general(np.zeros(6), support="general"), "support must be one of 'single', 'double'"),
        (lambda b: b.double_support(np.zeros((3, 7)), np.zeros((3, 7)), np.zeros((3, 7)), R2x=[1, 2]), "R2x: expected"),
        (lambda b: b.flat_feet_configuration(np.nan, 0.7, 0.0, 0.3), "x_h: non-finite"),
        (lambda b: b.flat_feet_configuration([0.1, 0.2], 0.7, 0.0, [0.3, 0.3, 0.3]), "inputs of different lengths"),
        (lambda b: b.heel_toe_configuration(0, 0, 0, 0, 0, "far"), "d: expected a number"),
    ],
)
def test_bad_input_is_named(biped: Biped, call, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        call(biped)


def test_biped_needs_parameters() -> None:
    with pytest.raises(ValueError, match="params must be a BipedParameters"):
        Biped({"m1": 2.0})  # type: ignore[arg-type]
    assert Biped(HYDROID).params is HYDROID


def test_single_sample_shapes(biped: Biped) -> None:
    q = biped.flat_feet_configuration(0.1, 0.7, 0.0, 0.3)[0]
    res = biped.single_support(q, np.zeros(6), np.zeros(6))
    assert res.torque.shape == (6,) and res.grf.shape == (2,) and res.zmp.shape == ()
    assert biped.mass_matrix(np.zeros(9)).shape == (9, 9)
    many = biped.single_support(np.tile(q, (4, 1)), np.zeros((4, 6)), np.zeros((4, 6)))
    assert many.torque.shape == (4, 6) and many.zmp.shape == (4,)
