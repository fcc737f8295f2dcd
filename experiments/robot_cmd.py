"""``wmm-rpa robot FILE``: inspect a robot, draw it in a configuration, write it as URDF.

FILE is a shipped robot (``wmm3``, ``mm7``), a robot TOML file, a problem file (its robot), or
a URDF file (then ``--base``, ``--wheels`` and ``--end-effector`` name its parts). The parsed
model is printed: joints with kind, axis and bounds; masses, total mass and centre of mass;
collision bodies; the stability region. ``--config`` with ``--out`` draws the robot (a side
view and a top view); ``--urdf OUT`` writes it as URDF, with the robot file beside it
(``OUT`` with ``.toml``) holding what URDF cannot say.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

from experiments.errors import UserError, user_input


def add_parsers(sub: Any) -> None:
    p = sub.add_parser(
        "robot",
        help="print a robot's model; draw it in a configuration; write it as URDF",
        description=__doc__.split("\n\n")[1],
    )
    p.add_argument("file", help="a shipped robot, a robot or problem TOML file, or a URDF file")
    p.add_argument("--base", help="URDF: the platform's link")
    p.add_argument("--wheels", nargs=2, metavar=("RIGHT", "LEFT"), help="URDF: the wheel joints")
    p.add_argument("--end-effector", help="URDF: the end-effector's link")
    p.add_argument(
        "--config",
        help="a configuration 'x,y,theta,qa1,...' (m, m, deg, then deg or m per joint)",
    )
    p.add_argument("--out", type=Path, help="the drawing's file (PNG, PDF, SVG)")
    p.add_argument("--urdf", type=Path, metavar="OUT", help="write the robot as URDF to OUT")


def load(args: argparse.Namespace):
    """The robot that ``args.file`` names, with its disabled pairs found if none are stated
    (as a problem gets it)."""
    from wmm_gym.tasks.self_collision import with_found_pairs

    return with_found_pairs(_load(args))


def _load(args: argparse.Namespace):
    from wmm_gym.model import load_robot
    from wmm_gym.model.urdf import load_urdf
    text = args.file
    with user_input(f"robot {text!r}"):
        if text.lower().endswith(".urdf") or Path(text).suffix == ".xml":
            missing = [o for o, v in (("--base", args.base), ("--wheels", args.wheels),
                                      ("--end-effector", args.end_effector)) if not v]
            if missing:
                raise UserError(f"a URDF file needs {', '.join(missing)}")
            return load_urdf(text, args.base, args.wheels, args.end_effector)
        path = Path(text)
        if path.suffix == ".toml" and path.exists():
            from wmm_gym.fields import read_toml
            from wmm_gym.tasks.loader import parse_problem

            data = read_toml(path)
            if "start" in data:  # a problem file: its robot
                return parse_problem(data, path).robot
        return load_robot(text)


def _fmt(v) -> str:
    text = np.array2string(np.asarray(v, dtype=float), precision=4, suppress_small=True,
                           separator=", ", max_line_width=10**6)
    return text.replace("\n", "")


def describe(robot) -> str:
    """The model as text."""
    out = [f"robot {robot.name}: {robot.description}" if robot.description else
           f"robot {robot.name}"]
    out.append(f"  source: {robot.source}")
    out.append(f"platform: mass {robot.platform_mass:.4g} kg, centre of mass "
               f"{_fmt(robot.platform_com)} m in P, footprint {len(robot.footprint)} vertices "
               f"{_fmt(robot.footprint)}, height {_fmt(robot.platform_height)} m")
    out.append(f"  inertia about its centre of mass (P axes, kg m^2): "
               f"{_fmt(robot.platform_inertia)}")
    out.append(f"  {len(robot.platform_bodies)} platform bodies")
    out.append(f"wheels: radius {robot.wheel_radius:.4g} m, half track {robot.half_track:.4g} m,"
               f" mass {robot.wheel_mass:.4g} kg each, spin inertia "
               f"{robot.wheel_spin_inertia:.4g}, diameter inertia "
               f"{robot.wheel_diameter_inertia:.4g} kg m^2, torque bound "
               f"{robot.wheel_tau_max:.4g} N m")
    out.append(f"arm: {robot.na} joints (q order after x, y, theta)")
    for j, lk in enumerate(robot.links):
        rev = lk.kind == "revolute"
        lo, hi = (np.rad2deg([lk.q_min, lk.q_max]) if rev else (lk.q_min, lk.q_max))
        unit = "deg" if rev else "m"
        speed = (f"{np.rad2deg(lk.qd_max):.4g} deg/s" if rev else f"{lk.qd_max:.4g} m/s") \
            if np.isfinite(lk.qd_max) else "unbounded"
        out.append(
            f"  {j + 1}. {lk.name} ({lk.kind}, moves {lk.link_name or '-'}): axis "
            f"{_fmt(lk.axis)}, origin {_fmt(lk.origin_p)} m, bounds [{lo:.4g}, {hi:.4g}] "
            f"{unit}, {'torque' if rev else 'force'} {lk.tau_max:.4g} {'N m' if rev else 'N'}, "
            f"speed {speed}; mass {lk.mass:.4g} kg, centre of mass {_fmt(lk.com)} m, "
            f"{len(lk.bodies)} bodies"
        )
        for b in lk.bodies:
            out.append(f"       capsule {_fmt(b.start)} - {_fmt(b.end)} m, radius "
                       f"{b.radius:.4g} m")
    out.append(f"end-effector: {_fmt(robot.ee_offset)} m in the last link's frame")
    com = _centre_of_mass(robot, np.zeros(robot.na))
    out.append(f"total mass {robot.total_mass:.4g} kg; centre of mass at q_a = 0: {_fmt(com)} m"
               " in P")
    if robot.stability_polygon is not None:
        out.append(f"stability: ZMP within the polygon {_fmt(robot.stability_polygon)} m in P")
    else:
        out.append(f"stability: ZMP within the ellipse a = {robot.zmp_a:.4g} m, b = "
                   f"{robot.zmp_b:.4g} m about {_fmt(robot.msp)} m in P")
    out.append(_pairs_line(robot))
    return "\n".join(out)


def _pairs_line(robot) -> str:
    """Which parts are left out of the self-collision check, and whether the file said so."""
    from wmm_gym.geometry.self_pairs import link_names

    names = link_names(robot)
    adjacent = {frozenset(names[j:j + 2]) for j in range(robot.na)}
    pairs = sorted(" - ".join(sorted(p)) for p in robot.disabled_pairs - adjacent)
    how = ("stated" if robot.disabled_pairs_stated else
           "found: in contact over the whole joint range")
    return (f"self-collision: checked between parts neither adjacent nor disabled; disabled "
            f"({how}): {'; '.join(pairs) if pairs else 'none besides the adjacent'}")


def _centre_of_mass(robot, qa: np.ndarray) -> np.ndarray:
    """The whole robot's centre of mass (3,) in P at arm configuration ``qa``."""
    from wmm_gym.model.kinematics import arm_frames

    R, p = arm_frames(robot, qa)
    m = [robot.platform_mass, 2 * robot.wheel_mass]
    c = [np.asarray(robot.platform_com), np.array([0.0, 0.0, robot.wheel_radius])]
    for j, lk in enumerate(robot.links):
        m.append(lk.mass)
        c.append(p[j] + R[j] @ lk.com)
    m = np.array(m)
    return (m[:, None] * np.array(c)).sum(axis=0) / m.sum()


