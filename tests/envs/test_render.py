"""Tests of wmm_gym.envs.render and the environments' render(): image shape and content, the four
solution figures, the world ZMP against the platform-frame transform, and lazy imports."""

from __future__ import annotations

import subprocess
import sys
import warnings

import numpy as np
import pytest

from wmm_gym.envs import render
from wmm_gym.envs.env import WMMEnv
from wmm_gym.envs.vector_env import WMMVectorEnv
from wmm_gym.model.kinematics import rot_z
from wmm_gym.rpa.evaluator import Evaluator


@pytest.fixture(scope="module")
def p4zmp():
    ev = Evaluator("p4-zmp")
    return ev.problem, ev.trajectory(ev.initial_guess())


def test_rgb_array_is_an_image_of_the_documented_shape_and_not_blank():
    env = WMMEnv("p2", render_mode="rgb_array", render_size=(320, 240))
    env.reset(seed=0)
    before = env.render()
    env.step(env.base.evaluator.initial_guess())
    after = env.render()
    for img in (before, after):
        assert img.shape == (240, 320, 3) and img.dtype == np.uint8
        assert img.astype(float).var() > 100.0  # not blank
    # drawing the candidate (path, postures) changes many pixels
    assert np.mean(np.any(before != after, axis=2)) > 0.02


def test_render_without_mode_warns_and_returns_none():
    env = WMMEnv("p1")
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="render_mode"):
        assert env.render() is None


def test_bad_render_mode_is_rejected():
    with pytest.raises(ValueError, match="render_mode"):
        WMMEnv("p1", render_mode="ascii")


def test_human_mode_draws_in_a_pyplot_figure():
    import matplotlib

    matplotlib.use("Agg")  # no display here: pyplot figures are off-screen
    import matplotlib.pyplot as plt

    env = WMMEnv("p1", render_mode="human")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # Agg is non-interactive
        env.reset(seed=0)
        env.step(env.base.evaluator.initial_guess())
    fig = env._figure
    assert fig is not None and plt.fignum_exists(fig.number)
    ax = fig.axes[0]
    assert ax.get_title().startswith("p1: T = ")
    env.close()
    assert not plt.fignum_exists(fig.number)


def test_vector_env_renders_one_image_per_copy():
    venv = WMMVectorEnv(2, "p1", render_mode="rgb_array", render_size=(200, 150))
    venv.reset(seed=0)
    venv.step(np.zeros(venv.action_space.shape))
    frames = venv.render()
    assert len(frames) == 2 and all(f.shape == (150, 200, 3) for f in frames)


def test_draw_scene_draws_every_obstacle_and_the_instants(p4zmp):
    from matplotlib.figure import Figure
    from matplotlib.patches import Ellipse, Polygon

    problem, traj = p4zmp
    ax = Figure().add_subplot(1, 1, 1)
    render.draw_scene(ax, problem, traj, instants=5)
    polys = [p for p in ax.patches if isinstance(p, Polygon)]
    for ob in problem.obstacles:  # each obstacle is drawn with its own vertices
        assert any(np.allclose(p.get_xy()[: len(ob.vertices)], ob.vertices) for p in polys)
    ellipses = [p for p in ax.patches if isinstance(p, Ellipse)]
    assert len(ellipses) == 5  # stability on: the stable region at each instant
    zmp_line = [ln for ln in ax.lines if ln.get_label() == "ZMP"]
    assert len(zmp_line) == 1
    np.testing.assert_allclose(zmp_line[0].get_xydata(), render.world_zmp(problem, traj))


def test_world_zmp_is_msp_plus_rotated_zmp(p4zmp):
    problem, traj = p4zmp
    expect = np.array(
        [
            q[:2] + (rot_z(q[2])[:2, :2] @ (problem.robot.msp + z))
            for q, z in zip(traj.q, traj.zmp, strict=True)
        ]
    )
    np.testing.assert_allclose(render.world_zmp(problem, traj), expect, atol=1e-12)


def test_instants_are_evenly_spread_and_include_both_ends():
    np.testing.assert_array_equal(render.instant_indices(101, 5), [0, 25, 50, 75, 100])
    assert render.instant_indices(3, 8).tolist() == [0, 1, 2]


def test_plot_solution_figures_writes_four_readable_pngs(tmp_path, p4zmp):
    import matplotlib.image as mpimg

    problem, traj = p4zmp
    paths = render.plot_solution_figures(problem, traj, tmp_path / "figs", dpi=60)
    names = [p.name for p in paths]
    assert names == [f"p4-zmp_{k}.png" for k in ("scene", "velocities", "torques", "zmp")]
    for p in paths:
        img = mpimg.imread(p)
        assert img.ndim == 3 and img.shape[0] > 100 and img.shape[1] > 100
        assert img[..., :3].var() > 1e-3


def test_render_module_imports_matplotlib_only_when_drawing():
    code = (
        "import sys\n"
        "import wmm_gym.envs.render, wmm_gym.envs.env, wmm_gym.envs.vector_env\n"
        "assert 'matplotlib' not in sys.modules\n"
        "from wmm_gym.rpa.evaluator import Evaluator\n"
        "e = Evaluator('p1')\n"
        "img = wmm_gym.envs.render.render_rgb(e.problem, e.trajectory(e.initial_guess()))\n"
        "assert 'matplotlib' in sys.modules and 'matplotlib.pyplot' not in sys.modules\n"
        "print(img.shape)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "(560, 640, 3)"
