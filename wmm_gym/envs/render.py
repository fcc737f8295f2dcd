"""Drawing a task and a trajectory with matplotlib (imported lazily, in functions).

Reusable ``draw_*(ax, problem, trajectory, ...)`` functions draw on a given matplotlib axes, so
the environment's ``render()`` and the command line's figures share them. ``trajectory`` is a
:class:`wmm_gym.rpa.evaluator.Trajectory`: a candidate replayed by the evaluator, or a delivered
(refined) motion turned into one by :func:`motion_trajectory`. Every figure of a solution draws
the delivered motion, its title naming the stage that produced it and its T, and the search's
candidate (``search``) faint beside it when the two differ.

- :func:`draw_scene`: the floor, obstacles, start and goal, the platform path, footprints and
  arm capsules at several instants, the end-effector path, and (stability on) the world ZMP
  trace ``MSP + R(theta) zmp`` with the stable regions;
- :func:`draw_side_view`: the arm's capsules projected on the vertical x-z plane (spatial arms);
- :func:`draw_joint_panels`: one panel per actuated joint (torque or rate, its own unit and
  scale, its bounds); :func:`draw_usage`: every joint's |value| / bound on one axis;
- :func:`draw_joint_velocities`, :func:`draw_torques`: all joints on one axis in their units;
- :func:`draw_zmp`: the ZMP in the platform frame with the stable ellipse.

:func:`render_rgb` rasterises a scene with the Agg canvas (no pyplot, no window);
:func:`show` draws it in a pyplot window;
:func:`wmm_gym.envs.motion_figures.plot_solution_figures` writes the figures of a solution,
:func:`plot_overview` one figure of the delivered motion against the search's.
Conventions: docs/model.md (q = (x, y, theta, qa...), tau order (right wheel, left wheel, qa...)).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from wmm_gym.geometry.chain import capsule_layout
from wmm_gym.geometry.collision import capsule_endpoints
from wmm_gym.tasks import Problem

#: colours of the fixed elements
OBSTACLE_COLOR = "#8c8c8c"
START_COLOR = "#2ca02c"
GOAL_COLOR = "#d62728"
PATH_COLOR = "#1f77b4"
ZMP_COLOR = "#ff7f0e"


def joint_names(problem: Problem) -> list[str]:
    """Names of the actuated joints in tau order: right wheel, left wheel, ``arm j`` (with the
    robot file's name of the joint when it gives one other than ``joint_j``)."""
    names = getattr(problem.robot, "joint_names", ()) or ()
    out = []
    for j in range(problem.robot.na):
        given = names[j] if j < len(names) else ""
        out.append(f"arm {j + 1}" + (f" ({given})" if given and given != f"joint_{j + 1}" else ""))
    return ["right wheel", "left wheel"] + out


def joint_kinds(problem: Problem) -> list[str]:
    """``"wheel"``, then each arm joint's kind (``"revolute"`` unless the link says
    ``"prismatic"``), in tau order: what its torque and rate are measured in."""
    links = problem.robot.links
    return ["wheel", "wheel"] + [str(getattr(lk, "kind", "revolute")) for lk in links]


UNITS = {
    "torque": {"prismatic": "N", "revolute": "N m", "wheel": "N m"},
    "velocity": {"prismatic": "m/s", "revolute": "rad/s", "wheel": "rad/s"},
}
"""Units of an actuated joint's effort and rate by joint kind (:func:`joint_kinds`)."""

STAGES = {
    "collocation": "refined by collocation",
    "retimed": "re-timed by TOPP-RA",
    "rpa": "RPA search",
}
"""How a title names the stage that produced the drawn motion (``Refined.stage``)."""


def describe(trajectory: Any, stage: str | None = None) -> str:
    """``"<stage>, T = 5.158 s"`` (``"T = ... s"`` without a stage; ``"infeasible candidate"``
    for one)."""
    if not trajectory.feasible:
        return "infeasible candidate"
    text = f"T = {float(trajectory.t[-1]):.3f} s"
    return f"{STAGES.get(stage, stage)}, {text}" if stage else text


def heading(problem: Problem, what: str, trajectory: Any, stage: str | None, search: Any) -> str:
    """A figure's title: problem, what is drawn, the drawn motion's stage and T, and the faint
    search candidate's T when one is drawn beside it."""
    text = f"{problem.id}: {what}\n{describe(trajectory, stage)}"
    if search is not None:
        text += f"; faint: {describe(search, 'rpa')}"
    return text


def motion_trajectory(
    problem: Problem, motion: Any, *, J: float = float("nan"), feasible: bool = True
) -> Any:
    """A :class:`~wmm_gym.rpa.evaluator.Trajectory` of a sampled motion (anything with ``t, q,
    qd, qdd, tau`` arrays in docs/model.md's orders: a ``refine.types.Motion``, a solution's
    ``trajectory`` record): its actuated rates, ZMP, stability index and end-effector state
    computed from the samples (time derivatives, so at T = 1 in the evaluator's scaling); the
    torques are the motion's own."""
    from wmm_gym.model import dynamics
    from wmm_gym.model.kinematics import ee_state
    from wmm_gym.rpa.evaluator import Trajectory

    get = motion.get if isinstance(motion, dict) else lambda k: getattr(motion, k)
    t, q, qd, qdd, tau = (np.asarray(get(k), dtype=float) for k in ("t", "q", "qd", "qdd", "tau"))
    coef = dynamics.coefficients(problem.robot, q[None], qd[None], qdd[None])
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):  # a wild motion's ZMP
        zmp, phi = coef.zmp(1.0)[0], coef.phi(1.0)[0]
    return Trajectory(
        T=float(t[-1]), J=float(J), feasible=bool(feasible), t=t, q=q, qd=qd, qdd=qdd, tau=tau,
        nu=coef.nu_xi[0], zmp=zmp, phi=phi,
        ee=ee_state(problem.robot, q), evaluation={},
    )


