"""Headless stills, the ``safecl render`` command, and bad input failing early and clearly."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest

import safecl.cli
from safecl.envs import make_env, render_gallery, render_task, save_png

W, H = 96, 72


def test_render_task_gives_a_real_image_that_shows_the_fault():
    nominal = render_task("halfcheetah", "nominal", width=W, height=H)
    assert nominal.shape == (H, W, 3) and nominal.dtype == np.uint8
    assert nominal.std() > 20
    back = render_task("halfcheetah", "back", width=W, height=H)
    assert np.abs(nominal.astype(int) - back.astype(int)).mean() > 1
    ant = render_task("ant", "front", fault_model="clean", width=W, height=H)
    assert ant.std() > 20


def test_save_png(tmp_path):
    image = np.zeros((H, W, 3), dtype=np.uint8)
    image[:, : W // 2] = 200
    path = save_png(image, tmp_path / "sub" / "still.png")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(ValueError, match="uint8"):
        save_png(image.astype(float), tmp_path / "x.png")
    with pytest.raises(ValueError, match=".png"):
        save_png(image, tmp_path / "x.jpg")


def test_gallery_is_a_two_by_three_figure():
    fig = render_gallery(width=48, height=36)
    titles = [ax.get_title() for ax in fig.axes]
    assert len(fig.axes) == 6
    assert titles[0] == "HalfCheetah: nominal" and titles[-1] == "Ant: front"


def test_cli_render_writes_a_png(tmp_path, capsys):
    out = tmp_path / "ant_back.png"
    code = safecl.cli.main(
        ["render", "--robot", "ant", "--task", "back", "--out", str(out)]
        + ["--width", "64", "--height", "48"]
    )
    assert code == 0 and out.read_bytes()[:4] == b"\x89PNG"
    assert "ant_back.png" in capsys.readouterr().out


@pytest.mark.parametrize(
    "args, message",
    [
        (["--robot", "hopper"], "valid robots: halfcheetah, ant"),
        (["--robot", "ant", "--task", "left"], "valid tasks: nominal, back, front"),
        (["--robot", "ant", "--fault-model", "exact"], "valid fault models: paper, clean"),
    ],
)
def test_cli_render_bad_input_exits_2(tmp_path, capsys, args, message):
    with pytest.raises(SystemExit) as exc:
        safecl.cli.main(["render", *args, "--out", str(tmp_path / "x.png")])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith("safecl render: error:") and message in err
    assert not (tmp_path / "x.png").exists()


@pytest.fixture
def no_mujoco(monkeypatch):
    """Fail loudly if anything tries to build an environment."""

    def boom(*args, **kwargs):
        raise AssertionError("MuJoCo was touched before the input was validated")

    monkeypatch.setattr(gymnasium, "make", boom)


@pytest.mark.parametrize(
    "call, message",
    [
        (lambda: make_env("walker"), "unknown robot 'walker'; valid robots: halfcheetah, ant"),
        (lambda: make_env("ant", "left"), "unknown task 'left' for ant; valid tasks: nominal"),
        (lambda: make_env("ant", fault_model="real"), "valid fault models: paper, clean"),
        (lambda: make_env("halfcheetah", "back", fault_model="x"), "valid fault models: paper"),
        (lambda: render_task("ant", "middle"), "valid tasks: nominal, back, front"),
        (lambda: render_task("ant", "back", width=0), "width"),
        (lambda: render_gallery(fault_model="nope"), "valid fault models: paper, clean"),
    ],
)
def test_bad_input_raises_before_mujoco(no_mujoco, call, message):
    with pytest.raises(ValueError) as exc:
        call()
    assert message in str(exc.value)


def test_gymnasium_make_with_a_bad_task_names_the_choices():
    with pytest.raises(ValueError, match="valid tasks: nominal, back, front"):
        gymnasium.make("safecl/HalfCheetahVelocity-v0", task="left")


def test_overview_tables_and_figure():
    from safecl.envs import lost_leg_contacts, plot_velocity_rollouts, task_table

    table = task_table("clean")
    assert len(table) == 6
    assert table.loc[("ant", "back"), "obs / act"] == "27 / 8"
    assert table.loc[("halfcheetah", "front"), "speed limit"].endswith("(forward x)")
    assert table.loc[("halfcheetah", "nominal"), "model edits"] == "none"
    assert "bodies of these geoms and their descendants" in table.loc[("ant", "front"), "model edits"]
    contacts = lost_leg_contacts(steps=100, seed=0)
    assert (contacts["clean contacts"] == 0).all()
    assert (contacts.loc["ant", "paper contacts"] > 0).all()  # the Ant quirk
    assert (contacts.loc["halfcheetah", "paper contacts"] == 0).all()
    fig = plot_velocity_rollouts(steps=20, seed=0)
    assert len(fig.axes) == 2
    with pytest.raises(ValueError, match="valid fault models"):
        task_table("nope")
