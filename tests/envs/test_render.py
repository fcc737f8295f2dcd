"""Tests of wmm_gym.envs.render, wmm_gym.envs.motion_figures and the environments' render():
image shape and content, the solution figures drawing the delivered motion (its samples, its
stage and T in the titles, the search's faint), a panel per joint with that joint's bounds and
unit, the side view's coordinates, the animation's frames, the world ZMP against the
platform-frame transform, and lazy imports."""

from __future__ import annotations

import subprocess
import sys
import warnings

import numpy as np
import pytest

from wmm_gym.envs import motion_figures, render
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
    zmp_line = [ln for ln in ax.lines if ln.get_label() == render.ZMP_LABEL]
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


@pytest.mark.slow
def test_plot_solution_figures_writes_four_readable_pngs_for_a_planar_arm(tmp_path, p4zmp):
    import matplotlib.image as mpimg

    problem, traj = p4zmp
    paths = motion_figures.plot_solution_figures(problem, traj, tmp_path / "figs", dpi=60)
    names = [p.name for p in paths]
    assert names == [f"p4-zmp_{k}.png" for k in ("scene", "velocities", "torques", "zmp")]
    for p in paths:
        img = mpimg.imread(p)
        assert img.ndim == 3 and img.shape[0] > 100 and img.shape[1] > 100
        assert img[..., :3].var() > 1e-3


@pytest.mark.slow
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


def slowed(problem, trajectory, k):
    """``trajectory`` uniformly slowed by ``k`` as a motion record (t, q, qd, qdd, tau), its
    torques from the dynamics: a delivered motion other than the search's."""
    from wmm_gym.model import dynamics

    q, qd, qdd = trajectory.q, trajectory.qd / k, trajectory.qdd / k**2
    coef = dynamics.coefficients(problem.robot, q[None], qd[None], qdd[None])
    return {"t": trajectory.t * k, "q": q, "qd": qd, "qdd": qdd, "tau": coef.tau(1.0)[0]}


@pytest.fixture(scope="module")
def p7carry():
    ev = Evaluator("p7-carry")
    search = ev.trajectory(ev.initial_guess())
    drawn = render.motion_trajectory(ev.problem, slowed(ev.problem, search, 1.3))
    return ev.problem, drawn, search


def test_a_delivered_motion_has_the_rates_and_zmp_of_its_own_timing(p7carry):
    from wmm_gym.model import dynamics

    problem, drawn, search = p7carry
    T = float(search.t[-1])
    # the same path at 1.3 T: rates divided by 1.3, the ZMP of the coefficients at 1.3 T
    np.testing.assert_allclose(drawn.nu, search.nu / 1.3, rtol=1e-9, atol=1e-12)
    coef = dynamics.coefficients(problem.robot, search.q[None], search.qd[None] * T,
                                 search.qdd[None] * T**2)
    np.testing.assert_allclose(drawn.zmp, coef.zmp(1.3 * T)[0], rtol=1e-9, atol=1e-12)
    assert drawn.T == pytest.approx(1.3 * T) and drawn.feasible


