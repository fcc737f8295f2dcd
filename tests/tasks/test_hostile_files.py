"""Hostile and broken problem files.

Every hostile input is generated here. Each must be refused with a FileFormatError / ValueError
whose one line names the file and the field (or the limit), with no control character or
megabyte echoed raw; nothing may raise another exception type or exhaust memory.
"""

from __future__ import annotations

import dataclasses
import time
import tracemalloc
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from shapely.geometry import Polygon

from wmm_gym import FileFormatError
from wmm_gym.fields import MAX_FILE_BYTES, MAX_KEY_PARTS, MAX_NESTING
from wmm_gym.rpa.evaluator import Evaluator
from wmm_gym.tasks import load_problem
from wmm_gym.tasks.loader import (
    DEFAULT_BATCH,
    MAX_EVALUATION_BYTES,
    PROBLEMS_DIR,
    evaluation_bytes,
)

P1 = (PROBLEMS_DIR / "p1.toml").read_text()
P2 = (PROBLEMS_DIR / "p2.toml").read_text()
P5A = (PROBLEMS_DIR / "p5a.toml").read_text()
NO_OBSTACLES = "# no obstacles; torque bounds: the robot's (12, 12, 8 N m)"


def write(tmp_path: Path, text: str | bytes, name: str = "bad.toml") -> Path:
    path = tmp_path / name
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text)
    return path


def edit(text: str, old: str, new: str) -> str:
    assert old in text
    return text.replace(old, new, 1)


def refused(path: Path, *needles: str) -> str:
    """Load ``path``; it must raise a FileFormatError naming the file and every needle."""
    with pytest.raises(FileFormatError) as info:
        load_problem(path)
    msg = str(info.value)
    assert msg.startswith(f"{path}: "), msg
    assert "\n" not in msg and "\x1b" not in msg, msg
    for needle in needles:
        assert needle in msg, (needle, msg)
    return msg


# -- 1. ids and echoed strings -------------------------------------------------------------------
@pytest.mark.parametrize(
    "bad_id",
    ["../../escaped_by_id", "/tmp/x", "a\n\x1b[31mred", "", ".hidden", "a..b", "x" * 65, "é"],
)
def test_unsafe_ids_are_refused_naming_the_field(bad_id, tmp_path):
    path = write(
        tmp_path,
        edit(
            P1,
            'id = "p1"',
            f"id = {bad_id!r}".replace("'", '"')
            if "\n" not in bad_id
            else 'id = "a\\n\\u001b[31mred"',
        ),
    )
    msg = refused(path, "field 'id'")
    assert repr(bad_id)[1:-1] in msg or bad_id == ""


@pytest.mark.parametrize("good_id", ["p1", "my-problem_2.v3", "A", "0" * 64])
def test_safe_ids_load(good_id, tmp_path):
    assert load_problem(write(tmp_path, edit(P1, 'id = "p1"', f'id = "{good_id}"'))).id == good_id


def test_a_file_name_with_control_characters_is_echoed_escaped(tmp_path):
    path = write(tmp_path, edit(P1, 'id = "p1"\n', ""), name="evil\x1b[31m.toml")
    with pytest.raises(FileFormatError) as info:
        load_problem(path)
    msg = str(info.value)
    assert "\x1b" not in msg and "\\x1b" in msg and "field 'id'" in msg


def test_a_description_with_control_characters_is_echoed_escaped(tmp_path):
    text = edit(P1, "stability = false", 'stability = "no\\u001b[2J"')
    msg = refused(write(tmp_path, text), "field 'stability'")
    assert "\\x1b[2J" in msg


@pytest.mark.parametrize("key", ["description", "note"])
def test_strings_with_control_characters_are_refused(key, tmp_path):
    text = edit(P1, f'{key} = "', f'{key} = "\\u001b[2J\\n')
    msg = refused(write(tmp_path, text), "printable characters")
    assert "\\x1b[2J\\n" in msg


