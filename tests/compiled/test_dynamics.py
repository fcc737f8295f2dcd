"""The compiled dynamics kernel against the reference numpy path (itself checked against
Pinocchio in tests/model): every field of the coefficients, on the shipped robots and on random
general robots (revolute and prismatic joints of any origin and axis, full inertia tensors)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from tests.model.general_robots import panda_on_lift, random_robot
from wmm_gym.compiled import dynamics as compiled
from wmm_gym.model import dynamics, load_robot
from wmm_gym.model.robot import RobotModel

SHIPPED = [load_robot(name) for name in ("wmm1", "wmm2", "wmm3", "mm7")]
GENERAL = [random_robot(np.random.default_rng(200 + na), na) for na in (1, 3, 5, 7)]
ROBOTS = [*SHIPPED, *GENERAL, panda_on_lift()]


@pytest.fixture(autouse=True)
def cache_home(tmp_path, monkeypatch):
    """A private, empty cache folder for generated code, and generation not due: the
    interpreter runs unless a test makes generation due."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    monkeypatch.setattr(compiled, "GENERATE_AFTER", np.inf)
    monkeypatch.setattr(compiled, "_ROBOTS", {})
    return tmp_path


def profile(robot: RobotModel, B: int, S: int, seed: int = 0) -> list[np.ndarray]:
    """Random (q, q_xi, q_xixi) (B, S, 3 + na): angles over several turns, rates of order 1."""
    rng = np.random.default_rng(seed)
    q = rng.uniform(-4.0, 4.0, (B, S, robot.nq))
    return [q, rng.normal(0.0, 1.0, q.shape), rng.normal(0.0, 3.0, q.shape)]


def assert_same(ref: dynamics.DynamicsCoefficients, out: dynamics.DynamicsCoefficients) -> None:
    """Every array field within 1e-12 relative (to the field's largest value), and the same
    region (ellipse half-axes or polygon edges)."""
    for f in dataclasses.fields(ref):
        r, c = getattr(ref, f.name), getattr(out, f.name)
        if isinstance(r, np.ndarray):
            assert c.shape == r.shape, f.name
            scale = max(float(np.max(np.abs(r), initial=0.0)), 1e-300)
            np.testing.assert_allclose(c, r, rtol=1e-12, atol=1e-12 * scale, err_msg=f.name)
        elif r is None or isinstance(r, float):
            assert c == r, f.name
        else:  # polygon edges
            for g in dataclasses.fields(r):
                np.testing.assert_array_equal(getattr(c, g.name), getattr(r, g.name))


@pytest.mark.parametrize("robot", ROBOTS, ids=lambda r: f"{r.name}-{r.na}")
def test_compiled_coefficients_equal_the_reference(robot):
    # several blocks of the kernel and a partial one: B S > 256 and not a multiple of it
    args = profile(robot, 3, 211)
    assert_same(dynamics.coefficients(robot, *args), compiled.coefficients(robot, *args))


def test_polygon_region_terms_are_compiled():
    mm7 = SHIPPED[-1]
    out = compiled.coefficients(mm7, *profile(mm7, 1, 7))
    assert out.edges is not None and out.G0.shape == (1, 7, out.edges.h.size)


def test_single_sample_and_empty_batch():
    robot = SHIPPED[2]
    for B, S in ((1, 1), (0, 5)):
        args = profile(robot, B, S, seed=1)
        assert_same(dynamics.coefficients(robot, *args), compiled.coefficients(robot, *args))


def test_strided_and_integer_inputs():
    """Views the evaluator passes (rows of a larger array) and non-float inputs."""
    robot = SHIPPED[1]
    q, q1, q2 = profile(robot, 2, 40, seed=2)
    views = [a[:, ::3] for a in (q, q1, q2)]
    assert_same(dynamics.coefficients(robot, *views), compiled.coefficients(robot, *views))
    ints = [np.round(a).astype(int) for a in (q, q1, q2)]
    assert_same(dynamics.coefficients(robot, *ints), compiled.coefficients(robot, *ints))


@pytest.mark.parametrize("where", [(0, 0, 0), (1, 17, 4)])
def test_bad_inputs_raise_as_the_reference(where):
    robot = SHIPPED[2]
    q, q1, q2 = profile(robot, 2, 30, seed=3)
    q1[where] = np.nan
    with pytest.raises(ValueError, match=r"q_xi contains NaN or inf \(first at index"):
        dynamics.coefficients(robot, q, q1, q2)
    with pytest.raises(ValueError, match=r"q_xi contains NaN or inf \(first at index"):
        compiled.coefficients(robot, q, q1, q2)
    with pytest.raises(ValueError, match=r"expected \(B, S, 3 \+ na\)"):
        compiled.coefficients(robot, q[..., :-1], q1[..., :-1], q2[..., :-1])
    with pytest.raises(ValueError, match="but q has"):
        compiled.coefficients(robot, q, q1[:, :5], q2)


@pytest.mark.parametrize("robot", [SHIPPED[0], pytest.param(
    random_robot(np.random.default_rng(7), 2), marks=pytest.mark.slow)], ids=lambda r: r.name)
# (a general robot's program is larger and compiles for longer)  # fmt: skip
def test_generated_code_gives_the_interpreters_bits(robot, cache_home, monkeypatch):
    """Generated (compiled once per robot, then found in the cache folder) equals the
    interpreter bit for bit."""
    args = profile(robot, 2, 150, seed=4)
    interpreted = compiled.coefficients(robot, *args)
    assert compiled._compiled(robot).run is None  # no compilation cached: interpreted
    monkeypatch.setattr(compiled, "GENERATE_AFTER", 0.0)  # due: generated and compiled now
    generated = compiled.coefficients(robot, *args)
    assert compiled._compiled(robot).run is not None
    for f in dataclasses.fields(generated):
        g, i = getattr(generated, f.name), getattr(interpreted, f.name)
        if isinstance(g, np.ndarray):
            np.testing.assert_array_equal(g, i, err_msg=f.name)
    assert_same(dynamics.coefficients(robot, *args), generated)
    assert list((cache_home / "wmm-gym" / "compiled").glob("wmm_gym_generated_*.py"))
    with pytest.raises(ValueError, match="q_xi contains NaN"):
        bad = [a.copy() for a in args]
        bad[1][1, 3, 0] = np.inf
        compiled.coefficients(robot, *bad)
    monkeypatch.setattr(compiled, "GENERATE_AFTER", np.inf)
    monkeypatch.setattr(compiled, "_ROBOTS", {})  # a new process, as it were
    compiled.coefficients(robot, *args)
    assert compiled._compiled(robot).run is not None  # cached: generated at once


def test_unwritable_cache_folder_keeps_the_interpreter(tmp_path, monkeypatch):
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    monkeypatch.setenv("XDG_CACHE_HOME", str(blocker))  # cache_folder() under a file
    monkeypatch.setattr(compiled, "GENERATE_AFTER", 0.0)
    robot = SHIPPED[1]
    args = profile(robot, 1, 20, seed=5)
    for _ in range(2):
        assert_same(dynamics.coefficients(robot, *args), compiled.coefficients(robot, *args))
    assert compiled._compiled(robot).run is None and compiled._compiled(robot).source is None