def test_every_figure_draws_the_delivered_motion_titled_with_stage_and_T(p7carry):
    from matplotlib.figure import Figure

    from wmm_gym.envs import motion_figures

    problem, drawn, search = p7carry
    want = f"re-timed by TOPP-RA, T = {drawn.t[-1]:.3f} s"
    ax = Figure().add_subplot(1, 1, 1)
    render.draw_scene(ax, problem, drawn, search=search, stage="retimed")
    lines = {ln.get_label(): ln.get_xydata() for ln in ax.lines}
    np.testing.assert_array_equal(lines["platform path"], drawn.q[:, :2])
    faint = [k for k in lines if k.startswith("platform path, RPA search")]
    assert len(faint) == 1 and np.array_equal(lines[faint[0]], search.q[:, :2])
    assert want in ax.get_title() and "faint: RPA search" in ax.get_title()
    ax = Figure().add_subplot(1, 1, 1)
    render.draw_zmp(ax, problem, drawn, search=search, stage="retimed")
    zmp = [ln for ln in ax.lines if ln.get_label() == render.ZMP_LABEL]
    np.testing.assert_array_equal(zmp[0].get_xydata(), drawn.zmp)
    assert want in ax.get_title() and "zero-moment point" in render.ZMP_LABEL
    ax = Figure().add_subplot(1, 1, 1)
    motion_figures.draw_side_view(ax, problem, drawn, search=search, stage="retimed")
    assert want in ax.get_title()
    for quantity, key in (("torque", "tau"), ("velocity", "nu")):
        fig = Figure()
        axes = motion_figures.draw_joint_panels(fig, problem, drawn, quantity, search=search,
                                                stage="retimed")
        assert want in fig._suptitle.get_text()
        for j, pax in enumerate(axes):  # the solid line is the delivered samples
            solid = [ln for ln in pax.lines if ln.get_label() == want]
            np.testing.assert_array_equal(solid[0].get_ydata(), getattr(drawn, key)[:, j])


def _fake_problem(kinds, tau_max, v_max):
    """A problem-like object of len(kinds) arm joints (drawing reads ids, kinds and limits)."""
    from types import SimpleNamespace

    n = 2 + len(kinds)
    links = [SimpleNamespace(kind=k) for k in kinds]
    tau_max, v_max = np.asarray(tau_max, float), np.asarray(v_max, float)
    limits = SimpleNamespace(tau_min=-tau_max, tau_max=tau_max, v_min=-v_max, v_max=v_max)
    robot = SimpleNamespace(na=len(kinds), links=links)
    t = np.linspace(0, 2, 50)
    rng = np.random.default_rng(0)
    wave = np.sin(np.outer(t, rng.uniform(1, 3, n)))
    traj = SimpleNamespace(t=t, tau=wave * tau_max * np.linspace(0.05, 0.95, n), nu=wave,
                           feasible=True, evaluation={})
    return SimpleNamespace(id="fake", robot=robot, limits=limits), traj


def test_many_joints_get_a_panel_each_with_their_own_bounds_units_and_scale():
    from matplotlib.figure import Figure

    from wmm_gym.envs import motion_figures

    kinds = ["prismatic"] + ["revolute"] * 6
    tau_max = [12, 12, 400, 80, 60, 40, 20, 8, 3]
    problem, traj = _fake_problem(kinds, tau_max, [np.inf] * 9)
    fig = Figure()
    axes = motion_figures.draw_joint_panels(fig, problem, traj, "torque")
    assert len(axes) == 9
    use = motion_figures.usage(traj.tau, problem.limits.tau_min, problem.limits.tau_max)
    for j, ax in enumerate(axes):
        bounds = sorted(ln.get_ydata()[0] for ln in ax.lines if ln.get_label() == "bound")
        assert bounds == [-tau_max[j], tau_max[j]]
        assert f"peak {100 * use[:, j].max():.0f} % of its bound" in ax.get_title()
        unit = "N" if j == 2 else "N m"  # the prismatic lift's force
        assert ax.get_ylabel() == f"torque ({unit})"
        lo, hi = ax.get_ylim()  # small torques fill their panel, the bound named instead
        peak = np.abs(traj.tau[:, j]).max()
        if use[:, j].max() < 0.25:
            assert hi < tau_max[j] and hi - lo < 3 * peak
            assert any("off scale" in t.get_text() for t in ax.texts)
        else:
            assert lo <= -tau_max[j] and hi >= tau_max[j]
    fig = Figure()
    axes = motion_figures.draw_joint_panels(fig, problem, traj, "velocity")
    assert axes[2].get_ylabel() == "rate (m/s)" and axes[3].get_ylabel() == "rate (rad/s)"
    assert all(ax.get_title().endswith("no bound") for ax in axes)