def test_a_robot_name_must_be_safe(tmp_path):
    from wmm_gym.model.robot import ROBOTS_DIR, load_robot

    robot = edit((ROBOTS_DIR / "wmm1.toml").read_text(), 'name = "wmm1"', 'name = "../wmm1"')
    path = write(tmp_path, robot, "r.toml")
    with pytest.raises(FileFormatError, match=r"field 'name' is '\.\./wmm1'"):
        load_robot(path)


def test_a_huge_value_is_echoed_shortened(tmp_path):
    text = edit(P1, "stability = false", "stability = [" + "1," * 5000 + "]")
    msg = refused(write(tmp_path, text), "field 'stability'")
    assert len(msg) < 600


# -- 2. what cannot work is refused at load ------------------------------------------------------
@pytest.mark.parametrize(
    ("line", "field", "expected"),
    [
        ("samples = 2", "discretisation.samples", "[20, 20000]"),
        ("samples = 100000", "discretisation.samples", "[20, 20000]"),
        ("collision_stride = 1000", "discretisation.collision_stride", "[1, 19]"),
        ("np = 100000", "discretisation.np", "[0, 200]"),
        ("nm = 1000", "discretisation.nm", "[1, 50]"),
    ],
)
def test_unworkable_discretisations_are_refused(line, field, expected, tmp_path):
    key = line.split(" ")[0]
    text = P2.replace(f"\n{key} = ", f"\n# {key} = ")
    text = edit(text, "[discretisation]\n", f"[discretisation]\n{line}\n")
    refused(write(tmp_path, text), f"field '{field}'", expected)


def test_samples_must_resolve_the_finest_spline(tmp_path):
    text = edit(
        edit(P2, "np = 7", "np = 40"), "[discretisation]\n", "[discretisation]\nsamples = 100\n"
    )
    refused(write(tmp_path, text), "field 'discretisation.samples'", "132", "44 control points")


@pytest.mark.parametrize(
    ("count", "needle"), [(2000, "at most 1000 rows"), (100_000, "larger than")]
)
def test_many_milestones_are_refused(count, needle, tmp_path):
    ms = "milestones = [" + ", ".join(["[3.0, 3.0]"] * count) + "]\n"
    text = edit(P2, "stability = false\n", "stability = false\n" + ms)
    refused(write(tmp_path, text), *(["field 'milestones'"] if count < 10_000 else []), needle)


def test_no_corridor_is_a_value_error_naming_the_file(tmp_path):
    wall = "\n[[obstacles]]\npolygon = [[2.5, 0.0], [3.0, 0.0], [3.0, 6.0], [2.5, 6.0]]\n"
    path = write(tmp_path, edit(P1, NO_OBSTACLES, wall))
    problem = load_problem(path)  # start and goal are free: the file itself is well formed
    with pytest.raises(ValueError, match="no corridor") as info:
        Evaluator(problem)
    assert str(info.value).startswith(f"{path}: ") and "milestones" in str(info.value)


def test_no_initial_guess_is_a_value_error_naming_the_file_and_what_to_change(tmp_path):
    box = "\n[[obstacles]]\npolygon = [[2.6, 2.6], [3.4, 2.6], [3.4, 3.4], [2.6, 3.4]]\n"
    text = edit(P1, NO_OBSTACLES, box)
    text = edit(text, "stability = false\n", "stability = false\nmilestones = [[1.5, 1.5]]\n")
    text = edit(text, "nm = 3\n", "nm = 3\ncorridor_half_width = 0.001\n")
    path = write(tmp_path, text)
    with pytest.raises(ValueError, match="no collision-free initial guess") as info:
        Evaluator(load_problem(path))
    msg = str(info.value)
    assert msg.startswith(f"{path}: ") and "corridor_half_width" in msg


@pytest.mark.parametrize(
    "nested",
    ["[" * 100_000 + "]" * 100_000, "{a = " * 5000 + "1" + "}" * 5000],
    ids=["array", "inline-table"],
)
def test_deep_nesting_is_refused_before_parsing(nested, tmp_path):
    text = edit(P1, "stability = false\n", f"stability = false\nfoo = {nested}\n")
    refused(write(tmp_path, text), "line ", f"nested deeper than {MAX_NESTING}")


