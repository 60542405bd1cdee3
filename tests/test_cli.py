"""The main job on the embedded defaults: the model summary."""

from __future__ import annotations

import re

import pytest

from studies.cli import main


def test_main_job_prints_the_model_summary(capsys: pytest.CaptureFixture[str]) -> None:
    assert main([]) == 0
    out = capsys.readouterr().out
    assert "total mass 45.052 kg" in out
    r1y = float(re.search(r"R1 = \(([-\d.]+), ([-\d.]+)\) N", out).group(2))
    assert r1y == pytest.approx(45.052 * 9.81, abs=1e-3)  # at rest the ground carries the weight
    assert len(re.findall(r"Γ\d ", out)) == 6


def test_unknown_command_is_refused(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["fly"])
    assert exc.value.code == 2
    assert "invalid choice" in capsys.readouterr().err
