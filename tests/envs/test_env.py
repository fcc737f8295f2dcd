"""Tests of the Gymnasium environments (wmm_gym.envs.env, wmm_gym.envs.vector_env, registration,
wmm_gym.tasks.sampler): API checkers on every registered id, the observation against the
problem, rewards against the evaluator, determinism, random and extreme actions, and the
vector environment against Gymnasium's own SyncVectorEnv of single environments."""

from __future__ import annotations

import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
import shapely
from gymnasium.utils.env_checker import check_env
from gymnasium.vector import AutoresetMode, SyncVectorEnv
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from shapely.geometry import Point, Polygon

import wmm_gym
from wmm_gym.envs.env import WMMEnv
from wmm_gym.envs.registration import BASE_ID, problem_env_id, register_envs
from wmm_gym.envs.task import MAX_VERTICES, encode_task, observation_fields, sample_task
from wmm_gym.envs.vector_env import WMMVectorEnv
from wmm_gym.rpa.evaluator import Evaluator
from wmm_gym.tasks import available_problems, load_problem
from wmm_gym.tasks.loader import PROBLEMS_DIR
from wmm_gym.tasks.sampler import TaskSampler

_ENVS: dict[str, WMMEnv] = {}


def env_of(problem: str) -> WMMEnv:
    """A cached single environment (building one costs an evaluator)."""
    if problem not in _ENVS:
        _ENVS[problem] = WMMEnv(problem)
    return _ENVS[problem]


# -- registration ------------------------------------------------------------------------------
def test_env_ids_are_the_base_id_and_one_per_shipped_problem():
    assert wmm_gym.ENV_IDS[0] == BASE_ID == "RPA-WMM-v0"
    assert wmm_gym.ENV_IDS[1:] == tuple(problem_env_id(p) for p in available_problems())
    assert "RPA-WMM-p2-v0" in wmm_gym.ENV_IDS
    for env_id in wmm_gym.ENV_IDS:
        spec = gym.spec(env_id)
        assert spec.entry_point == "wmm_gym.envs.env:WMMEnv"
        assert spec.vector_entry_point == "wmm_gym.envs.vector_env:WMMVectorEnv"


def test_registration_is_idempotent():
    before = {i: gym.spec(i) for i in wmm_gym.ENV_IDS}
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # re-registering an id would warn
        assert register_envs() == wmm_gym.ENV_IDS
    assert all(gym.spec(i) is before[i] for i in wmm_gym.ENV_IDS)


