"""URDF reading: collision shapes become capsules that contain them (trimesh's meshes of the
shapes as the oracle), meshes get a bounding capsule, and the table's overrides apply."""

from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh

from tests.model.urdf_samples import PARTS, TABLE, urdf_text, write
from wmm_gym.model.robot import rpy_matrix
from wmm_gym.model.urdf import load_urdf
from wmm_gym.model.urdf_shapes import capsule_volume, capsules
from wmm_gym.model.urdf_xml import Shape, matrix_rpy, transform


def distance_to_capsules(points, caps):
    """(n,) distance of each point to the union of capsules, minus their radii (<= 0 inside)."""
    out = np.full(len(points), np.inf)
    for a, b, r in caps:
        d = b - a
        t = np.clip(((points - a) @ d) / max(d @ d, 1e-300), 0.0, 1.0)
        out = np.minimum(out, np.linalg.norm(points - (a + t[:, None] * d), axis=1) - r)
    return out


def random_pose(rng):
    return transform(rpy_matrix(rng.uniform(-np.pi, np.pi, 3)), rng.uniform(-1, 1, 3))


@pytest.mark.parametrize(
    "kind, size, mesh",
    [
        ("box", (0.6, 0.2, 0.1), lambda s: trimesh.creation.box(extents=s)),
        ("box", (0.7, 0.5, 0.05), lambda s: trimesh.creation.box(extents=s)),
        ("box", (0.1, 0.1, 0.1), lambda s: trimesh.creation.box(extents=s)),
        ("cylinder", (0.1, 0.5), lambda s: trimesh.creation.cylinder(s[0], s[1], sections=256)),
        ("cylinder", (0.1, 0.04), lambda s: trimesh.creation.cylinder(s[0], s[1], sections=256)),
        ("sphere", (0.07,), lambda s: trimesh.creation.icosphere(4, s[0])),
        ("capsule", (0.05, 0.3), lambda s: trimesh.creation.capsule(s[1], s[0])),
    ],
)
def test_capsules_contain_the_shape(kind, size, mesh):
    rng = np.random.default_rng(3)
    m = mesh(size)
    pts = np.vstack([m.vertices, trimesh.sample.sample_surface(m, 4000, seed=1)[0]])
    for _ in range(3):
        T, S = random_pose(rng), random_pose(rng)
        shape = Shape(kind, S, tuple(size))
        caps = capsules(shape, T)
        world = pts @ (T @ S)[:3, :3].T + (T @ S)[:3, 3]
        assert distance_to_capsules(world, caps).max() <= 1e-9
        # and not much larger than the shape: a capsule around a box or a flat disc is
        # larger, but within a factor the slabs keep small
        total = sum(map(capsule_volume, caps))
        assert total <= 6.0 * max(m.volume, 1e-12)


def test_a_mesh_gets_a_bounding_capsule(tmp_path):
    rng = np.random.default_rng(5)
    m = trimesh.creation.cylinder(0.04, 0.3, sections=64)
    m.apply_transform(random_pose(rng))  # the mesh off its own origin, turned
    (tmp_path / "meshes").mkdir()
    m.export(tmp_path / "meshes" / "forearm.stl")
    arm = PARTS["arm"].replace(
        '<capsule radius="0.02" length="0.1"/>',
        '<mesh filename="package://tiny/meshes/forearm.stl" scale="0.5 0.5 0.5"/>',
    )
    pkg = tmp_path / "tiny"
    (pkg / "urdf").mkdir(parents=True)
    (pkg / "meshes").mkdir()
    m.export(pkg / "meshes" / "forearm.stl")
    robot = load_urdf(write(pkg / "urdf", urdf_text(arm=arm)), **TABLE)
    (body,) = robot.links[1].bodies
    verts = np.asarray(m.vertices) * 0.5  # the slider link's frame is the joint's
    caps = [(body.start, body.end, body.radius)]
    assert distance_to_capsules(verts, caps).max() <= 1e-9
    assert body.radius <= 0.5 * 0.04 * 1.01 + 1e-9  # the fit found the cylinder's axis
    rel = arm.replace("package://tiny/meshes/forearm.stl", "meshes/forearm.stl")
    robot = load_urdf(write(tmp_path, urdf_text(arm=rel)), **TABLE)
    assert robot.links[1].bodies[0].radius == pytest.approx(body.radius, rel=1e-12)


def test_rpy_round_trip():
    rng = np.random.default_rng(0)
    for rpy in rng.uniform(-3, 3, (50, 3)):
        R = rpy_matrix(rpy)
        assert np.allclose(rpy_matrix(matrix_rpy(R)), R, atol=1e-14)


