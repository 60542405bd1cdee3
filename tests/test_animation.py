"""``hydroid cosim --animate walk.gif`` (cosim.animation): the stick figure stands on the walk's own coordinates (the
stance foot flat on the ground in single support), one frame per 1/25 s of the walk, the locked knee and each joint's
working mode drawn."""

from __future__ import annotations

from pathlib import Path

import matplotlib
import numpy as np
import pytest

from cosim import ActuatorSpec, CoSimSettings, run_cosim
from cosim.actuators import PHYSICAL_JOINTS
from cosim.animation import FPS, MODE_COLOURS, _draw_frame, animate, figure_points, frames
from multibody.errors import InputError
from studies.cli import main
from tests.cosim_helpers import _optimum, _reference, needs_fmus

matplotlib.use("Agg")


@pytest.fixture(scope="module")
def knee_locked_walk():
    """Gait 2, case C1 (stance knee locked) at 0.5 m/s, walked 1 step with electric knees."""
    reference = _reference(_optimum(2, "C1", "torque"))
    return run_cosim(reference, CoSimSettings(n_steps=1, actuator=ActuatorSpec("ideal", joints={"knee": "electric"})))


@needs_fmus
def test_the_stance_foot_stands_flat_on_the_ground_in_every_frame(knee_locked_walk) -> None:
    rows = frames(knee_locked_walk.timeseries)
    duration = float(knee_locked_walk.timeseries["t"].iloc[-1])
    assert abs(len(rows) - (int(duration * FPS) + 1)) <= 1  # one frame per 1/FPS s of the walk
    points = figure_points(rows)
    single = (rows["support"] == "single").to_numpy()
    for name in ("heel1", "toe1"):
        assert np.max(np.abs(points[name][single, 1])) < 1e-9  # the stance foot lies on the ground (y = 0)
    assert np.all(np.diff(points["heel1"][single, 0]) >= -1e-9)  # and never slides back


@needs_fmus
def test_the_locked_knee_is_drawn_in_its_working_mode(knee_locked_walk, tmp_path: Path) -> None:
    import matplotlib.pyplot as plt

    rows = frames(knee_locked_walk.timeseries)
    row = rows[rows["support"] == "single"].iloc[len(rows) // 3]
    stance = row["stance_leg_phys"]
    mode = row[f"{stance}_knee.working_mode"]
    assert mode == "held"  # C1 locks the stance knee without storage
    fig, ax = plt.subplots()
    legs = {1: stance, 2: "right" if stance == "left" else "left"}
    modes = {j: row[f"{j}.working_mode"] for j in PHYSICAL_JOINTS}
    artists = _draw_frame(ax, {n: p[0] for n, p in figure_points(row.to_frame().T).items()}, legs, modes)
    squares = [a for a in artists if a.get_marker() == "s"]
    assert len(squares) == 1 and matplotlib.colors.same_color(squares[0].get_color(), MODE_COLOURS["held"])
    plt.close(fig)
    path = animate(knee_locked_walk.timeseries, tmp_path / "walk.gif", "C1")
    from PIL import Image

    with Image.open(path) as gif:
        assert gif.n_frames == len(rows)


def test_an_animation_file_must_be_a_gif_or_an_mp4(tmp_path: Path) -> None:
    from cosim.animation import check_target

    with pytest.raises(InputError, match=r"must end in \.gif or \.mp4"):
        check_target(tmp_path / "walk.avi")
    out = tmp_path / "out"
    assert (
        main(["cosim", "--result", str(tmp_path), "--actuator", "ideal", "--out", str(out), "--animate", "w.avi"]) == 2
    )
    assert not out.exists()