def test_make_by_module_id_without_import_and_import_stays_light():
    code = (
        "import sys, gymnasium as gym\n"
        "env = gym.make('wmm_gym:RPA-WMM-v0', problem='p1')\n"
        "obs, info = env.reset(seed=0)\n"
        "assert info['problem_id'] == 'p1', info\n"
        "heavy = [m for m in ('torch', 'stable_baselines3', 'matplotlib') if m in sys.modules]\n"
        "assert not heavy, heavy\n"
        "print('ok', obs.shape)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith("ok")


def test_problem_keyword_takes_an_id_a_path_and_a_problem():
    by_id = gym.make("RPA-WMM-v0", problem="p1").unwrapped
    by_path = gym.make("RPA-WMM-v0", problem=str(PROBLEMS_DIR / "p1.toml")).unwrapped
    by_problem = gym.make("RPA-WMM-v0", problem=load_problem("p1")).unwrapped
    bound = gym.make("RPA-WMM-p1-v0").unwrapped
    default = gym.make("RPA-WMM-v0").unwrapped
    for env in (by_path, by_problem, bound):
        assert env.problem.id == "p1"
        np.testing.assert_array_equal(env.reset(seed=0)[0], by_id.reset(seed=0)[0])
    assert default.problem.id == "p2"


QUICK_ENVS = {"RPA-WMM-v0", "RPA-WMM-p3-et-v0", "RPA-WMM-p5a-v0", "RPA-WMM-p7-carry-v0"}
"""Environments the default run checks: the default task, a weighted cost, an end-effector goal
and a payload; the others (the 8-joint robot's too) run with ``-m slow``."""


@pytest.mark.parametrize(
    "env_id",
    [e if e in QUICK_ENVS else pytest.param(e, marks=pytest.mark.slow) for e in wmm_gym.ENV_IDS],
)
def test_gymnasium_and_sb3_env_checkers_pass(env_id):
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = gym.make(env_id)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
        sb3_check_env(env.unwrapped)
    assert [str(w.message) for w in caught] == []


# -- observation -------------------------------------------------------------------------------
def test_observation_encodes_p2_as_documented():
    p = load_problem("p2")  # floor 8 x 7: centre (4, 3.5), L = 4
    obs = encode_task(p).astype(float)
    f = observation_fields(p.robot)
    env = env_of("p2")
    par = env.unwrapped.evaluator.parametrisation
    full = observation_fields(p.robot, nodes=par.np_, dim=par.dim)
    assert obs.shape == (f["obstacles"].stop,)
    assert env.observation_space.shape == (full["initial_guess"].stop,)
    np.testing.assert_array_equal(env.unwrapped.task.observation[: obs.size], obs)
    np.testing.assert_allclose(obs[f["floor"]], [8 / 20, 7 / 20], atol=1e-7)
    np.testing.assert_allclose(obs[f["start_xy"]], [(1.0 - 4) / 4, (0.7 - 3.5) / 4], atol=1e-7)
    np.testing.assert_allclose(obs[f["start_heading"]], [1, 0], atol=1e-7)
    np.testing.assert_allclose(obs[f["start_qa"]], [0, -90 / 135], atol=1e-6)
    np.testing.assert_allclose(obs[f["goal_xy"]], [(7.2 - 4) / 4, (4.5 - 3.5) / 4], atol=1e-7)
    assert obs[f["goal_is_ee"]][0] == 0 and not obs[f["goal_free"]].any()
    np.testing.assert_allclose(obs[f["qa_bounds"]], [-1, -1, 1, 1], atol=1e-6)
    np.testing.assert_allclose(obs[f["torque_bounds"]], [-1] * 4 + [1] * 4, atol=1e-7)
    np.testing.assert_allclose(obs[f["velocity_bounds"]], [-1] * 4 + [1] * 4)  # unbounded
    assert obs[f["stability"]][0] == 0 and obs[f["cost_alpha_beta"]].tolist() == [0, 0]
    slots = obs[f["obstacles"]].reshape(8, 7 + 2 * MAX_VERTICES)
    square, circle = slots[0], slots[1]
    assert square[:2].tolist() == [1, 0] and circle[:2].tolist() == [1, 1]
    np.testing.assert_allclose(square[2:4], [(6.25 - 4) / 4, (1.75 - 3.5) / 4], atol=1e-6)
    np.testing.assert_allclose(circle[2:5], [0, 0.5 / 4, 0.5 / 4], atol=1e-6)
    np.testing.assert_allclose(
        square[7:15], ([4.5, 0, 8, 0, 8, 3.5, 4.5, 3.5] - np.tile([4, 3.5], 4)) / 4, atol=1e-6
    )
    assert not slots[2:].any()


def test_observation_marks_mpp_goals_stability_and_et_bound():
    f = observation_fields(load_problem("p5b").robot)
    obs = encode_task(load_problem("p5b"))
    assert obs[f["goal_is_ee"]][0] == 1 and obs[f["stability"]][0] == 1
    assert obs[f["goal_free"]].tolist() == [0, 0, 0, 1, 0, 0]  # the yaw is free
    np.testing.assert_allclose(obs[f["goal_ee_z_pitch_roll"]], [0.65 / 2.5, 0, 0], atol=1e-6)
    et = encode_task(load_problem("p3-et"))[f["et_max"]]
    assert et[0] == 1 and 0 < et[1] < 1


def test_obstacle_slots_describe_their_obstacle():
    task = TaskSampler("p4", n_obstacles=(6, 8)).sample(np.random.default_rng(3))
    slots = encode_task(task)[observation_fields(task.robot)["obstacles"]].reshape(8, -1)
    W, H = task.floor
    L = max(W, H) / 2
    kinds = set()
    assert len(task.obstacles) >= 6 and not slots[len(task.obstacles) :].any()
    for ob, slot in zip(task.obstacles, slots, strict=False):
        slot = slot.astype(float)
        verts = slot[7:].reshape(-1, 2) * L + np.array([W, H]) / 2
        assert slot[0] == 1 and slot[1] == (ob.kind == "circle")
        kinds.add(ob.kind)
        if ob.kind == "circle":  # centre and radius exact, vertices on the circle
            np.testing.assert_allclose(slot[2:4] * L + [W / 2, H / 2], ob.center, atol=1e-5)
            assert slot[4] * L == pytest.approx(ob.radius, abs=1e-5)
            np.testing.assert_allclose(
                np.linalg.norm(verts - ob.center, axis=1), ob.radius, atol=1e-5
            )
        else:  # the polygon's own vertices, padded by the last one (float32: 1e-5 m)
            k = len(ob.vertices)
            np.testing.assert_allclose(verts[:k], ob.vertices, atol=1e-5)
            np.testing.assert_allclose(verts[k:], np.repeat(verts[k - 1 : k], 8 - k, 0))
            radius = np.max(np.linalg.norm(ob.vertices - ob.vertices.mean(0), axis=1))
            assert slot[4] * L == pytest.approx(radius, abs=1e-5)
    assert kinds == {"circle", "polygon"}


def test_too_many_obstacles_is_a_clear_error():
    with pytest.raises(ValueError, match="at most max_obstacles=1"):
        WMMEnv("p2", max_obstacles=1)


# -- step --------------------------------------------------------------------------------------
def test_step_rewards_minus_the_evaluators_certified_cost_and_ends_the_episode():
    env = env_of("p2")
    evaluator = Evaluator("p2")
    obs0, _ = env.reset(seed=0)
    X = np.random.default_rng(0).uniform(-1, 1, (4, env.action_space.shape[0]))
    X[0] = evaluator.initial_guess()
    ev = evaluator.certify(X)  # the env reports certified values
    for i, x in enumerate(X):
        obs, reward, terminated, truncated, info = env.step(x.astype(np.float32))
        ref = evaluator.certify(x.astype(np.float32)[None].astype(float))
        assert reward == pytest.approx(-ref.cost[0], rel=1e-12)
        assert reward == pytest.approx(-ev.cost[i], rel=1e-5)
        assert terminated is True and truncated is False
        np.testing.assert_array_equal(obs, obs0)
        assert info["feasible"] == bool(ref.feasible[0])
        assert info["failed"] == ref.failed(0)
        assert info["action_clipped"] is False
        assert set(info["margins"]) == set(info["violations"]) == set(ref.margins)
        if info["feasible"]:
            assert info["T"] == pytest.approx(ref.T[0]) and info["failed"] == []
        else:
            assert info["T"] == np.inf and info["J"] == np.inf and info["failed"]
            assert all(info["violations"][k] > 0 for k in info["failed"])
    assert ev.feasible[0], "the initial guess of p2 is feasible"


def test_actions_outside_the_box_are_clipped_and_reported():
    env = env_of("p2")
    env.reset(seed=0)
    x = env.base.evaluator.initial_guess()
    big = x.copy()
    big[0], big[1] = 7.0, -1e9
    clipped = np.clip(big, -1, 1)
    _, r_big, _, _, info_big = env.step(big)
    _, r_clip, _, _, info_clip = env.step(clipped)
    assert info_big["action_clipped"] is True and info_clip["action_clipped"] is False
    assert r_big == r_clip


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_actions_raise(bad):
    env = env_of("p2")
    env.reset(seed=0)
    a = np.zeros(env.action_space.shape, dtype=np.float32)
    a[3] = bad
    with pytest.raises(ValueError, match="finite"):
        env.step(a)


@pytest.mark.parametrize(
    "bad, words",
    [
        (lambda a: a.astype(complex) + 0.5j, "complex numbers"),
        (lambda a: np.array(["0.25"] * len(a)), "strings"),
        (lambda a: a.astype("datetime64[s]"), "dates"),
        (lambda a: np.array([0.0] * (len(a) - 1) + [None], dtype=object), "Python objects"),
        (lambda a: a.astype(object), "Python objects"),
        (lambda a: a > 0, "booleans"),
    ],
)
def test_actions_that_are_not_real_numbers_are_refused_not_coerced(bad, words):
    """A complex action would lose its imaginary part, a string or date be read as a number:
    each is refused by name, by the single and the vector env alike."""
    env = env_of("p2")
    env.reset(seed=0)
    a = np.zeros(env.action_space.shape)
    with pytest.raises(ValueError, match=f"real numbers.*{words}"):
        env.step(bad(a))
    venv = WMMVectorEnv(2, "p1")
    venv.reset(seed=0)
    A = np.zeros(venv.action_space.shape)
    with pytest.raises(ValueError, match=f"real numbers.*{words}"):
        venv.step(np.stack([bad(r) for r in A]))
    env.step([0.0] * a.shape[0])  # a list of floats (or of ints) is a real action
    env.step(np.zeros(a.shape, dtype=np.int64))


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"max_obstacles": 10**9}, r"max_obstacles must be an integer >= 0 and <= 256"),
        ({"max_obstacles": 2.5}, "max_obstacles must be an integer"),
        ({"render_size": (10**6, 9)}, r"render_size width must be an integer >= 16 and <= 4096"),
        ({"render_size": 640}, r"render_size must be \(width, height\)"),
        ({"render_instants": 10**9}, r"render_instants must be an integer >= 0 and <= 100"),
        ({"family": "p2", "pool_size": 10**9}, r"pool_size must be an integer >= 0 and <= 4096"),
    ],
)
def test_keywords_that_would_reach_gigabytes_are_refused_before_anything_is_built(
    kwargs, message
):
    for make in (lambda: gym.make("RPA-WMM-v0", **kwargs),
                 lambda: gym.make_vec("RPA-WMM-v0", num_envs=2, **kwargs)):  # fmt: skip
        with pytest.raises(ValueError, match=message):
            make()


