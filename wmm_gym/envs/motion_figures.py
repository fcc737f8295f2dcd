"""The figures of a solution's delivered motion, the overview beside the search's, the side view of
a spatial arm and the animation (matplotlib, imported lazily; the Agg canvas, no pyplot).

- :func:`draw_joint_panels`: one panel per actuated joint, each in its own unit (N m or N,
  rad/s or m/s) and scale with its own bounds, so that a joint with small bounds is not
  flattened by another's and every bound is told apart by its panel;
- :func:`draw_usage`: every joint's value over its bound (1 is the bound) on one axis;
- :func:`draw_side_view`: the arm's collision capsules and the platform projected on the
  vertical x-z plane, with the obstacles' height ranges;
- :func:`plot_solution_figures` writes them, :func:`plot_overview` one overview figure and
  :func:`animate` ``motion.gif`` (Pillow, no external encoder) and ``motion.mp4`` where ffmpeg
  is installed.

Files are written to a temporary name in the target folder then renamed over the target
(:func:`wmm_gym.files.atomic_save`): a link planted there is replaced, never written through,
and an interruption leaves no half file.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from wmm_gym.envs import render
from wmm_gym.files import atomic_save
from wmm_gym.tasks import Problem

QUANTITIES = {
    "torque": ("tau", "tau_min", "tau_max", "torque"),
    "velocity": ("nu", "v_min", "v_max", "rate"),
}
"""A joint quantity: (Trajectory field, Limits lower and upper bound fields, word for it)."""

DELIVERED_COLOR = "#1f77b4"
BOUND_COLOR = "#d62728"

ANIMATION_FRAMES = 60
"""Frames of ``motion.gif``: enough to follow the motion, few enough to draw in seconds."""


def save_png(fig: Any, path: Path | str, dpi: int) -> Path:
    """``fig`` as a PNG at ``path`` (:func:`wmm_gym.files.atomic_save`)."""
    return atomic_save(path, lambda tmp: fig.savefig(tmp, format="png", dpi=dpi))


def _named(write: Callable[[Path], None], suffix: str) -> Callable[[Path], None]:
    """``write`` for writers that pick the format by the file's name: it writes a sibling of
    the temporary file ending in ``suffix``, then renames it over the temporary file."""

    def run(tmp: Path) -> None:
        named = tmp.with_name(tmp.name + suffix)
        try:
            write(named)
            os.replace(named, tmp)
        finally:
            named.unlink(missing_ok=True)

    return run


def usage(values: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """(S, n) each value over the bound on its side: ``v / hi`` for ``v >= 0``, ``v / lo`` below
    (1 on a bound, above 1 beyond it, 0 where the side is unbounded)."""
    v = np.asarray(values, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.where(v >= 0, v / np.asarray(hi), v / np.asarray(lo))
    return np.where(np.isnan(out), 0.0, np.abs(out))


def _limits(problem: Problem, quantity: str) -> tuple[str, np.ndarray, np.ndarray, str]:
    key, lo, hi, word = QUANTITIES[quantity]
    lim = problem.limits
    return key, np.asarray(getattr(lim, lo)), np.asarray(getattr(lim, hi)), word


def _panel_limits(ax: Any, values: np.ndarray, lo: float, hi: float, use: float, unit: str):
    """The panel's y range: the data and its finite bounds when the peak is at least a quarter
    of the bound; the data alone otherwise (the bounds then named in the panel)."""
    vmin, vmax = float(np.min(values)), float(np.max(values))
    bounds = [b for b in (lo, hi) if np.isfinite(b)]
    if bounds and use >= 0.25:
        vmin, vmax = min([vmin, *bounds]), max([vmax, *bounds])
    elif bounds:
        ax.text(0.98, 0.04, "bounds " + " / ".join(f"{b:g}" for b in bounds) + f" {unit} off scale",
                transform=ax.transAxes, ha="right", fontsize=7, color=BOUND_COLOR)
    # a joint that hardly moves is drawn flat at its scale, not its rounding noise magnified
    least = 0.05 * max(abs(b) for b in bounds) if bounds else 1e-3 * max(1.0, abs(vmax), abs(vmin))
    if vmax - vmin < least:
        mid = 0.5 * (vmax + vmin)
        vmin, vmax = mid - 0.5 * least, mid + 0.5 * least
    pad = 0.08 * (vmax - vmin)
    ax.set_ylim(vmin - pad, vmax + pad)
    render._plain_ticks(ax)


def draw_joint_panels(
    fig: Any, problem: Problem, trajectory: Any, quantity: str, *, search: Any = None,
    stage: str | None = None,
) -> list[Any]:
    """One panel per actuated joint (tau order) of ``quantity`` (``"torque"`` or
    ``"velocity"``) against time: the drawn motion solid, the search's faint, the joint's bounds
    dashed red; each panel titled with the joint, its peak share of its bound. Returns the axes
    of the joints, in tau order."""
    key, lo, hi, word = _limits(problem, quantity)
    names, kinds = render.joint_names(problem), render.joint_kinds(problem)
    n = len(names)
    cols = 2 if n <= 4 else 3
    rows = -(-n // cols)
    grid = fig.subplots(rows, cols, squeeze=False, sharex=True)
    t, values = np.asarray(trajectory.t), np.asarray(getattr(trajectory, key))
    axes = list(grid.flat)
    for j, ax in enumerate(axes[:n]):
        unit = render.UNITS[quantity][kinds[j]]
        shown = values[:, j]
        if search is not None:
            faint = np.asarray(getattr(search, key))[:, j]
            ax.plot(search.t, faint, color=DELIVERED_COLOR, lw=2.5, alpha=0.25,
                    label=f"faint: {render.describe(search, 'rpa')}")
            shown = np.r_[shown, faint]
        ax.plot(t, values[:, j], color=DELIVERED_COLOR, lw=1.3,
                label=render.describe(trajectory, stage))
        for b in (lo[j], hi[j]):
            if np.isfinite(b):
                ax.axhline(b, color=BOUND_COLOR, ls="--", lw=1.0, label="bound")
        use = float(np.max(usage(values[:, j : j + 1], lo[j : j + 1], hi[j : j + 1]),
                           initial=0.0))
        bounded = np.isfinite(lo[j]) or np.isfinite(hi[j])
        _panel_limits(ax, shown, float(lo[j]), float(hi[j]), use, unit)
        tail = f"peak {100 * use:.0f} % of its bound" if bounded else "no bound"
        ax.set_title(f"{names[j]}: {tail}", fontsize=8)
        ax.set_ylabel(f"{word} ({unit})", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
    for ax in axes[n:]:
        ax.set_visible(False)
    for ax in axes[max(n - cols, 0) : n]:
        ax.set_xlabel("t (s)", fontsize=8)
        ax.xaxis.set_tick_params(labelbottom=True)
    handles, labels = axes[0].get_legend_handles_labels()
    unique = dict(zip(labels, handles, strict=True))
    fig.legend(list(unique.values()), list(unique), loc="lower center", ncol=3, fontsize=8,
               frameon=False)
    what = "joint torques" if quantity == "torque" else "actuated joint rates"
    fig.suptitle(render.heading(problem, what, trajectory, stage, search), fontsize=10)
    render.infeasible_banner(axes[0], trajectory)
    return axes[:n]


def draw_usage(
    ax: Any, problem: Problem, trajectory: Any, quantity: str, *, search: Any = None,
    stage: str | None = None,
) -> None:
    """Every bounded joint's |value| / bound (:func:`usage`) against time on one axis, the
    bound at 1; the search's faint in the same colours."""
    key, lo, hi, word = _limits(problem, quantity)
    names = render.joint_names(problem)
    bounded = [j for j in range(len(names)) if np.isfinite(lo[j]) or np.isfinite(hi[j])]
    if not bounded:  # nothing to divide by: the values in their units
        draw = render.draw_torques if quantity == "torque" else render.draw_joint_velocities
        draw(ax, problem, trajectory, search=search, stage=stage)
        ax.set_title(ax.get_title().replace("\n", " (no bounds)\n", 1), fontsize=9)
        return
    u = usage(getattr(trajectory, key), lo, hi)
    for k, j in enumerate(bounded):
        colour = f"C{k % 10}"
        if search is not None:
            su = usage(getattr(search, key), lo, hi)
            ax.plot(search.t, su[:, j], color=colour, lw=2.5, alpha=0.2)
        ax.plot(trajectory.t, u[:, j], color=colour, lw=1.2, label=names[j])
    ax.axhline(1.0, color=BOUND_COLOR, ls="--", lw=1.0, label="bound (each joint's own)")
    ax.set_ylim(0.0, max(1.1, float(np.max(u, initial=0.0)) * 1.05))
    ax.set_xlabel("t (s)")
    ax.set_ylabel(f"|{word}| / bound")
    free = [names[j] for j in range(len(names)) if j not in bounded]
    what = f"{word}s over their bounds" + (f" (unbounded: {', '.join(free)})" if free else "")
    ax.set_title(render.heading(problem, what, trajectory, stage, search), fontsize=9)
    ax.legend(fontsize=7, ncol=2, loc="upper right")
    ax.grid(alpha=0.3)


