"""The demo: one message going through, as a GIF; every environment can be drawn."""

import pytest
from PIL import Image

from act2comm.cli import main
from act2comm.envs import make_env
from act2comm.viz.trace import draw_state, plt


def test_the_demo_gif_shows_every_step(tmp_path, capsys, wheel_checkpoint):
    ckpt = wheel_checkpoint
    out = tmp_path / "demo.gif"
    assert main(["demo", "--ckpt-path", str(ckpt), "--output", str(out), "--fps", "8"]) == 0
    assert Image.open(out).n_frames == 36 + 1  # s_0 and one frame per step (n = 36)
    assert "decoded" in capsys.readouterr().out


@pytest.mark.parametrize(
    "name", ["lucky_wheel", "catch_ball", "erratic_robot", "gym:FrozenLake-v1"]
)
def test_every_environment_can_be_drawn(name):
    mdp = make_env(name)
    fig, ax = plt.subplots()
    for s in range(mdp.n_states):
        draw_state(ax, mdp, s)
    assert ax.patches  # something was drawn
    plt.close(fig)


def test_bad_demo_arguments(capsys):
    for args in (
        ["--output", "x.gif"],
        ["--ckpt-path", "x", "--output", "x.png"],
        ["--ckpt-path", "x", "--colour", "red"],
        ["--ckpt-path", "x", "--seed", "one"],
    ):
        with pytest.raises(SystemExit) as exit_:
            main(["demo", *args])
        assert exit_.value.code == 2
        err = capsys.readouterr().err
        assert err.startswith("error: ") and len(err.strip().splitlines()) == 1, (args, err)