def test_vector_keywords_are_bounded():
    for kwargs, message in [
        ({"num_envs": 10**9}, r"num_envs must be an integer >= 1 and <= 4096"),
        ({"num_envs": 4, "task_group": 10**9}, r"task_group must be an integer >= 1 and <= 4"),
        ({"num_envs": 2, "workers": 10**6}, r"workers must be an integer >= 0 and <= 64"),
    ]:
        with pytest.raises(ValueError, match=message):
            gym.make_vec("RPA-WMM-v0", problem="p1", **kwargs)


def test_wrong_action_shape_raises():
    env = env_of("p2")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(env.action_space.shape[0] + 1))


_EXTREMES = st.sampled_from([0.0, 1.0, -1.0, 1e300, -1e300, 1e6, -3.5, 2.0, 1.0 + 1e-7])


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_random_and_extreme_actions_never_raise_nor_give_non_finite_rewards(data):
    env = env_of("p4-zmp")  # stability on: every constraint is exercised
    d = env.action_space.shape[0]
    kind = data.draw(st.sampled_from(["uniform", "corner", "extreme", "constant"]))
    if kind == "uniform":
        seed = data.draw(st.integers(0, 2**32 - 1))
        a = np.random.default_rng(seed).uniform(-1, 1, d)
    elif kind == "corner":
        a = np.array(data.draw(st.lists(st.sampled_from([-1.0, 1.0]), min_size=d, max_size=d)))
    elif kind == "extreme":
        a = np.array(data.draw(st.lists(_EXTREMES, min_size=d, max_size=d)))
    else:
        a = np.full(d, data.draw(st.floats(-1e12, 1e12, allow_nan=False)))
    _, reward, terminated, _, info = env.step(a)
    assert np.isfinite(reward) and terminated
    assert info["action_clipped"] == bool(np.any(np.abs(a) > 1))
    assert all(not np.isnan(v) for v in info["margins"].values())