def test_nesting_inside_strings_and_comments_is_not_counted(tmp_path):
    deep = "[" * 100 + "{" * 100
    text = edit(P1, 'description = "', f'# {deep}\ndescription = "{deep} ')
    text = edit(text, "[goal]", f"[goal]  # {deep}")
    assert load_problem(write(tmp_path, text)).description.startswith(deep)


def test_shallow_nesting_still_reaches_the_field_checks(tmp_path):
    text = edit(P1, "stability = false\n", "stability = false\nfoo = " + "[" * 30 + "]" * 30 + "\n")
    refused(write(tmp_path, text), "unknown field(s) 'foo'")


def test_a_long_dotted_key_is_refused_quickly(tmp_path):
    text = edit(
        P1, "stability = false\n", "stability = false\n" + ".".join(["a"] * 20_000) + " = 1\n"
    )
    t0 = time.perf_counter()
    refused(write(tmp_path, text), f"more parts than {MAX_KEY_PARTS}")
    assert time.perf_counter() - t0 < 1.0
    header = "[" + ".".join(["b"] * 40) + "]\nx = 1\n"
    refused(write(tmp_path, P1 + header, "h.toml".replace("h", "bad")), "table header")


def test_a_file_over_the_size_limit_is_refused_without_reading_it_all(tmp_path):
    big = P1 + "# " + "x" * MAX_FILE_BYTES + "\n"
    refused(write(tmp_path, big), "larger than 1048576 bytes")


def test_non_utf8_is_refused_naming_file_and_line(tmp_path):
    raw = P1.encode().replace(b"1-link", b"\xff\xfe-link")
    line = P1[: P1.index("1-link")].count("\n") + 1
    refused(write(tmp_path, raw), f"line {line}", "0xff", "UTF-8")


def test_a_directory_is_not_called_missing(tmp_path):
    folder = tmp_path / "folder.toml"
    folder.mkdir()
    with pytest.raises(FileFormatError, match="is a directory"):
        load_problem(folder)
    with pytest.raises(FileNotFoundError, match="does not exist"):
        load_problem(tmp_path / "missing.toml")


def test_an_mpp_goal_with_every_component_free_ends_inside_the_floor(tmp_path):
    free = 'free = ["x", "y", "z", "yaw", "pitch", "roll"]\n'
    text = edit(
        P5A,
        "ee = [1.222, 7.071, 0.65, 135.0, 0.0, 0.0]\n",
        "ee = [1.222, 7.071, 0.65, 135.0, 0.0, 0.0]\n" + free,
    )
    problem = load_problem(write(tmp_path, text))
    W, H = problem.floor
    assert 0 < problem.goal.ee[0] < W and 0 < problem.goal.ee[1] < H
    ev = Evaluator(problem)  # no "no corridor ... to a point outside the floor"
    assert np.all(np.isfinite(ev.evaluate(ev.initial_guess()[None]).cost))


# -- 3. memory -----------------------------------------------------------------------------------
def _measured_peak(problem, batch: int) -> int:
    """tracemalloc peak of building the evaluator and of one evaluation of ``batch``."""
    tracemalloc.start()
    try:
        ev = Evaluator(problem)
        _, build = tracemalloc.get_traced_memory()
        tracemalloc.reset_peak()
        X = np.random.default_rng(0).uniform(-1, 1, (batch, ev.dim))
        ev.evaluate(X)
        _, run = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    return max(build, run)