def test_usage_is_the_value_over_the_bound_on_its_side():
    from wmm_gym.envs import motion_figures

    v = np.array([[3.0, -2.0, 5.0], [-1.0, 4.0, -5.0]])
    lo, hi = np.array([-2.0, -4.0, -np.inf]), np.array([6.0, 8.0, np.inf])
    expect = np.array([[0.5, 0.5, 0.0], [0.5, 0.5, 0.0]])
    np.testing.assert_array_equal(motion_figures.usage(v, lo, hi), expect)


def test_the_side_view_places_points_by_distance_travelled_and_height():
    from wmm_gym.envs import motion_figures

    theta = 0.7  # a straight run along a heading: distance = offset from the start along it
    s = np.linspace(0, 3, 20)
    q = np.column_stack([1 + s * np.cos(theta), 2 + s * np.sin(theta), np.full(20, theta)])
    rng = np.random.default_rng(2)
    pts = q[:, None, :2] + rng.normal(size=(20, 4, 2))
    pts3 = np.concatenate([pts, rng.uniform(0, 2, (20, 4, 1))], axis=-1)
    got = motion_figures.side_coordinates(q, pts3)
    along = (pts - np.array([1.0, 2.0])) @ np.array([np.cos(theta), np.sin(theta)])
    np.testing.assert_allclose(got[..., 0], along, atol=1e-12)
    np.testing.assert_array_equal(got[..., 1], pts3[..., 2])


def test_spatial_arms_are_told_from_planar_ones(p7carry):
    from wmm_gym.envs import motion_figures
    from wmm_gym.tasks import load_problem

    assert motion_figures.is_spatial(p7carry[0].robot)
    assert not motion_figures.is_spatial(load_problem("p2").robot)


@pytest.mark.slow
def test_spatial_arms_get_a_side_view(tmp_path, p7carry):
    problem, drawn, search = p7carry
    paths = motion_figures.plot_solution_figures(problem, drawn, tmp_path, dpi=40, search=search,
                                         stage="retimed")
    assert [p.name for p in paths][-1] == "p7-carry_side.png"


def test_the_animation_has_the_frames_asked_for_and_shows_the_robot_move(tmp_path, p7carry):
    from PIL import Image

    from wmm_gym.envs import motion_figures

    problem, drawn, _ = p7carry
    paths = motion_figures.animate(problem, drawn, tmp_path / "m.gif", frames=7,
                                   size=(300, 260), dpi=50, mp4=False)
    assert paths == [tmp_path / "m.gif"]
    with Image.open(paths[0]) as gif:
        assert gif.n_frames == 7 and gif.size == (300, 260)
        frames = []
        for i in range(gif.n_frames):
            gif.seek(i)
            frames.append(np.asarray(gif.convert("L"), dtype=float))
    assert all(np.mean(a != b) > 0.002 for a, b in zip(frames, frames[1:], strict=False))


def test_the_environment_animates_a_candidate(tmp_path):
    from PIL import Image

    env = WMMEnv("p1")
    env.reset(seed=0)
    x = env.unwrapped.evaluator.initial_guess()
    (path,) = env.unwrapped.animate(x, tmp_path / "p1.gif", frames=5, size=(200, 180), dpi=40,
                                    mp4=False)
    with Image.open(path) as gif:
        assert gif.n_frames == 5


def test_a_joint_that_hardly_moves_is_drawn_at_its_bounds_scale_not_its_noise():
    from matplotlib.figure import Figure

    from wmm_gym.envs import motion_figures

    problem, traj = _fake_problem(["revolute", "revolute"], [12, 12, 8, 8], [2, 2, 2, 2])
    traj.nu[:, 3] = 1e-11 * np.sin(traj.t)  # rounding noise of a joint at rest
    fig = Figure()
    axes = motion_figures.draw_joint_panels(fig, problem, traj, "velocity")
    fig.canvas.draw()
    lo, hi = axes[3].get_ylim()
    assert hi - lo >= 0.05 * 2 and axes[3].yaxis.get_major_formatter().get_offset() == ""