# -- determinism and task randomisation --------------------------------------------------------
def _rollout(env, seed, n=3):
    obs, rewards = [], []
    env.action_space.seed(seed)
    o, _ = env.reset(seed=seed)
    for _ in range(n):
        obs.append(o)
        _, r, _, _, _ = env.step(env.action_space.sample())
        rewards.append(r)
        o, _ = env.reset()
    return np.array(obs), np.array(rewards)


def test_seeded_runs_repeat_with_a_fixed_problem():
    a = _rollout(WMMEnv("p1"), 5)
    b = _rollout(WMMEnv("p1"), 5)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    assert np.all(a[0] == a[0][0])  # a fixed problem: constant observation


def test_seeded_runs_repeat_with_randomized_tasks_and_tasks_vary():
    a = _rollout(WMMEnv("p2", randomize=True), 11)
    b = _rollout(WMMEnv("p2", randomize=True), 11)
    c = _rollout(WMMEnv("p2", randomize=True), 12)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    assert not np.array_equal(a[0][0], a[0][1])  # a new task at every reset
    assert not np.array_equal(a[0], c[0])


def test_sampled_tasks_are_valid_members_of_the_family():
    base = load_problem("p2")
    sampler = TaskSampler(base, n_obstacles=(2, 5), clearance=0.1)
    rng = np.random.default_rng(0)
    d = Evaluator(base).dim
    W, H = base.floor
    floor = shapely.box(0, 0, W, H)
    for _ in range(4):
        task = sample_task(sampler, rng, d)
        p = task.problem
        assert task.evaluator.dim == d and p.robot is base.robot and p.limits is base.limits
        assert 2 <= len(p.obstacles) <= 5 or len(p.obstacles) < 2  # obstacles may be dropped
        for q in (p.start, p.goal.q):
            c, s = np.cos(q[2]), np.sin(q[2])
            foot = Polygon(q[:2] + base.robot.footprint @ np.array([[c, s], [-s, c]]))
            assert floor.contains(foot)
            for ob in p.obstacles:  # shapely oracle: the platform clears every obstacle
                shape = (
                    Point(ob.center).buffer(ob.radius, 256)
                    if ob.kind == "circle"
                    else Polygon(ob.vertices)
                )
                assert foot.distance(shape) >= 0.1 - 1e-3
                assert floor.buffer(1e-9).contains(shape)
        assert np.hypot(*(p.start[:2] - p.goal.q[:2])) >= 0.25 * np.hypot(W, H)