@pytest.mark.parametrize(
    ("pid", "batch", "disc"),
    [
        ("p1", 64, {}),
        ("p2", 16, {"samples": 800}),
        ("p2", 64, {"platform_nodes": 60, "arm_nodes": 60}),
        ("p7", 128, {}),
        ("p6", 64, {}),
        # the two largest discretisations (a few seconds each): slow
        pytest.param("p2", 64, {"samples": 4000}, marks=pytest.mark.slow),
        pytest.param(
            "p2",
            16,
            {"platform_nodes": 120, "arm_nodes": 120, "samples": 400},
            marks=pytest.mark.slow,
        ),
    ],
)
def test_evaluation_bytes_bounds_the_measured_peak(pid, batch, disc):
    p = load_problem(pid)
    p = dataclasses.replace(p, discretisation=dataclasses.replace(p.discretisation, **disc))
    estimate, measured = evaluation_bytes(p, batch), _measured_peak(p, batch)
    assert measured <= estimate <= 6 * measured, (measured, estimate)


def test_every_shipped_problem_fits_the_memory_limit():
    for pid in ("p1", "p2", "p6", "p7"):
        assert evaluation_bytes(load_problem(pid), DEFAULT_BATCH) < MAX_EVALUATION_BYTES / 10


def test_discretisation_maxima_together_are_refused_by_the_memory_limit(tmp_path):
    text = P2
    for key, value in (("np", 200), ("na", 200), ("nm", 50)):
        text = text.replace(f"\n{key} = ", f"\n# {key} = ")
        text = edit(text, "[discretisation]\n", f"[discretisation]\n{key} = {value}\n")
    text = edit(text, "[discretisation]\n", "[discretisation]\nsamples = 20000\n")
    msg = refused(write(tmp_path, text), "field 'discretisation'", "1024 MiB", "evaluation_bytes")
    assert "estimated" in msg


# -- 4. polygons ---------------------------------------------------------------------------------
PENTAGRAM = "[[6.25, 3.25], [5.368, 0.536], [7.677, 2.214], [4.823, 2.214], [7.132, 0.536]]"


@pytest.mark.parametrize(
    ("polygon", "needle"),
    [
        (PENTAGRAM, "edge 0 (vertex 0 -> 1) and edge 2"),
        ("[[6.0, 0.5], [7.0, 1.5], [7.0, 0.5], [6.0, 1.5]]", "cross"),  # bow-tie
        ("[[6.0, 0.5], [7.0, 0.5], [7.0, 1.5], [6.0, 0.5]]", "repeats vertex 0"),
        ("[[6.0, 0.5], [6.5, 0.5], [7.0, 0.5], [7.0, 1.5]]", "vertex 1"),  # collinear
        ("[[6.0, 0.5], [7.0, 0.5], [6.5, 0.7], [7.0, 1.5], [6.0, 1.5]]", "convex"),
    ],
    ids=["pentagram", "bow-tie", "repeated", "collinear", "reflex"],
)
def test_bad_obstacle_polygons_name_the_vertex_or_edges(polygon, needle, tmp_path):
    text = edit(P2, "[[obstacles]]", f"[[obstacles]]\npolygon = {polygon}\n\n[[obstacles]]")
    refused(write(tmp_path, text), "field 'obstacles[0].polygon'", needle)


@settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(pts=st.lists(st.tuples(st.integers(0, 4), st.integers(0, 4)), min_size=3, max_size=6))
def test_random_polygons_load_exactly_when_shapely_calls_them_simple_and_convex(pts, tmp_path):
    """Oracle: shapely's is_valid / is_simple, convex hull area, and no vertex on a straight
    line through its neighbours; the polygon sits in p1's free top-left corner."""
    v = [(0.2 + 0.25 * x, 4.5 + 0.25 * y) for x, y in pts]
    ring = Polygon(v)
    flat = any(
        abs((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])) < 1e-12
        for a, b, c in zip(np.roll(v, 1, 0), v, np.roll(v, -1, 0), strict=True)
    )
    ok = (
        len(set(v)) == len(v)
        and not flat
        and ring.is_valid
        and ring.exterior.is_simple
        and ring.area > 0
        and abs(ring.convex_hull.area - ring.area) < 1e-9
    )
    poly = "[" + ", ".join(f"[{x!r}, {y!r}]" for x, y in v) + "]"
    text = edit(P1, NO_OBSTACLES, f"[[obstacles]]\npolygon = {poly}")
    path = write(tmp_path, text)
    if ok:
        got = load_problem(path).obstacles[0].vertices
        assert Polygon(got).equals(ring) and Polygon(got).exterior.is_ccw
    else:
        refused(path, "field 'obstacles[0].polygon'")


