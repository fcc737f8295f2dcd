"""Robot files with physically senseless values are refused at load.

Oracles: the inertia of a random cloud of point masses (a real rigid body, so every such tensor
must load) and diagonal tensors breaking the triangle inequality (none of which may load).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from wmm_gym import FileFormatError
from wmm_gym.model.robot import ROBOTS_DIR, load_robot

WMM2 = (ROBOTS_DIR / "wmm2.toml").read_text()
WMM3 = (ROBOTS_DIR / "wmm3.toml").read_text()
LINK2_INERTIA = "inertia = { ixx = 0.003, iyy = 0.020, izz = 0.020 }"


def edit(text: str, old: str, new: str) -> str:
    assert old in text
    return text.replace(old, new, 1)


def refused(tmp_path: Path, text: str, *needles: str) -> str:
    path = tmp_path / "robot.toml"
    path.write_text(text)
    with pytest.raises(FileFormatError) as info:
        load_robot(path)
    msg = str(info.value)
    assert msg.startswith(f"{path}: ") and "\n" not in msg, msg
    for needle in needles:
        assert needle in msg, (needle, msg)
    return msg


@pytest.mark.parametrize(
    ("old", "new", "field", "accepted"),
    [
        ("half_track = 0.25", "half_track = 1e-300", "wheels.half_track", "[0.01, 5.0]"),
        ("half_track = 0.25", "half_track = 1e9", "wheels.half_track", "[0.01, 5.0]"),
        ("radius = 0.15", "radius = 0.0", "wheels.radius", "[0.01, 2.0]"),
        ("tau_max = 12.0", "tau_max = 1e308", "wheels.tau_max", "[0.001, 1000000.0]"),
        ("tau_max = 8.0", "tau_max = 2e6", "arm.links[0].tau_max", "[0.001, 1000000.0]"),
        ("mass = 45.0", "mass = 0.0", "platform.mass", "[0.001, 100000.0]"),
        ("mass = 45.0", "mass = 1e300", "platform.mass", "[0.001, 100000.0]"),
        ("mass = 15.0", "mass = 1e-9", "arm.links[0].mass", "[0.001, 100000.0]"),
        ("mass = 3.0", "mass = -1.0", "wheels.mass", "[0.0, 100000.0]"),
        ("a = 0.25", "a = 1e-12", "stability.a", "[0.001, 10.0]"),
        ("d = 0.10", "d = 1e6", "arm.links[0].d", "[-100.0, 100.0]"),
        ("izz = 3.00", "izz = 1e9", "platform.inertia.izz", "[0.0, 100000.0]"),
        ("spin_inertia = 0.10", "spin_inertia = 0.5", "wheels.spin_inertia", "triangle"),
    ],
)
def test_senseless_values_are_refused_with_the_accepted_range(old, new, field, accepted, tmp_path):
    msg = refused(tmp_path, edit(WMM2, old, new), f"field '{field}'", accepted)
    value = float(new.split(" = ")[1])
    echoed = {f"is {value!r};", f"is {value:g};"}  # the value is echoed, as read
    assert any(e in msg for e in echoed), msg


def test_a_shipped_robot_with_the_tiny_half_track_used_to_break_the_dynamics(tmp_path):
    refused(tmp_path, edit(WMM2, "half_track = 0.25", "half_track = 1e-300"), "1e-300")


def test_the_triangle_inequality_is_required_of_a_spatial_link(tmp_path):
    bad = edit(WMM3, LINK2_INERTIA, "inertia = { ixx = 0.003, iyy = 0.020, izz = 0.05 }")
    refused(tmp_path, bad, "field 'arm.links[1].inertia'", "triangle inequality")


def test_izz_alone_is_accepted_only_for_a_link_that_only_yaws(tmp_path):
    # wmm3's link 2 pitches (alpha = -90 deg): its x and y moments matter
    bad = edit(WMM3, LINK2_INERTIA, "inertia = { ixx = 0.0, iyy = 0.0, izz = 0.02 }")
    refused(tmp_path, bad, "field 'arm.links[1].inertia'", "only yaws")
    for name in ("wmm1", "wmm2", "wmm3"):  # the shipped planar convention still loads
        load_robot(name)


def test_a_tensor_that_is_not_positive_semidefinite_is_refused(tmp_path):
    bad = edit(WMM3, LINK2_INERTIA, "inertia = { ixx = 0.01, iyy = 0.01, izz = 0.01, ixy = 0.5 }")
    refused(tmp_path, bad, "positive semi-definite")


def _inertia_line(I: np.ndarray) -> str:
    I = np.asarray(I, dtype=float).tolist()
    return (
        f"inertia = {{ ixx = {I[0][0]!r}, iyy = {I[1][1]!r}, izz = {I[2][2]!r}, "
        f"ixy = {I[0][1]!r}, ixz = {I[0][2]!r}, iyz = {I[1][2]!r} }}"
    )


@settings(
    max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 6))
def test_every_rigid_body_loads(seed, n, tmp_path):
    """The inertia about the centre of mass of n random point masses (a rigid body) loads."""
    rng = np.random.default_rng(seed)
    m = rng.uniform(0.1, 5.0, n)
    x = rng.uniform(-0.3, 0.3, (n, 3))
    x -= (m[:, None] * x).sum(0) / m.sum()
    I = sum(mi * (xi @ xi * np.eye(3) - np.outer(xi, xi)) for mi, xi in zip(m, x, strict=True))
    path = tmp_path / "robot.toml"
    path.write_text(edit(WMM3, LINK2_INERTIA, _inertia_line(I)))
    np.testing.assert_allclose(load_robot(path).links[1].inertia, I, rtol=1e-15, atol=0)


@settings(
    max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    a=st.floats(1e-4, 1.0),
    b=st.floats(1e-4, 1.0),
    excess=st.floats(1e-3, 1.0),
    axis=st.integers(0, 2),
)
def test_no_tensor_breaking_the_triangle_inequality_loads(a, b, excess, axis, tmp_path):
    moments = [a, b]
    moments.insert(axis, (a + b) * (1 + excess))
    refused(tmp_path, edit(WMM3, LINK2_INERTIA, _inertia_line(np.diag(moments))), "triangle")