def test_sampler_rejects_bad_settings():
    with pytest.raises(ValueError, match="n_obstacles"):
        TaskSampler("p2", n_obstacles=(3, 9))
    with pytest.raises(ValueError, match="obstacle_radius"):
        TaskSampler("p2", obstacle_radius=(0.5, 4.0))
    with pytest.raises(ValueError, match=r"attempts must be an integer in \[1, 1000\]"):
        TaskSampler("p2", attempts=10**9, min_distance=1e6)
    with pytest.raises(ValueError, match=r"max_obstacles must be in \[0, 256\]"):
        TaskSampler("p2", max_obstacles=10**6)


def test_an_impossible_start_goal_distance_fails_at_once_naming_the_farthest():
    """min_distance beyond the farthest corners of the start and goal regions: every draw would
    be rejected, so the sampler refuses at construction; the farthest distance it names is the
    regions' diagonal, which a distance just inside accepts."""
    from wmm_gym.tasks.families import FamilySampler

    W, H = load_problem("p2").floor
    r = float(np.max(np.linalg.norm(load_problem("p2").robot.footprint, axis=1)))
    diagonal = np.hypot(W - 2 * r, H - 2 * r)  # whole floor kept r from the walls
    with pytest.raises(ValueError, match=f"at most {diagonal:.3g} m") as e:
        TaskSampler("p2", min_distance=1e6, attempts=1000)
    assert "min_distance 1e+06 m" in str(e.value) and "on the" in str(e.value)
    TaskSampler("p2", min_distance=0.99 * diagonal)
    with pytest.raises(ValueError, match=r"at most 1.41 m"):
        FamilySampler("p2", start_region=(1, 1, 2, 2), goal_region=(1, 1, 2, 2), min_distance=2)
    FamilySampler("p2", start_region=(1, 1, 2, 2), goal_region=(1, 1, 2, 2), min_distance=1.4)