def test_a_pentagram_robot_footprint_is_refused(tmp_path):
    from wmm_gym.model.robot import ROBOTS_DIR

    robot = (ROBOTS_DIR / "wmm1.toml").read_text()
    star = "[[0.0, 0.3], [-0.176, -0.243], [0.285, 0.093], [-0.285, 0.093], [0.176, -0.243]]"
    robot = edit(
        robot,
        "footprint = [[-0.3, -0.3], [0.3, -0.3], [0.3, 0.3], [-0.3, 0.3]]",
        f"footprint = {star}",
    )
    rpath = write(tmp_path, robot, "star.toml")
    path = write(tmp_path, edit(P1, 'robot = "wmm1"', 'robot = "star.toml"'))
    with pytest.raises(FileFormatError) as info:
        load_problem(path)
    msg = str(info.value)
    assert msg.startswith(f"{rpath}: ") and "'platform.footprint'" in msg and "cross" in msg


# -- only regular files, integers beyond float, degenerate tasks ----------------------------------


def test_a_fifo_or_device_is_refused_without_blocking(tmp_path):
    """A FIFO opened for reading blocks until a writer comes; the loaders open without blocking
    and look at the descriptor first. Run in a subprocess with a timeout, so a regression fails
    instead of hanging the suite."""
    import os
    import subprocess
    import sys

    fifo = tmp_path / "problem.toml"
    os.mkfifo(fifo)
    family_fifo = tmp_path / "family.toml"
    os.mkfifo(family_fifo)
    code = (
        "import sys\n"
        "from wmm_gym.fields import FileFormatError\n"
        "from wmm_gym.tasks import load_problem\n"
        "from wmm_gym.tasks.families import load_family\n"
        "for load, path in ((load_problem, sys.argv[1]), (load_family, sys.argv[2]),"
        " (load_problem, '/dev/zero')):\n"
        "    try:\n"
        "        load(path)\n"
        "    except FileFormatError as exc:\n"
        "        print(exc)\n"
    )
    result = subprocess.run(
        [sys.executable, "-c", code, str(fifo), str(family_fifo)],
        capture_output=True, text=True, timeout=120, cwd=Path(__file__).parents[2],
    )
    lines = result.stdout.strip().splitlines()
    assert result.returncode == 0 and len(lines) == 3, (result.stdout, result.stderr)
    for line, path in zip(lines, (fifo, family_fifo, "/dev/zero"), strict=True):
        assert str(path) in line and "not a regular file" in line, line


HUGE = "1" + "0" * 400  # an integer beyond float's range (1e400)


@pytest.mark.parametrize(
    "old, new, field",
    [
        ("floor = [6.0, 6.0]", f"floor = [6.0, {HUGE}]", "field 'floor'"),
        ("start = [1.0, 1.0, 45.0, -20.0]", f"start = [1.0, {HUGE}, 45.0, -20.0]", "'start'"),
        ("alpha = 0.0", f"alpha = {HUGE}", "field 'cost.alpha'"),
        ("nm = 3", f"nm = {HUGE}", "field 'discretisation.nm'"),
        ("T = 3.16", f"T = -{HUGE}", "field 'reference.T'"),
    ],
)
def test_integers_beyond_float_range_are_refused_naming_the_field(old, new, field, tmp_path):
    msg = refused(write(tmp_path, edit(P1, old, new)), field)
    assert "OverflowError" not in msg and len(msg) < 600


