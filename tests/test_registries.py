"""The registries (issue #30): a criterion or a gait is added in one place, and everything else reads it.

A toy integral criterion, (1/d) ∫ Σ Γ⁴ dt, is registered for the length of a test: the optimiser minimises it,
the result reports it (equal to its definition re-integrated from the stored trajectory), and the command line
offers it. Nothing outside :mod:`studies.gait.criteria` is edited for that.
"""

from __future__ import annotations

import numpy as np
import pytest

from studies.gait.cases import CaseOptions
from studies.gait.criteria import CRITERIA, Criterion, criterion, objective_names, register, unregister
from studies.gait.gaits import GAITS, gait_type, make_problem
from studies.gait.optimize import OptimizerSettings, optimize_gait

QUARTIC = "torque_quartic"


@pytest.fixture
def quartic():
    registered = register(
        Criterion(
            QUARTIC,
            "C_Γ⁴",
            "N⁴·m³·s",
            "(toy)",
            "(1/d) ∫ Σ Γ⁴ dt, a toy criterion of this test",
            "integral",
            True,
            integrand=lambda torque, power, xp: xp.sum(torque**4, axis=1),
            scale=1.0e5,
        )
    )
    yield registered
    unregister(QUARTIC)


def test_a_registered_criterion_is_optimised_and_reported(quartic: Criterion, biped) -> None:
    from studies.cli import _build_parser

    assert QUARTIC in objective_names() and QUARTIC in CRITERIA
    settings = OptimizerSettings(starts=1, hops=0, n_grid=21)
    toy = optimize_gait(2, 0.5, CaseOptions(), QUARTIC, settings)
    basic = optimize_gait(2, 0.5, CaseOptions(), "torque", settings)
    assert toy.ok and basic.ok, (toy.message, basic.message)
    # the reported value is its definition, re-integrated from the stored trajectory
    tr = toy.trajectory
    torque = tr[[f"torque_{i}" for i in range(1, 7)]].to_numpy()
    t = tr["t"].to_numpy()
    again = float(np.sum(np.diff(t) * 0.5 * (np.sum(torque[1:] ** 4, axis=1) + np.sum(torque[:-1] ** 4, axis=1))))
    assert toy.criteria[QUARTIC] == pytest.approx(again / toy.step_length, rel=1e-12)
    # every result carries every registered criterion, and each optimum is the cheaper of the two in its own one
    assert QUARTIC in basic.criteria
    assert toy.criteria[QUARTIC] <= basic.criteria[QUARTIC] * (1 + 1e-6)
    assert basic.criteria["torque"] <= toy.criteria["torque"] * (1 + 1e-6)
    args = _build_parser().parse_args(
        ["optimize", "--gait", "2", "--speed", "0.5", "--out", "x", "--objective", QUARTIC]
    )
    assert args.objective == QUARTIC


def test_the_criteria_registry_refuses_duplicates_and_unknown_names() -> None:
    with pytest.raises(ValueError, match="already registered"):
        register(CRITERIA["torque"])
    with pytest.raises(ValueError, match="built-in"):
        unregister("torque")
    with pytest.raises(ValueError, match="unknown criterion 'nope'; the criteria are torque, energy"):
        criterion("nope")
    with pytest.raises(ValueError, match="needs its integrand"):
        Criterion("bad", "B", "-", "", "", "integral", True)
    assert objective_names() == ("torque", "energy", "hydraulic", "storage")


def test_every_registered_gait_builds_its_problems(biped) -> None:
    for number, gait in GAITS.items():
        assert gait_type(number) is gait and gait.number == number
        for code in ("A", "C1"):
            problem = make_problem(number, 0.6, CaseOptions(code), "torque", biped)
            assert problem.gait == number and problem.layout.size > 0
            assert problem.report_problem().layout.names  # the problem a result is reported with
        assert ("B3" in gait.cases) == gait.spring_modes == ("D" not in gait.cases)
    with pytest.raises(ValueError, match="gait must be one of 1, 2, 3, got 4"):
        gait_type(4)
