"""Task families (wmm_gym.tasks.families) and their pools (wmm_gym.envs.task.TaskPool):
loading by id, the file's validation, the sampler's regions, and pools reproducible from
their seed."""

from __future__ import annotations

import numpy as np
import pytest

from wmm_gym.envs.task import TaskPool, task_pool
from wmm_gym.fields import FileFormatError
from wmm_gym.tasks.families import available_families, load_family, task_rng


def test_shipped_families_load_by_id_with_their_problem():
    assert {"p2", "p4-zmp"} <= set(available_families())
    f = load_family("p4-zmp")
    assert f.problem.id == "p4-zmp" and f.problem.stability
    assert f.train_seed != f.test_seed and f.seed("test") == f.test_seed


def test_sampled_tasks_respect_regions_headings_and_obstacle_counts():
    fam = load_family("p2")
    s = fam.sampler
    for i in range(20):
        p = s.sample(task_rng(3, i))
        x0, y0, x1, y1 = s.start_region
        assert x0 <= p.start[0] <= x1 and y0 <= p.start[1] <= y1
        gx0, gy0, gx1, gy1 = s.goal_region
        assert gx0 <= p.goal.q[0] <= gx1 and gy0 <= p.goal.q[1] <= gy1
        assert s.start_heading[0] <= p.start[2] <= s.start_heading[1]
        assert len(p.obstacles) <= s.n_obstacles[1]
        for ob in p.obstacles:
            if ob.kind == "polygon":  # convex and counter-clockwise: every cross product > 0
                v = np.asarray(ob.vertices)
                e = np.roll(v, -1, axis=0) - v
                cross = (
                    e[:, 0] * np.roll(e, -1, axis=0)[:, 1] - e[:, 1] * np.roll(e, -1, axis=0)[:, 0]
                )
                assert (
                    np.all(cross > 0) and s.polygon_vertices[0] <= len(v) <= s.polygon_vertices[1]
                )


def _key(task):
    p = task.problem
    obs = tuple(
        (
            o.kind,
            np.round(o.radius, 12),
            np.asarray(o.vertices if o.kind == "polygon" else o.center).round(12).tobytes(),
        )
        for o in p.obstacles
    )
    return p.start.tobytes(), p.goal.q.tobytes(), obs, task.observation.tobytes()


def test_pools_are_reproducible_from_their_seed_and_each_task_builds_alone():
    a = TaskPool("p2", seed=11, size=3)
    b = TaskPool("p2", seed=11, size=3)
    alone = b[2]  # built before 0 and 1: independent of them
    assert [_key(t) for t in a] == [_key(b[0]), _key(b[1]), _key(alone)]
    other = TaskPool("p2", seed=12, size=3)
    assert {_key(t) for t in a}.isdisjoint({_key(t) for t in other})
    x = a[1].evaluator.initial_guess()
    np.testing.assert_array_equal(x, b[1].evaluator.initial_guess())
    assert task_pool("p2", 11, 3) is task_pool("p2", 11, 3)  # shared within the process
    with pytest.raises(IndexError):
        a[3]


def test_family_file_mistakes_name_file_and_field(tmp_path):
    good = tmp_path / "f.toml"
    good.write_text('id = "f"\nproblem = "p2"\n[sampler]\nn_obstacles = [0, 2]\n')
    assert load_family(good).sampler.n_obstacles == (0, 2)
    cases = {
        'id = "f"\nproblem = "p2"\n[sampler]\nn_obstacles = [0]\n': "sampler.n_obstacles",
        'id = "f"\nproblem = "p2"\n[sampler]\ncolour = 1\n': "sampler.colour",
        'id = "f"\nproblem = "p2"\n[sampler]\nstart_region = [0, 0, 9, 1]\n': "start_region",
        'id = "f"\nproblem = "p2"\n[pools]\ntrain_seed = 1\ntest_seed = 1\n': "pools.test_seed",
        'id = 3\nproblem = "p2"\n': "'id'",
    }
    for text, field in cases.items():
        bad = tmp_path / "bad.toml"
        bad.write_text(text)
        with pytest.raises(FileFormatError) as exc:
            load_family(bad)
        msg = str(exc.value)
        assert str(bad) in msg and field in msg and "\n" not in msg
    with pytest.raises(ValueError, match="unknown family 'nope'"):
        load_family("nope")