def test_an_integer_beyond_float_range_in_a_robot_file_names_the_field(tmp_path):
    from wmm_gym.model.robot import ROBOTS_DIR, load_robot

    text = (ROBOTS_DIR / "wmm1.toml").read_text()
    line = next(ln for ln in text.splitlines() if ln.startswith("mass") or " mass" in ln)
    key = line.split("=")[0].strip()
    path = write(tmp_path, text.replace(line, f"{key} = {HUGE}", 1), "robot.toml")
    with pytest.raises(FileFormatError) as info:
        load_robot(path)
    assert str(path) in str(info.value) and key in str(info.value)


def test_a_tiny_curvature_bound_is_refused(tmp_path):
    """5e-324 (the least float) once turned every cost infinite: the bound is a turning
    radius between 1 mm and 1 km."""
    for value in (5e-324, 1e-9, 1e9):
        text = P1 + f"\n[limits]\ncurvature_max = {value!r}\n"
        field = "field 'limits.curvature_max'"
        refused(write(tmp_path, text), field, repr(value), "[0.001, 1000.0]")
    problem = load_problem(write(tmp_path, P1 + "\n[limits]\ncurvature_max = 0.5\n"))
    assert problem.limits.curvature_max == 0.5


def test_a_goal_equal_to_the_start_is_refused(tmp_path):
    text = edit(P1, "config = [5.0, 5.0, 45.0, 20.0]", "config = [1.0, 1.0, 45.0, -20.0]")
    refused(write(tmp_path, text), "field 'goal.config'", "T = 0", "the same configuration")
    moved = edit(P1, "config = [5.0, 5.0, 45.0, 20.0]", "config = [1.0, 1.0, 45.0, -19.0]")
    assert load_problem(write(tmp_path, moved)).goal.q[3] == pytest.approx(np.deg2rad(-19.0))


@pytest.mark.parametrize("gap", [0.0, 2e-4, 0.005])
def test_an_obstacle_touching_the_start_footprint_is_refused(gap, tmp_path):
    """Oracle: the platform's exact clearance to the circle (shapely distance between the
    footprint placed at the start and the disc). A start that close to an obstacle has no
    collision-free initial guess (the check between samples grows the bodies), so the file,
    not the evaluator, is refused."""
    from shapely.affinity import rotate, translate
    from shapely.geometry import Point

    from wmm_gym.tasks.loader import MIN_CLEARANCE

    problem = load_problem("p1")
    x, y, theta = problem.start[:3]
    turned = rotate(Polygon(problem.robot.footprint), theta, (0, 0), use_radians=True)
    foot = translate(turned, x, y)
    r = 0.2
    # the centre on the line y = 1 at distance r + gap from the footprint (bisection on shapely)
    lo, hi = 1.0, 3.0
    for _ in range(60):
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if foot.distance(Point(mid, 1.0)) < r + gap else (lo, mid)
    assert foot.distance(Point(hi, 1.0).buffer(r, 256)) == pytest.approx(gap, abs=1e-4)
    text = edit(P1, NO_OBSTACLES, f"\n[[obstacles]]\ncircle = {{center = [{hi:.9f}, 1.0], "
                                  f"radius = {r}}}\n")
    msg = refused(write(tmp_path, text), "field 'start'", "obstacles[0]", f"{MIN_CLEARANCE:g} m")
    assert "touches" in msg or "penetrates" in msg


def test_an_obstacle_a_little_further_than_the_clearance_loads(tmp_path):
    circle = "\n[[obstacles]]\ncircle = {center = [1.70, 1.0], radius = 0.2}\n"
    text = edit(P1, NO_OBSTACLES, circle)
    assert len(load_problem(write(tmp_path, text)).obstacles) == 1


# -- family files: the same limits as problem files ------------------------------------------------

FAMILY = 'id = "f"\nproblem = "p2"\n[sampler]\nn_obstacles = [0, 2]\n'


def family_refused(path: Path, *needles: str) -> str:
    from wmm_gym.tasks.families import load_family

    tracemalloc.start()
    try:
        with pytest.raises(FileFormatError) as info:
            load_family(path)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    msg = str(info.value)
    assert msg.startswith(f"{path}: ") and "\n" not in msg, msg
    for needle in needles:
        assert needle in msg, (needle, msg)
    assert peak < 64 << 20, peak  # far below the 1 GiB bound: refused before anything is built
    return msg