def is_spatial(robot: Any) -> bool:
    """Whether a joint changes a height (a revolute axis not vertical, a prismatic one not
    horizontal: not ``robot.is_planar``): then a side view shows what the top view cannot."""
    return robot.na > 0 and not robot.is_planar


def _along(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(S,) distance travelled by the platform's origin and (S, 2) its heading's unit vector."""
    s = np.r_[0.0, np.cumsum(np.hypot(*np.diff(q[:, :2], axis=0).T))]
    return s, np.stack([np.cos(q[:, 2]), np.sin(q[:, 2])], axis=1)


def side_coordinates(q: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(S, ..., 2) world points (S, ..., 3) of the robot at configurations q (S, 3 + na) in the
    side view: the distance travelled plus the point's offset along the heading, and its
    height."""
    s, h = _along(q)
    extra = (1,) * (points.ndim - 2)
    rel = points[..., :2] - q[:, :2].reshape((len(q), *extra, 2))
    u = s.reshape((len(q), *extra)) + np.sum(rel * h.reshape((len(q), *extra, 2)), axis=-1)
    return np.stack([u, points[..., 2]], axis=-1)


def draw_side_view(
    ax: Any, problem: Problem, trajectory: Any, instants: int = 8, *, search: Any = None,
    stage: str | None = None,
) -> None:
    """The robot seen from its side along its path: the horizontal axis is the distance the
    platform has travelled (each body point placed by its offset along the heading), the
    vertical the height. At ``instants`` times, the platform (its footprint's length over its
    height range) and every arm link's collision capsule, coloured by time, and the
    end-effector's path (the search's faint)."""
    from matplotlib.patches import Polygon, Rectangle

    from wmm_gym.geometry.chain import capsule_layout
    from wmm_gym.geometry.collision import capsule_endpoints

    robot = problem.robot
    q, t = np.asarray(trajectory.q), np.asarray(trajectory.t)
    idx = render.instant_indices(len(q), instants)
    a, b = capsule_endpoints(robot, q)
    sa, sb = side_coordinates(q, a)[idx], side_coordinates(q, b)[idx]
    dist, _ = _along(q)
    cmap, norm = render._time_colours(float(t[-1]) if len(t) else 1.0)
    z0, z1 = robot.platform_height
    foot = np.asarray(robot.footprint)[:, 0]
    for n, i in enumerate(idx):
        colour = cmap(norm(t[i]))
        ax.add_patch(Rectangle((dist[i] + foot.min(), z0), np.ptp(foot), z1 - z0, fc=colour,
                               ec=colour, alpha=0.25, zorder=3))
        for k, (_, body) in enumerate(capsule_layout(robot)):  # every capsule of the robot
            out = render._stadium(sa[n, k], sb[n, k], max(body.radius, 1e-3))
            ax.add_patch(Polygon(out, closed=True, fc=colour, ec=colour, alpha=0.55, lw=0.8,
                                 zorder=4))
    if search is not None:
        faint = side_coordinates(np.asarray(search.q), np.asarray(search.ee)[:, :3])
        ax.plot(*faint.T, color="k", lw=2.5, alpha=0.2,
                label=f"end-effector, {render.describe(search, 'rpa')}")
    ee = side_coordinates(q, np.asarray(trajectory.ee)[:, :3])
    ax.plot(*ee.T, "--", color="k", lw=0.8, zorder=5, label="end-effector path")
    ax.axhline(0.0, color="k", lw=1.0)
    top = max(float(np.max(np.r_[sa[..., 1].ravel(), sb[..., 1].ravel(), ee[:, 1]])), z1)
    ax.set_ylim(-0.05, top * 1.25 + 0.1)
    ax.set_aspect("equal")
    ax.autoscale_view(scalex=True, scaley=False)
    ax.set_xlabel("distance travelled by the platform (m); each body point by its offset along "
                  "the heading (sideways offsets not shown)", fontsize=8)
    ax.set_ylabel("height z (m)")
    render._time_colour_bar(ax, cmap, norm, shrink=0.6)
    ax.set_title(render.heading(problem, "side view along the path (arm capsules)",
                                trajectory, stage, search), fontsize=10)
    ax.legend(loc="upper left", fontsize=7, framealpha=0.8)
    render.infeasible_banner(ax, trajectory)


def _scene_size(problem: Problem) -> tuple[int, int]:
    W, H = problem.floor
    return 900, int(900 * min(max(H / W, 0.5), 1.6)) + 80


def plot_solution_figures(
    problem: Problem, trajectory: Any, out_dir: str | Path, *, prefix: str | None = None,
    instants: int = 8, dpi: int = 150, search: Any = None, stage: str | None = None,
) -> list[Path]:
    """Write the figures of ``trajectory`` (the delivered motion; ``search`` the search's
    candidate drawn faint, ``stage`` naming the drawn motion) as PNG files in ``out_dir``:
    ``<prefix>_scene.png``, ``_velocities.png`` and ``_torques.png`` (a panel per joint),
    ``_zmp.png``, and ``_side.png`` for a spatial arm (:func:`is_spatial`); ``prefix`` defaults
    to the problem id. Returns the paths, in that order."""
    out_dir = Path(out_dir)
    prefix = problem.id if prefix is None else prefix
    kw = {"search": search, "stage": stage}
    n = 2 + problem.robot.na
    panels = (900, 190 * -(-n // (2 if n <= 4 else 3)) + 170)
    jobs: list[tuple[str, tuple[int, int], Callable[[Any], None]]] = [
        ("scene", _scene_size(problem),
         lambda fig: render.draw_scene(fig.add_subplot(1, 1, 1), problem, trajectory, instants,
                                       **kw)),
        ("velocities", panels,
         lambda fig: draw_joint_panels(fig, problem, trajectory, "velocity", **kw)),
        ("torques", panels,
         lambda fig: draw_joint_panels(fig, problem, trajectory, "torque", **kw)),
        ("zmp", (680, 640), lambda fig: render.draw_zmp(fig.add_subplot(1, 1, 1), problem,
                                                        trajectory, **kw)),
    ]
    if is_spatial(problem.robot):
        length = float(_along(np.asarray(trajectory.q))[0][-1]) + 1.0
        high = 1.25 * float(np.max(np.asarray(trajectory.ee)[:, 2], initial=1.0)) + 0.3
        side = (900, int(np.clip(780 * high / length, 150, 600)) + 200)
        jobs.append(("side", side, lambda fig: draw_side_view(
            fig.add_subplot(1, 1, 1), problem, trajectory, instants, **kw)))
    paths = []
    for name, size, draw in jobs:
        fig = render._agg_figure(size)
        draw(fig)
        fig.tight_layout(rect=(0, 0.04, 1, 1) if name in ("velocities", "torques") else None)
        paths.append(save_png(fig, out_dir / f"{prefix}_{name}.png", dpi))
    return paths


def plot_overview(
    problem: Problem, trajectory: Any, path: Path | str, *, search: Any = None,
    stage: str | None = None, dpi: int = 110,
) -> Path:
    """One figure of the delivered motion against the search's (faint): the scene, torques and
    rates over their bounds, and the ZMP (or the side view of a spatial arm without the
    stability constraint)."""
    kw = {"search": search, "stage": stage}
    fig = render._agg_figure((1500, 1150))
    grid = fig.subplots(2, 2)
    render.draw_scene(grid[0, 0], problem, trajectory, 6, **kw)
    draw_usage(grid[0, 1], problem, trajectory, "torque", **kw)
    draw_usage(grid[1, 1], problem, trajectory, "velocity", **kw)
    if is_spatial(problem.robot) and not problem.stability:
        draw_side_view(grid[1, 0], problem, trajectory, 6, **kw)
    else:
        render.draw_zmp(grid[1, 0], problem, trajectory, **kw)
    fig.tight_layout()
    return save_png(fig, path, dpi)


def animate(
    problem: Problem, trajectory: Any, path: Path | str, *, frames: int = ANIMATION_FRAMES,
    fps: int = 12, size: tuple[int, int] = (560, 500), dpi: int = 80, stage: str | None = None,
    mp4: bool | None = None,
) -> list[Path]:
    """Animate ``trajectory``: the robot (footprint, wheels, arm capsules) at ``frames`` instants
    evenly spread over [0, T] over the floor, its path so far, the time in the title. Writes
    ``path`` (a GIF, Pillow) and, where ffmpeg is installed (or ``mp4`` True), the same frames
    as ``path`` with the suffix ``.mp4``. Returns the paths written.

    The floor, obstacles and legend are drawn once; each frame restores that picture and draws
    only what moves (the robot, the trail, the title), so a frame costs a few artists rather
    than a whole figure."""
    path = Path(path)
    fig = render._agg_figure(size, dpi)
    ax = fig.add_subplot(1, 1, 1)
    render.draw_floor(ax, problem)
    render.draw_start_goal(ax, problem)
    q, t = np.asarray(trajectory.q), np.asarray(trajectory.t)
    ax.plot(q[:, 0], q[:, 1], color=render.PATH_COLOR, lw=1.0, alpha=0.3, zorder=3)
    (trail,) = ax.plot([], [], color=render.PATH_COLOR, lw=1.6, zorder=3)
    ax.legend(loc="upper left", fontsize=6, framealpha=0.8)
    ax.set_title("two\nlines", fontsize=9)  # room for the frames' titles
    fig.tight_layout()
    ax.set_autoscale_on(False)  # the robot drawn per frame must not move the view
    ax.title.set_visible(False)
    canvas = fig.canvas
    canvas.draw()
    background = canvas.copy_from_bbox(fig.bbox)
    ax.title.set_visible(True)
    label = render.describe(trajectory, stage)
    images = []
    for i in render.instant_indices(len(t), frames):
        canvas.restore_region(background)
        before = (len(ax.patches), len(ax.lines))
        render.draw_configuration(ax, problem, q[i], color="k", zorder=6)
        trail.set_data(q[: i + 1, 0], q[: i + 1, 1])
        ax.set_title(f"{problem.id}: {label}\nt = {t[i]:.2f} s", fontsize=9)
        moving = list(ax.patches)[before[0]:] + list(ax.lines)[before[1]:]
        for artist in [trail, *sorted(moving, key=lambda a: a.get_zorder()), ax.title]:
            ax.draw_artist(artist)
        images.append(np.asarray(canvas.buffer_rgba())[..., :3].copy())
        for artist in moving:
            artist.remove()
    written = [atomic_save(path, lambda tmp: _write_gif(images, tmp, fps))]
    if mp4 or (mp4 is None and shutil.which("ffmpeg")):
        written.append(atomic_save(path.with_suffix(".mp4"),
                                   _named(lambda named: _write_mp4(images, named, fps), ".mp4")))
    return written


def _write_gif(images: list[np.ndarray], path: Path, fps: int) -> None:
    """The (H, W, 3) frames as a looping GIF (Pillow; one palette per frame, by the fast octree:
    the figures are a few flat colours, which it keeps exactly)."""
    from PIL import Image

    octree = Image.Quantize.FASTOCTREE
    first, *rest = [Image.fromarray(im).quantize(colors=255, method=octree) for im in images]
    first.save(path, format="GIF", save_all=True, append_images=rest,
               duration=int(round(1000 / fps)), loop=0)


def _write_mp4(images: list[np.ndarray], path: Path, fps: int) -> None:
    """The (H, W, 3) frames as an H.264 MP4, piped raw to ffmpeg."""
    import subprocess

    ffmpeg = shutil.which("ffmpeg")
    if ffmpeg is None:
        raise RuntimeError("writing an mp4 needs ffmpeg on the PATH")
    h, w = images[0].shape[:2]
    cmd = [ffmpeg, "-loglevel", "error", "-y", "-f", "rawvideo", "-pix_fmt", "rgb24",
           "-s", f"{w}x{h}", "-r", str(fps), "-i", "-", "-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2",
           "-pix_fmt", "yuv420p", str(path)]
    subprocess.run(cmd, input=b"".join(im.tobytes() for im in images), check=True)


def animate_candidate(evaluator: Any, x: Any, path: Path | str, **kwargs: Any) -> list[Path]:
    """:func:`animate` the candidate ``x`` (d,) of ``evaluator`` replayed at its T."""
    return animate(evaluator.problem, evaluator.trajectory(np.asarray(x, dtype=float)), path,
                   **kwargs)