def configuration(robot, text: str) -> np.ndarray:
    """``x,y,theta,qa..`` in the file units (m, m, deg, deg or m) -> SI (3 + na,)."""
    try:
        vals = np.array([float(v) for v in text.replace(",", " ").split()])
    except ValueError:
        vals = np.zeros(0)
    if len(vals) != robot.nq or not np.all(np.isfinite(vals)):
        raise UserError(f"--config {text!r}: expected {robot.nq} numbers x, y (m), theta (deg), "
                        + ", ".join(f"{lk.name} ({'deg' if lk.kind == 'revolute' else 'm'})"
                                    for lk in robot.links))
    q = vals.copy()
    q[2] = np.deg2rad(vals[2])
    for j, lk in enumerate(robot.links):
        if lk.kind == "revolute":
            q[3 + j] = np.deg2rad(vals[3 + j])
        if not lk.q_min - 1e-9 <= q[3 + j] <= lk.q_max + 1e-9:
            raise UserError(f"--config: {lk.name} = {vals[3 + j]:g} is outside its bounds")
    return q


def body_segments(robot, q: np.ndarray) -> list[tuple[np.ndarray, np.ndarray, float, str]]:
    """World (start, end, radius, owner) of every collision body at configuration q."""
    from wmm_gym.model.kinematics import rot_z, world_frames

    R, p = world_frames(robot, q)
    W = rot_z(q[2])
    o = np.array([q[0], q[1], 0.0])
    out = [(o + W @ b.start, o + W @ b.end, b.radius, "platform") for b in robot.platform_bodies]
    for j, lk in enumerate(robot.links):
        for b in lk.bodies:
            out.append((p[j] + R[j] @ b.start, p[j] + R[j] @ b.end, b.radius, lk.name))
    return out


