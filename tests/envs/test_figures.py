"""What a person reads off the solution figures: legends for start, goal and the ZMP's ends, the
postures' times on a colour bar, every bound line named once (a bound shared by several joints
drawn once, naming them all), the problem id in every title, plain tick labels, and a banner
naming the broken constraints of an infeasible candidate."""

from __future__ import annotations

import numpy as np
import pytest

from wmm_gym.envs import render


@pytest.fixture(scope="module")
def p4zmp(evaluator):
    ev = evaluator("p4-zmp")
    return ev.problem, ev.trajectory(ev.initial_guess())


def _axes(draw):
    fig = render._agg_figure((800, 600))
    ax = fig.add_subplot(1, 1, 1)
    draw(ax)
    fig.canvas.draw()
    return fig, ax


def _legend(ax) -> list[str]:
    return [t.get_text() for t in ax.get_legend().get_texts()]


def test_scene_legend_and_time_colour_bar(p4zmp):
    problem, traj = p4zmp
    fig, ax = _axes(lambda ax: render.draw_scene(ax, problem, traj))
    names = _legend(ax)
    for name in ("start", "goal", "platform path", render.ZMP_LABEL, "ZMP start", "ZMP end"):
        assert name in names
    bars = [a for a in fig.axes if a is not ax]
    assert len(bars) == 1 and "time" in bars[0].get_ylabel()
    lo, hi = bars[0].get_ylim()
    assert lo == 0.0 and hi == pytest.approx(float(traj.t[-1]))
    assert problem.id in ax.get_title()


def test_bounds_shared_by_joints_are_drawn_once_and_named(p4zmp):
    problem, traj = p4zmp
    _, ax = _axes(lambda ax: render.draw_torques(ax, problem, traj))
    lim = problem.limits
    values = {float(v) for v in np.r_[lim.tau_min, lim.tau_max] if np.isfinite(v)}
    bound_lines = [ln for ln in ax.get_lines() if len(set(ln.get_ydata())) == 1]
    assert sorted(float(ln.get_ydata()[0]) for ln in bound_lines) == sorted(values)
    names = render.joint_names(problem)
    labels = [t for t in _legend(ax) if t.startswith("bound: ")]
    # wmm2: the wheels share +-12 N m: one line naming both
    assert "bound: right wheel, left wheel" in labels
    named = [n for t in labels for n in t[len("bound: ") :].split(", ")]
    assert sorted(set(named)) == sorted(names)


@pytest.mark.parametrize("draw", ["draw_torques", "draw_joint_velocities", "draw_zmp"])
def test_titles_name_the_problem_and_ticks_are_plain(p4zmp, draw):
    problem, traj = p4zmp
    fig, ax = _axes(lambda ax: getattr(render, draw)(ax, problem, traj))
    assert ax.get_title().startswith(f"{problem.id}: ")
    for axis in (ax.xaxis, ax.yaxis):
        assert axis.get_major_formatter().get_offset() == ""


def test_infeasible_candidates_carry_a_banner_with_the_broken_constraints(p4zmp):
    problem, traj = p4zmp
    assert not traj.feasible  # the initial guess breaks p4-zmp's stability
    _, ax = _axes(lambda ax: render.draw_torques(ax, problem, traj))
    texts = [t.get_text() for t in ax.texts]
    banner = [t for t in texts if t.startswith("infeasible: ")]
    assert banner and all(name in banner[0] for name in traj.evaluation["failed"])
    assert f"T = {float(traj.t[-1]):.3g} s" in banner[0]


def test_feasible_candidates_have_no_banner(evaluator):
    ev = evaluator("p1")
    traj = ev.trajectory(ev.initial_guess())
    assert traj.feasible
    _, ax = _axes(lambda ax: render.draw_scene(ax, ev.problem, traj))
    assert not [t for t in ax.texts if t.get_text().startswith("infeasible")]