@pytest.mark.parametrize(
    "text, needles",
    [
        (FAMILY + "# " + "x" * MAX_FILE_BYTES + "\n", ["larger than 1048576 bytes"]),
        (FAMILY + "foo = " + "[" * 100_000 + "]" * 100_000 + "\n", ["nested deeper than"]),
        (FAMILY + ".".join(["a"] * 20_000) + " = 1\n", ["more parts than"]),
        (FAMILY.replace("[0, 2]", "[0, 1000000000]"), ["sampler.n_obstacles", "256"]),
        (FAMILY.replace("[0, 2]", f"[0, {HUGE}]"), ["sampler.n_obstacles"]),
        (FAMILY + "max_obstacles = 100000000\n", ["sampler.max_obstacles"]),
        (FAMILY + "attempts = 1000000000\n", ["sampler.attempts", "10000"]),
        (FAMILY + "clearance = nan\n", ["sampler.clearance", "nan"]),
        (FAMILY + "start_heading = [0, 1e400]\n", ["sampler.start_heading"]),
        (FAMILY + "shapes = ['circle', 'circle', 'polygon']\n", ["sampler.shapes"]),
        ('id = "f"\nproblem = "p2"\n[pools]\ntrain_seed = ' + HUGE + "\n", ["pools.train_seed"]),
        ('id = "f"\nproblem = "p2"\n[pools]\nseed = 3\n', ["unknown field", "pools.seed"]),
        ('id = "f\\u001b[31m"\nproblem = "p2"\n', ["field 'id'"]),
    ],
    ids=["size", "nesting", "dotted-key", "obstacles", "huge-int", "slots", "attempts", "nan",
         "heading", "shapes", "seed", "unknown", "control"],
)
def test_hostile_family_files_are_refused_naming_the_field(text, needles, tmp_path):
    msg = family_refused(write(tmp_path, text, "family.toml"), *needles)
    assert "\x1b" not in msg


def test_a_non_utf8_family_file_is_refused(tmp_path):
    family_refused(write(tmp_path, FAMILY.encode() + b"# \xff\n", "family.toml"), "UTF-8")


# -- safe writes (wmm_gym.files) ------------------------------------------------------------------


def test_atomic_writes_replace_a_planted_link_and_a_failed_write_changes_nothing(tmp_path):
    from wmm_gym import files

    victim = tmp_path / "victim"
    victim.write_text("theirs")
    out = tmp_path / "out"
    out.mkdir()
    (out / "result.json").symlink_to(victim)
    files.atomic_write(out / "result.json", b"ours")
    assert victim.read_text() == "theirs" and (out / "result.json").read_bytes() == b"ours"
    assert not (out / "result.json").is_symlink()

    def full(tmp: Path) -> None:
        tmp.write_bytes(b"half")
        raise OSError(28, "No space left on device")

    with pytest.raises(OSError) as info:
        files.atomic_save(out / "result.json", full)
    assert files.is_disk_full(info.value)
    assert (out / "result.json").read_bytes() == b"ours"
    assert sorted(p.name for p in out.iterdir()) == ["result.json"]  # no temporary file left


def test_a_failed_drawing_in_a_staging_folder_publishes_nothing(tmp_path):
    from wmm_gym import files

    out = tmp_path / "out"
    out.mkdir()
    (out / "a.png").write_bytes(b"earlier")
    with pytest.raises(KeyboardInterrupt), files.staged(out) as private:
        (private / "a.png").write_bytes(b"new")
        raise KeyboardInterrupt
    assert sorted(p.name for p in out.iterdir()) == ["a.png"]
    assert (out / "a.png").read_bytes() == b"earlier"
    with files.staged(out) as private:
        (private / "a.png").write_bytes(b"new")
        (private / "b.png").write_bytes(b"b")
    assert {p.name: p.read_bytes() for p in out.iterdir()} == {"a.png": b"new", "b.png": b"b"}