def draw(robot, q: np.ndarray, out: Path) -> Path:
    """A side view (x-z in P's axes) and a top view (x-y in W) of the robot at q."""
    from experiments.solution_io import use_agg

    use_agg()
    import matplotlib.pyplot as plt
    from matplotlib.patches import Polygon

    from wmm_gym.model.kinematics import ee_state, rot_z

    W = rot_z(q[2])
    o = np.array([q[0], q[1], 0.0])
    fig, (side, top) = plt.subplots(1, 2, figsize=(11, 5))
    foot = np.column_stack([robot.footprint, np.zeros(len(robot.footprint))])
    h0, h1 = robot.platform_height
    xs = robot.footprint[:, 0]
    side.add_patch(plt.Rectangle((xs.min(), h0), xs.max() - xs.min(), h1 - h0, color="0.8"))
    top.add_patch(Polygon((foot @ W.T + o)[:, :2], closed=True, color="0.8"))
    if robot.stability_polygon is not None:
        st = np.column_stack([robot.stability_polygon, np.zeros(len(robot.stability_polygon))])
    else:  # the ellipse about the MSP
        a = np.linspace(0.0, 2 * np.pi, 73)
        st = np.column_stack([robot.msp[0] + robot.zmp_a * np.cos(a),
                              robot.msp[1] + robot.zmp_b * np.sin(a), np.zeros(73)])
    top.add_patch(Polygon((st @ W.T + o)[:, :2], closed=True, fill=False, ls="--", color="C2",
                          label="stability region"))
    for k, y in enumerate((-robot.half_track, robot.half_track)):
        c = o + W @ np.array([0.0, y, robot.wheel_radius])
        side.add_patch(plt.Circle((0.0, robot.wheel_radius), robot.wheel_radius, fill=False,
                                  color="k", label="wheel" if k == 0 else None))
        top.plot(*c[:2], "ks")
    owners = {}
    for a, b, r, owner in body_segments(robot, q):
        color = owners.setdefault(owner, f"C{len(owners) % 10}")
        la, lb = W.T @ (a - o), W.T @ (b - o)  # back in P's axes for the side view
        for ax, (u, v) in ((side, (la[[0, 2]], lb[[0, 2]])), (top, (a[:2], b[:2]))):
            ax.plot([u[0], v[0]], [u[1], v[1]], color=color, lw=2)
            for c in (u, v):
                ax.add_patch(plt.Circle(c, r, color=color, alpha=0.25))
    ee = ee_state(robot, q)
    ee_P = W.T @ (np.array([ee[0], ee[1], ee[2]]) - o)
    side.plot(ee_P[0], ee_P[2], "r*", ms=12, label="end-effector")
    top.plot(ee[0], ee[1], "r*", ms=12)
    side.axhline(0.0, color="k", lw=0.8)
    side.set(xlabel="x in P (m)", ylabel="z (m)", title=f"{robot.name}: side view (P's x-z)")
    top.set(xlabel="x (m)", ylabel="y (m)", title=f"{robot.name}: top view")
    for ax in (side, top):
        ax.set_aspect("equal")
        ax.autoscale_view()
        ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def write_urdf(robot, out: Path) -> tuple[Path, Path]:
    """``out`` (URDF) and ``out`` with ``.toml`` (the robot file that loads it)."""
    from experiments.solution_io import atomic_write
    from wmm_gym.model.urdf_write import robot_urdf

    text, table = robot_urdf(robot, out.name)
    sidecar = out.with_suffix(".toml")
    atomic_write(out, text.encode())
    atomic_write(sidecar, toml_text(table).encode())
    return out, sidecar


def toml_text(table: dict) -> str:
    """A flat table of strings, numbers, lists and inline tables as TOML."""
    import json

    def value(v) -> str:
        if isinstance(v, str):
            return json.dumps(v)
        if isinstance(v, dict):
            return "{ " + ", ".join(f"{k} = {value(x)}" for k, x in v.items()) + " }"
        if isinstance(v, (list, tuple)):
            return "[" + ", ".join(value(x) for x in v) + "]"
        return repr(float(v))

    return "".join(f"{k} = {value(v)}\n" for k, v in table.items())


def cmd_robot(args: argparse.Namespace) -> int:
    robot = load(args)
    print(describe(robot))
    if args.config is not None or args.out is not None:
        if args.out is None:
            raise UserError("--config draws the robot: give --out FILE too")
        q = configuration(robot, args.config) if args.config else np.r_[0.0, 0.0, 0.0, [
            min(max(0.0, lk.q_min), lk.q_max) for lk in robot.links]]
        with user_input(f"--out {str(args.out)!r}"):
            print(f"drawing: {draw(robot, q, args.out)}")
    if args.urdf is not None:
        with user_input(f"--urdf {str(args.urdf)!r}"):
            urdf, sidecar = write_urdf(robot, args.urdf)
        print(f"URDF: {urdf}; robot file: {sidecar} (robot = \"{sidecar}\" in a problem file)")
    return 0


COMMANDS = {"robot": cmd_robot}