def test_overrides(tmp_path):
    path = write(tmp_path, urdf_text())
    base = load_urdf(path, **TABLE)
    assert base.links[0].q_min == -2.0 and base.links[1].q_max == 0.2  # from <limit>
    assert base.links[0].qd_max == 2.0 and base.links[1].tau_max == 100.0
    robot = load_urdf(
        path,
        **TABLE,
        joint_limits={"shoulder": [-90, 45], "slide": [0.05, 0.1]},
        tau_max={"shoulder": 12.0, "right_wheel_joint": 4.0},
        velocity_max={"slide": 0.2},
        wheel_radius=0.09,
        half_track=0.2,
        footprint=[[-0.3, -0.3], [0.3, -0.3], [0.3, 0.3], [-0.3, 0.3]],
        platform_height=[0.0, 0.4],
        bodies={"upper": [{"start": [0, 0, 0], "end": [0, 0, 0.3], "radius": 0.04}]},
        disabled_pairs=[["base_link", "slider"], ["caster_front", "tool"]],
        name="tiny-2",
        stability={"polygon": [[0.1, 0.1], [-0.1, 0.1], [-0.1, -0.1], [0.1, -0.1]]},
    )
    assert robot.name == "tiny-2"
    assert robot.stability_polygon.tolist() == [[0.1, 0.1], [-0.1, 0.1], [-0.1, -0.1],
                                                [0.1, -0.1]]
    assert robot.links[0].q_min == pytest.approx(-math.pi / 2) and robot.links[0].q_max == (
        pytest.approx(math.pi / 4)
    )
    assert (robot.links[1].q_min, robot.links[1].q_max) == (0.05, 0.1)  # metres
    assert robot.links[0].tau_max == 12.0 and robot.wheel_tau_max == 4.0
    assert robot.links[1].qd_max == 0.2
    assert (robot.wheel_radius, robot.half_track) == (0.09, 0.2)
    assert robot.platform_height == (0.0, 0.4) and len(robot.footprint) == 4
    (b,) = robot.links[0].bodies
    assert np.allclose(b.end, [0, 0, 0.3]) and b.radius == 0.04
    # links fixed to a part go by that part's name: the base and casters by "platform"
    assert robot.disabled_pairs == frozenset({frozenset({"platform", "slider"})})


def test_continuous_joints_default_to_a_turn(tmp_path):
    arm = PARTS["arm"].replace('type="revolute"', 'type="continuous"').replace(
        'lower="-2" upper="2" ', ""
    )
    robot = load_urdf(write(tmp_path, urdf_text(arm=arm)), **TABLE)
    assert (robot.links[0].q_min, robot.links[0].q_max) == (-math.pi, math.pi)
    assert robot.links[0].kind == "revolute"


def test_platform_frame_and_support_polygon(tmp_path):
    """P lies on the floor below the axle's midpoint (the wheels' 0.08 m below the base
    frame), the stability region is the hull of the wheel and caster contacts."""
    robot = load_urdf(write(tmp_path, urdf_text()), **TABLE)
    assert robot.links[0].origin_p == pytest.approx([0.1, 0.0, 0.15 + 0.08])
    assert robot.wheel_radius == 0.08 and robot.half_track == pytest.approx(0.18)
    poly = {tuple(np.round(v, 12)) for v in robot.stability_polygon}
    assert poly == {(0.2, 0.0), (-0.2, 0.0), (0.0, 0.2), (0.0, -0.2)}
    assert robot.platform_height == (0.0, pytest.approx(0.23))
    assert robot.platform_bodies == ()  # the casters lie inside the footprint prism


def test_a_chain_joint_locked_becomes_fixed(tmp_path):
    """The slider locked at 0.1 m: one arm joint left, the tool 0.1 m further along the
    slide's tilted axis, the slider's mass on the upper link."""
    path = write(tmp_path, urdf_text())
    free = load_urdf(path, **TABLE)
    locked = load_urdf(path, **TABLE, locked={"slide": 0.1})
    assert locked.joint_names == ("shoulder",)
    assert locked.links[0].mass == pytest.approx(free.links[0].mass + free.links[1].mass)
    R = free.links[1].origin_R
    expected = free.links[1].origin_p + R @ (free.links[1].axis * 0.1 + free.ee_offset)
    np.testing.assert_allclose(locked.ee_offset, expected, atol=1e-15)


def test_disabled_pairs_from_an_srdf(tmp_path):
    path = write(tmp_path, urdf_text())
    srdf = tmp_path / "tiny.srdf"
    srdf.write_text('<?xml version="1.0"?>\n<robot name="tiny">\n'
                    '  <disable_collisions link1="caster_rear" link2="slider" reason="Never"/>\n'
                    "</robot>\n")
    robot = load_urdf(path, **TABLE, srdf=str(srdf))
    assert robot.disabled_pairs == frozenset({frozenset({"platform", "slider"})})
    srdf.write_text('<!DOCTYPE r [<!ENTITY e "x">]><robot>&e;</robot>')
    with pytest.raises(ValueError, match="tiny.srdf: declares the entity 'e'"):
        load_urdf(path, **TABLE, srdf=str(srdf))