def instant_indices(n_samples: int, instants: int) -> np.ndarray:
    """``instants`` sample indices evenly spread in time over ``n_samples`` samples (int)."""
    if instants < 1 or n_samples < 1:
        return np.zeros(0, dtype=int)
    return np.unique(np.round(np.linspace(0, n_samples - 1, instants)).astype(int))


def _stadium(a: np.ndarray, b: np.ndarray, r: float, n: int = 10) -> np.ndarray:
    """(2n + 2, 2) outline of the 2-D capsule of radius r around the segment a-b (m)."""
    d = b - a
    phi = np.arctan2(d[1], d[0]) if np.hypot(*d) > 1e-12 else 0.0
    half = np.linspace(-np.pi / 2, np.pi / 2, n + 1)
    cap_b = b + r * np.stack([np.cos(phi + half), np.sin(phi + half)], axis=1)
    cap_a = a + r * np.stack([np.cos(phi + np.pi + half), np.sin(phi + np.pi + half)], axis=1)
    return np.vstack([cap_b, cap_a])


def _world(q: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(k, 2) points of the platform frame P in W for the pose q[:3]."""
    c, s = np.cos(q[2]), np.sin(q[2])
    return q[:2] + points @ np.array([[c, s], [-s, c]])


def draw_floor(ax: Any, problem: Problem) -> None:
    """The floor [0, W] x [0, H] and the obstacles (grey; a low obstacle is hatched)."""
    from matplotlib.patches import Circle, Polygon, Rectangle

    W, H = problem.floor
    ax.add_patch(Rectangle((0, 0), W, H, fill=False, lw=1.5, ec="k", zorder=1))
    for ob in problem.obstacles:
        low = np.isfinite(ob.z_max) and ob.z_max < problem.robot.platform_height[1]
        style = {"fc": OBSTACLE_COLOR, "ec": "k", "lw": 0.8, "alpha": 0.6, "zorder": 2}
        if low:
            style.update(fc="none", hatch="//")
        if ob.kind == "circle":
            ax.add_patch(Circle(tuple(ob.center), ob.radius, **style))
        else:
            ax.add_patch(Polygon(np.asarray(ob.vertices), closed=True, **style))
    pad = 0.03 * max(W, H)
    ax.set_xlim(-pad, W + pad)
    ax.set_ylim(-pad, H + pad)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")


def draw_configuration(
    ax: Any,
    problem: Problem,
    q: np.ndarray,
    *,
    color: Any = "k",
    alpha: float = 1.0,
    fill: bool = True,
    zorder: int = 4,
    label: str | None = None,
) -> None:
    """The robot at configuration q (3 + na,): footprint with a heading tick, the wheels and the
    arm's link capsules (their floor projections), the end-effector as a dot; ``label`` names
    the footprint in the legend."""
    from matplotlib.patches import Polygon

    robot = problem.robot
    q = np.asarray(q, dtype=float)
    foot = _world(q, np.asarray(robot.footprint))
    ax.add_patch(
        Polygon(
            foot,
            closed=True,
            fc=color if fill else "none",
            ec=color,
            alpha=0.25 * alpha if fill else alpha,
            lw=1.0,
            zorder=zorder,
        )
    )
    ax.add_patch(
        Polygon(
            foot, closed=True, fill=False, ec=color, alpha=alpha, lw=1.0, zorder=zorder, label=label
        )
    )
    rw, lw = robot.wheel_radius, robot.half_track
    for side in (-1.0, 1.0):
        wheel = _world(q, np.array([[-rw, side * lw], [rw, side * lw]]))
        ax.plot(
            wheel[:, 0],
            wheel[:, 1],
            color=color,
            lw=3,
            alpha=alpha,
            zorder=zorder,
            solid_capstyle="butt",
        )
    nose = _world(q, np.array([[0.0, 0.0], [np.max(robot.footprint[:, 0]), 0.0]]))
    ax.plot(nose[:, 0], nose[:, 1], color=color, lw=1.0, alpha=alpha, zorder=zorder)
    if robot.na or robot.platform_bodies:
        a, b = capsule_endpoints(robot, q)
        for j, (_, body) in enumerate(capsule_layout(robot)):  # every capsule, several a link
            out = _stadium(a[j, :2], b[j, :2], max(body.radius, 1e-3))
            ax.add_patch(
                Polygon(
                    out,
                    closed=True,
                    fc=color,
                    ec=color,
                    alpha=0.55 * alpha,
                    lw=0.8,
                    zorder=zorder + 1,
                )
            )
        from wmm_gym.model.kinematics import ee_state

        ee = ee_state(robot, q)
        ax.plot(ee[0], ee[1], "o", color=color, ms=3, alpha=alpha, zorder=zorder + 2)


def draw_start_goal(ax: Any, problem: Problem) -> None:
    """The start configuration (green) and the goal: a configuration (red) or, for an MPP task,
    the end-effector target (a red star with its yaw unless free)."""
    draw_configuration(
        ax, problem, problem.start, color=START_COLOR, fill=False, zorder=6, label="start"
    )
    goal = problem.goal
    if goal.kind == "config":
        draw_configuration(
            ax, problem, goal.q, color=GOAL_COLOR, fill=False, zorder=6, label="goal"
        )
        return
    ee, free = np.asarray(goal.ee), np.asarray(goal.free, dtype=bool)
    if not (free[0] or free[1]):
        ax.plot(ee[0], ee[1], "*", color=GOAL_COLOR, ms=12, zorder=7, label="goal (end-effector)")
        if not free[3]:
            ax.annotate(
                "",
                xy=(ee[0] + 0.4 * np.cos(ee[3]), ee[1] + 0.4 * np.sin(ee[3])),
                xytext=(ee[0], ee[1]),
                zorder=7,
                arrowprops={"arrowstyle": "->", "color": GOAL_COLOR},
            )


def world_zmp(problem: Problem, trajectory: Any) -> np.ndarray:
    """(S, 2) the ZMP in W: ``(x, y) + R(theta) (msp + zmp)`` (zmp is relative to the MSP in P)."""
    q = np.asarray(trajectory.q)
    c, s = np.cos(q[:, 2]), np.sin(q[:, 2])
    p = np.asarray(problem.robot.msp)[None, :] + np.asarray(trajectory.zmp)
    return np.stack([q[:, 0] + c * p[:, 0] - s * p[:, 1], q[:, 1] + s * p[:, 0] + c * p[:, 1]], 1)


def draw_scene(
    ax: Any,
    problem: Problem,
    trajectory: Any = None,
    instants: int = 8,
    *,
    title: str | None = None,
    zmp: bool | None = None,
    search: Any = None,
    stage: str | None = None,
) -> None:
    """The task and, if given, the trajectory (a :class:`wmm_gym.rpa.evaluator.Trajectory`).

    The robot is drawn at ``instants`` times evenly spread over [0, T] (colours from dark to
    light with time), over the platform path and the end-effector path (dashed). With the
    stability constraint on (or ``zmp=True``) the ZMP trace in W and the stable region (the
    ellipse a x b about the MSP) at each drawn instant are added. ``search``: the search's
    candidate, its platform path drawn faint; ``stage`` names the drawn motion in the title.
    """
    from matplotlib.patches import Ellipse
    from matplotlib.patches import Polygon as MplPolygon

    draw_floor(ax, problem)
    draw_start_goal(ax, problem)
    if trajectory is None:
        ax.set_title(title if title is not None else f"{problem.id}: task")
        ax.legend(loc="upper left", fontsize=7, framealpha=0.8)
        return
    if search is not None:
        sq = np.asarray(search.q)
        ax.plot(sq[:, 0], sq[:, 1], color=PATH_COLOR, lw=2.5, alpha=0.25, zorder=3,
                label=f"platform path, {describe(search, 'rpa')}")
    q = np.asarray(trajectory.q)
    ax.plot(q[:, 0], q[:, 1], color=PATH_COLOR, lw=1.5, zorder=3, label="platform path")
    if problem.robot.na:
        ee = np.asarray(trajectory.ee)
        ax.plot(ee[:, 0], ee[:, 1], "--", color="k", lw=0.8, zorder=3, label="end-effector")
    idx = instant_indices(len(q), instants)
    t = np.asarray(trajectory.t)
    cmap, norm = _time_colours(float(t[-1]) if len(t) else 1.0)
    for i in idx:
        draw_configuration(ax, problem, q[i], color=cmap(norm(t[i])), alpha=0.9, zorder=4)
    _time_colour_bar(ax, cmap, norm)
    if problem.stability if zmp is None else zmp:
        robot = problem.robot
        zw = world_zmp(problem, trajectory)
        ax.plot(zw[:, 0], zw[:, 1], color=ZMP_COLOR, lw=1.2, zorder=8, label=ZMP_LABEL)
        ax.plot([], [], color=ZMP_COLOR, lw=0.8, ls=":",
                label="stable region about the MSP (most stable point)")
        _ends(ax, zw, zorder=9)
        for i in idx:
            centre = _world(q[i], np.asarray(robot.msp)[None, :])[0]
            style = dict(fill=False, ec=ZMP_COLOR, lw=0.8, ls=":", zorder=8)
            if robot.stability_polygon is not None:  # the polygon region, placed in W
                ax.add_patch(MplPolygon(_world(q[i], robot.stability_polygon), **style))
                continue
            ax.add_patch(
                Ellipse(
                    tuple(centre),
                    2 * robot.zmp_a,
                    2 * robot.zmp_b,
                    angle=float(np.rad2deg(q[i, 2])),
                    **style,
                )
            )
    ax.legend(loc="best", fontsize=7, framealpha=0.8)
    if title is None:
        title = (
            f"{problem.id}: {describe(trajectory)}" if stage is None and search is None
            else heading(problem, "scene", trajectory, stage, search)
        )
    ax.set_title(title, fontsize=10)
    infeasible_banner(ax, trajectory)


def _time_colours(T: float):
    """The colour map of the robot's time stamps (viridis, its light end cut) and its norm."""
    from matplotlib import colormaps
    from matplotlib.colors import ListedColormap, Normalize

    cmap = ListedColormap(colormaps["viridis"](np.linspace(0.0, 0.85, 256)))
    return cmap, Normalize(0.0, T if T > 0 else 1.0)


def _time_colour_bar(ax: Any, cmap: Any, norm: Any, shrink: float = 1.0) -> None:
    """A colour bar beside ``ax`` giving the time (s) of each drawn posture."""
    from matplotlib.cm import ScalarMappable

    bar = ax.figure.colorbar(ScalarMappable(norm=norm, cmap=cmap), ax=ax, fraction=0.035,
                             pad=0.02, shrink=shrink)
    bar.set_label("time of the drawn posture (s)", fontsize=8)
    bar.ax.tick_params(labelsize=7)


def _ends(ax: Any, points: np.ndarray, zorder: int = 5) -> None:
    """Markers of the first (circle, "ZMP start") and last (square, "ZMP end") points."""
    ax.plot(*points[0], "o", color=START_COLOR, ms=5, zorder=zorder, label="ZMP start")
    ax.plot(*points[-1], "s", color=GOAL_COLOR, ms=5, zorder=zorder, label="ZMP end")


def infeasible_banner(ax: Any, trajectory: Any) -> None:
    """For an infeasible candidate, a red banner over ``ax``: the broken constraints and the
    travel time it is drawn at (its least-violating T when known)."""
    if trajectory is None or trajectory.feasible:
        return
    failed = (getattr(trajectory, "evaluation", None) or {}).get("failed") or []
    t = np.asarray(trajectory.t)
    text = "infeasible: " + (", ".join(failed) if failed else "constraints broken")
    if len(t):
        text += f" (drawn at T = {float(t[-1]):.3g} s)"
    ax.set_title(ax.get_title(), fontsize=ax.title.get_fontsize(), pad=20)
    ax.text(
        0.5,
        1.01,
        text,
        transform=ax.transAxes,
        ha="center",
        va="bottom",
        fontsize=8,
        color="white",
        zorder=20,
        bbox={"boxstyle": "round", "fc": GOAL_COLOR, "ec": "none", "alpha": 0.9},
    )


def _plain_ticks(ax: Any) -> None:
    """Tick labels without an offset or a power of ten factored out (readable values)."""
    from matplotlib.ticker import ScalarFormatter

    for axis in (ax.xaxis, ax.yaxis):
        formatter = ScalarFormatter(useOffset=False)
        formatter.set_scientific(False)
        axis.set_major_formatter(formatter)


BOUND_STYLES = ("--", ":", "-.", (0, (5, 1, 1, 1)), (0, (1, 2)))
"""Line styles of the bounds, one per joint (a bound shared by several joints is drawn once)."""


def _bounds(
    ax: Any, t: np.ndarray, lo: np.ndarray, hi: np.ndarray, colors: list, names: list[str]
) -> None:
    """Each finite bound value as a horizontal line labelled with the joints it bounds: in the
    joint's colour and style when it bounds one joint, black dash-dot when it bounds several."""
    shared: dict[float, list[int]] = {}
    for j in range(len(colors)):
        for v in (lo[j], hi[j]):
            if np.isfinite(v):
                shared.setdefault(float(v), []).append(j)
    labelled: set[str] = set()
    for v, joints in shared.items():
        joints = sorted(set(joints))
        if len(joints) == 1:
            j = joints[0]
            color, style = colors[j], BOUND_STYLES[j % len(BOUND_STYLES)]
        else:
            color, style = "k", "-."
        label = "bound: " + ", ".join(names[j] for j in joints)
        ax.plot(
            t[[0, -1]],
            [v, v],
            ls=style,
            lw=1.0,
            color=color,
            label=None if label in labelled else label,
        )
        labelled.add(label)


def _draw_joint_series(
    ax: Any,
    problem: Problem,
    trajectory: Any,
    key: str,
    lo: np.ndarray,
    hi: np.ndarray,
    ylabel: str,
    title: str,
    search: Any = None,
    stage: str | None = None,
) -> None:
    """One line per actuated joint (tau order) of ``trajectory.<key>`` against time, with its
    bounds dashed; the search's candidate faint in the same colours."""
    t = np.asarray(trajectory.t)
    lines = ax.plot(t, np.asarray(getattr(trajectory, key)))
    names = joint_names(problem)
    for line, name in zip(lines, names, strict=True):
        line.set_label(name)
    if search is not None:
        for j, line in enumerate(lines):
            ax.plot(search.t, np.asarray(getattr(search, key))[:, j], color=line.get_color(),
                    lw=2.5, alpha=0.2)
    _bounds(ax, t, lo, hi, [ln.get_color() for ln in lines], names)
    ax.set_xlabel("t (s)")
    ax.set_ylabel(ylabel)
    ax.set_title(heading(problem, title, trajectory, stage, search), fontsize=10)
    ax.legend(fontsize=7, ncol=2)
    ax.grid(alpha=0.3)
    _plain_ticks(ax)
    infeasible_banner(ax, trajectory)


def draw_joint_velocities(
    ax: Any, problem: Problem, trajectory: Any, *, search: Any = None, stage: str | None = None
) -> None:
    """Actuated joint rates nu (rad/s; wheels, arm joints) against time, bounds dashed."""
    lim = problem.limits
    _draw_joint_series(ax, problem, trajectory, "nu", lim.v_min, lim.v_max,
                       "joint rate (rad/s; m/s for a prismatic joint)",
                       "actuated joint velocities", search, stage)


def draw_torques(
    ax: Any, problem: Problem, trajectory: Any, *, search: Any = None, stage: str | None = None
) -> None:
    """Torques tau (N m, tau order) against time with the bounds tau_min, tau_max dashed."""
    lim = problem.limits
    _draw_joint_series(ax, problem, trajectory, "tau", lim.tau_min, lim.tau_max,
                       "torque (N m; N for a prismatic joint)", "torques and their bounds",
                       search, stage)


ZMP_LABEL = "ZMP: zero-moment point"
"""Legend entry of a ZMP trace (the term defined where it is drawn)."""

MSP_NOTE = "MSP: most stable point, the stable region's centre"
"""Where the ZMP is measured from, defined in the ZMP figure."""


def draw_zmp(
    ax: Any, problem: Problem, trajectory: Any, *, search: Any = None, stage: str | None = None
) -> None:
    """The ZMP path (x0, y0) relative to the MSP in P's axes (m) and the stable ellipse."""
    from matplotlib.patches import Ellipse

    robot = problem.robot
    z = np.asarray(trajectory.zmp)
    style = dict(fc="#dfefff", ec=PATH_COLOR, lw=1.0,
                 label="stable region (ZMP inside: no tip-over)")
    region_reach = max(robot.zmp_a, robot.zmp_b)
    if robot.stability_polygon is not None:  # the polygon region, relative to the MSP
        from matplotlib.patches import Polygon as MplPolygon

        region = np.asarray(robot.stability_polygon) - np.asarray(robot.msp)
        ax.add_patch(MplPolygon(region, **style))
        region_reach = float(np.max(np.abs(region)))
    else:
        ax.add_patch(Ellipse((0.0, 0.0), 2 * robot.zmp_a, 2 * robot.zmp_b, **style))
    reach = np.abs(z)
    if search is not None:
        sz = np.asarray(search.zmp)
        ax.plot(sz[:, 0], sz[:, 1], color=ZMP_COLOR, lw=2.5, alpha=0.25,
                label=f"ZMP, {describe(search, 'rpa')}")
        reach = np.vstack([reach, np.abs(sz)])
    ax.plot(z[:, 0], z[:, 1], color=ZMP_COLOR, lw=1.2, label=ZMP_LABEL)
    _ends(ax, z)
    r = max(region_reach, float(np.max(reach, initial=0.0))) * 1.15
    ax.set_xlim(-r, r)
    ax.set_ylim(-r, r)
    ax.set_aspect("equal")
    ax.set_xlabel("x0 (m, forward along the platform) from the MSP")
    ax.set_ylabel("y0 (m, to the platform's left) from the MSP")
    what = "ZMP relative to the MSP" + ("" if problem.stability else " (stability not imposed)")
    ax.set_title(heading(problem, what, trajectory, stage, search), fontsize=10)
    ax.text(0.01, 0.01, MSP_NOTE, transform=ax.transAxes, fontsize=7, color="0.3")
    ax.legend(fontsize=7, loc="upper right")
    ax.grid(alpha=0.3)
    _plain_ticks(ax)
    infeasible_banner(ax, trajectory)


def _agg_figure(size: tuple[int, int], dpi: int = 100):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(size[0] / dpi, size[1] / dpi), dpi=dpi)
    FigureCanvasAgg(fig)
    return fig


def render_rgb(
    problem: Problem,
    trajectory: Any = None,
    *,
    size: tuple[int, int] = (640, 560),
    instants: int = 8,
) -> np.ndarray:
    """The scene (:func:`draw_scene`) as an image (height, width, 3) uint8; ``size`` is
    (width, height) in pixels. Uses the Agg canvas: no window, no pyplot."""
    fig = _agg_figure(size)
    ax = fig.add_axes((0.1, 0.08, 0.86, 0.85))
    draw_scene(ax, problem, trajectory, instants)
    fig.canvas.draw()
    return np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()


def show(problem: Problem, trajectory: Any = None, *, figure: Any = None, instants: int = 8):
    """Draw the scene in a pyplot window (reusing ``figure``); returns the figure."""
    import matplotlib.pyplot as plt

    if figure is None or not plt.fignum_exists(figure.number):
        plt.ion()
        figure = plt.figure(figsize=(6.4, 5.6))
    figure.clf()
    draw_scene(figure.add_subplot(1, 1, 1), problem, trajectory, instants)
    figure.canvas.draw_idle()
    plt.pause(0.001)
    return figure


def close(figure: Any) -> None:
    """Close a window opened by :func:`show`."""
    import matplotlib.pyplot as plt

    plt.close(figure)