# -- vector environment ------------------------------------------------------------------------
def test_make_vec_uses_the_vector_entry_point():
    venv = gym.make_vec(
        "RPA-WMM-v0", num_envs=3, vectorization_mode="vector_entry_point", problem="p1"
    )
    assert isinstance(venv, WMMVectorEnv)
    assert venv.metadata["autoreset_mode"] is AutoresetMode.SAME_STEP
    assert venv.action_space.shape == (3, env_of("p1").action_space.shape[0])
    assert isinstance(gym.make_vec("RPA-WMM-p1-v0", num_envs=2), WMMVectorEnv)


def test_vector_env_matches_sync_vector_env_of_single_envs_in_one_evaluator_call():
    n = 5
    venv = WMMVectorEnv(n, "p2")
    calls = []
    evaluate = venv.base.evaluator.evaluate
    venv.base.evaluator.evaluate = lambda X: calls.append(len(X)) or evaluate(X)
    sync = SyncVectorEnv(
        [lambda: WMMEnv("p2") for _ in range(n)], autoreset_mode=AutoresetMode.SAME_STEP
    )
    o_v, _ = venv.reset(seed=0)
    o_s, _ = sync.reset(seed=0)
    np.testing.assert_array_equal(o_v, o_s)
    rng = np.random.default_rng(1)
    for _ in range(2):
        A = rng.uniform(-1.2, 1.2, venv.action_space.shape).astype(np.float32)
        ov, rv, tv, trv, iv = venv.step(A)
        os_, rs, ts, trs, is_ = sync.step(A)
        np.testing.assert_allclose(rv, rs, rtol=1e-12)  # batched numpy: equal to rounding
        np.testing.assert_array_equal(ov, os_)
        assert tv.all() and ts.all() and not trv.any() and not trs.any()
        for key in ("feasible", "action_clipped"):
            np.testing.assert_array_equal(iv["final_info"][key], is_["final_info"][key])
        for key in ("cost", "T", "J"):
            np.testing.assert_allclose(iv["final_info"][key], is_["final_info"][key], rtol=1e-12)
        for key in ("collision", "torque"):
            np.testing.assert_allclose(
                iv["final_info"]["margins"][key],
                is_["final_info"]["margins"][key],
                rtol=1e-9,
                atol=1e-12,
            )
        assert list(iv["final_info"]["failed"]) == list(is_["final_info"]["failed"])
        for i in range(n):
            np.testing.assert_array_equal(iv["final_obs"][i], is_["final_obs"][i])
    assert calls == [n, n]


def test_randomized_vector_env_copy_i_sees_the_tasks_of_a_single_env_seeded_seed_plus_i():
    n, seed = 3, 7
    venv = WMMVectorEnv(n, "p2", randomize=True)
    obs, _ = venv.reset(seed=seed)
    A = np.random.default_rng(0).uniform(-1, 1, venv.action_space.shape)
    nxt, rewards, _, _, _ = venv.step(A)
    for i in range(n):
        env = WMMEnv("p2", randomize=True)
        o, _ = env.reset(seed=seed + i)
        np.testing.assert_array_equal(obs[i], o)
        _, r, _, _, _ = env.step(A[i])
        assert r == rewards[i]
        np.testing.assert_array_equal(nxt[i], env.reset()[0])
    assert len({venv.tasks[i].problem.id for i in range(n)}) == n


def test_vector_env_rejects_bad_actions_and_sizes():
    venv = WMMVectorEnv(2, "p1")
    venv.reset(seed=0)
    A = np.zeros(venv.action_space.shape)
    A[1, 0] = np.nan
    with pytest.raises(ValueError, match="finite"):
        venv.step(A)
    with pytest.raises(ValueError, match="shape"):
        venv.step(np.zeros((3, A.shape[1])))
    with pytest.raises(ValueError, match="num_envs"):
        WMMVectorEnv(0, "p1")
