"""Task families as data: a problem file plus a sampler spec, loadable by id.

A family file (``families/<id>.toml``, or any path) reads::

    id = "p2"
    description = "..."
    problem = "p2"              # shipped problem id or path: robot, floor, limits, cost, ...

    [sampler]                   # every key optional (defaults: TaskSampler's)
    n_obstacles = [1, 3]        # inclusive range of the number of obstacles
    shapes = ["circle", "polygon"]
    polygon_vertices = [3, 6]   # inclusive range of a polygon's vertex count
    obstacle_radius = [0.3, 0.9]  # m, circumradius
    clearance = 0.1             # m, of start and goal to obstacles and walls
    min_distance = 3.0          # m, least start-goal distance
    arm_range = 0.8             # fraction of the joint bounds the arm joints are drawn in
    start_region = [0.5, 0.5, 3.0, 6.5]   # m, x_min, y_min, x_max, y_max of the platform
    goal_region = [5.0, 0.5, 7.5, 6.5]
    start_heading = [-45.0, 45.0]         # deg, range of the start heading
    goal_heading = [-45.0, 45.0]
    max_obstacles = 8           # observation slots

    [pools]
    train_seed = 1000           # seeds of the train and test pools (task i of a pool is drawn
    test_seed = 2000            # with numpy.random.default_rng([seed, i]))

A *pool* is the sequence of tasks ``i = 0, 1, ...`` drawn with ``default_rng([seed, i])``
(:func:`task_rng`): reproducible from its seed, each task independent of the others (so a
pool can be built lazily and in any order). :class:`wmm_gym.envs.task.TaskPool` builds and
caches their evaluators.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from wmm_gym.fields import Fields, FileFormatError, read_toml, shown, shown_path
from wmm_gym.tasks.loader import MAX_FLOOR, MAX_OBSTACLES, load_problem
from wmm_gym.tasks.problem import Obstacle, Problem
from wmm_gym.tasks.sampler import TaskSampler

FAMILIES_DIR = Path(__file__).with_name("families")
MAX_ATTEMPTS = 10_000
"""Most draws of a configuration, obstacle or task a family file may ask for."""
MAX_SEED = 2**63 - 1
"""Largest pool seed (numpy seeds are unsigned 64-bit; a pool seeds ``[seed, index]``)."""


def available_families() -> list[str]:
    """Ids of the shipped families (``families/*.toml``)."""
    return sorted(p.stem for p in FAMILIES_DIR.glob("*.toml"))


def task_rng(seed: int, index: int) -> np.random.Generator:
    """The generator task ``index`` of the pool with ``seed`` is drawn with."""
    return np.random.default_rng([int(seed), int(index)])


@dataclass(frozen=True)
class FamilySampler(TaskSampler):
    """A :class:`~wmm_gym.tasks.sampler.TaskSampler` with start and goal regions, heading
    ranges and obstacle shapes.

    Parameters (beyond TaskSampler's)
    ---------------------------------
    start_region, goal_region : (x_min, y_min, x_max, y_max) m where the platform's reference
        point is drawn (None: the whole floor less the footprint's circumradius).
    start_heading, goal_heading : (lo, hi) rad ranges of the headings (None: [-pi, pi)).
    shapes : obstacle kinds drawn with equal chance, from ``"circle"`` and ``"polygon"``.
    polygon_vertices : (lo, hi) inclusive range of a polygon's vertex count (3 to 8).
    """

    start_region: tuple[float, float, float, float] | None = None
    goal_region: tuple[float, float, float, float] | None = None
    start_heading: tuple[float, float] | None = None
    goal_heading: tuple[float, float] | None = None
    shapes: tuple[str, ...] = ("circle", "polygon")
    polygon_vertices: tuple[int, int] = (3, 6)

    def __post_init__(self) -> None:
        super().__post_init__()
        W, H = self.base.floor
        for name in ("start_region", "goal_region"):
            r = getattr(self, name)
            if r is not None and not (0 <= r[0] < r[2] <= W and 0 <= r[1] < r[3] <= H):
                raise ValueError(
                    f"{name} must be (x_min, y_min, x_max, y_max) inside the {W:g} x {H:g} m "
                    f"floor with x_min < x_max, y_min < y_max, got {r}"
                )
        for name in ("start_heading", "goal_heading"):
            h = getattr(self, name)
            if h is not None and not (h[0] <= h[1]):
                raise ValueError(f"{name} must be (lo, hi) with lo <= hi, got {h}")
        if not self.shapes or any(s not in ("circle", "polygon") for s in self.shapes):
            raise ValueError(
                f"shapes must be a non-empty list of 'circle', 'polygon'; got {self.shapes}"
            )
        lo, hi = self.polygon_vertices
        if not (3 <= lo <= hi <= 8):
            raise ValueError(
                "polygon_vertices must be (lo, hi) with 3 <= lo <= hi <= 8, got "
                f"{self.polygon_vertices}"
            )
        self.check_reach()

    def _region(self, near: np.ndarray | None):
        """The family's start or goal region and heading range (the whole floor and every
        heading where the file gives none)."""
        whole, turn, floor = super()._region(near)
        region = self.start_region if near is None else self.goal_region
        heading = self.start_heading if near is None else self.goal_heading
        box = whole if region is None else (region[:2], region[2:])
        where = floor if region is None else f"in the region {region}"
        return box, turn if heading is None else heading, where

    def _obstacle(self, rng: np.random.Generator, z_max: float) -> Obstacle:
        W, H = self.base.floor
        radius = rng.uniform(*self.obstacle_radius)
        centre = rng.uniform((radius, radius), (W - radius, H - radius))
        kind = self.shapes[int(rng.integers(len(self.shapes)))]
        if kind == "circle":
            return Obstacle(kind="circle", center=centre, radius=float(radius), z_max=z_max)
        k = int(rng.integers(self.polygon_vertices[0], self.polygon_vertices[1] + 1))
        # k angles, each in its own sector of the circle: a convex k-gon without slivers
        ang = (np.arange(k) + rng.uniform(0.15, 0.85, k)) * (2.0 * np.pi / k)
        ang += rng.uniform(0.0, 2.0 * np.pi)
        verts = centre + radius * np.stack([np.cos(ang), np.sin(ang)], axis=1)
        return Obstacle(kind="polygon", vertices=verts, z_max=z_max)


@dataclass(frozen=True)
class Family:
    """A task family: ``id``, ``description``, the ``sampler`` (its ``base`` is the problem)
    and the seeds of the train and test pools."""

    id: str
    description: str
    sampler: FamilySampler
    train_seed: int
    test_seed: int
    source: str = ""

    @property
    def problem(self) -> Problem:
        return self.sampler.base

    def seed(self, split: str) -> int:
        """The pool seed of ``split`` ("train" or "test")."""
        if split not in ("train", "test"):
            raise ValueError(f"split must be 'train' or 'test', got {split!r}")
        return self.train_seed if split == "train" else self.test_seed


def load_family(family: str | Path | Family) -> Family:
    """The :class:`Family` of a shipped id (``"p2"``), a family file path, or ``family``
    itself. Mistakes raise ``FileFormatError`` / ``ValueError`` naming the file and field.

    A family file is read as a problem file is (:func:`wmm_gym.fields.read_toml`: a regular
    file of at most 1 MiB of UTF-8, bounded nesting and dotted keys), and every value is
    checked against the ranges of :data:`_PAIRS` and :data:`_SCALARS` before a sampler is
    built: at most :data:`~wmm_gym.tasks.loader.MAX_OBSTACLES` obstacles per task.
    """
    if isinstance(family, Family):
        return family
    text = str(family)
    path = Path(text)
    if not (text.endswith(".toml") or path.exists()):
        path = FAMILIES_DIR / f"{text}.toml"
        if not path.exists():
            raise ValueError(
                f"unknown family {shown(text)}; expected one of {available_families()} or a "
                "path to a family file"
            )
    try:
        data = read_toml(path)
    except FileNotFoundError:
        raise FileNotFoundError(f"family file {shown_path(path)} does not exist") from None
    return _family_from_dict(data, str(path))


_PAIRS = {  # key: (integers?, entries, lowest, highest)
    "n_obstacles": (True, 2, 0, MAX_OBSTACLES),
    "obstacle_radius": (False, 2, 0.0, MAX_FLOOR),
    "polygon_vertices": (True, 2, 3, 8),
    "start_region": (False, 4, 0.0, MAX_FLOOR),
    "goal_region": (False, 4, 0.0, MAX_FLOOR),
    "start_heading": (False, 2, -360.0, 360.0),
    "goal_heading": (False, 2, -360.0, 360.0),
}
"""The pairs (and boxes) of ``[sampler]`` and their ranges (m, degrees, counts)."""
_SCALARS = {  # key: (integer?, lowest, highest)
    "clearance": (False, 0.0, MAX_FLOOR),
    "min_distance": (False, 0.0, 2 * MAX_FLOOR),
    "arm_range": (False, 0.0, 1.0),
    "max_obstacles": (True, 1, MAX_OBSTACLES),
    "attempts": (True, 1, MAX_ATTEMPTS),
}
"""The numbers of ``[sampler]`` and their ranges."""


def _sampler_kwargs(t: Fields) -> dict:
    """FamilySampler keywords of the ``[sampler]`` table (headings converted to rad)."""
    kw: dict = {}
    known = sorted([*_PAIRS, *_SCALARS, "shapes"])
    for key in t.data:
        if key in _PAIRS:
            integers, n, lo, hi = _PAIRS[key]
            v = t.vector(key, n, lo=lo, hi=hi)
            if integers:
                if any(isinstance(x, float) for x in t.data[key]):
                    raise t.error(key, t.data[key], f"a list of {n} integers")
                kw[key] = tuple(int(x) for x in v)
            elif key.endswith("heading"):
                kw[key] = tuple(float(a) for a in np.deg2rad(v))
            else:
                kw[key] = tuple(float(x) for x in v)
        elif key in _SCALARS:
            integer, lo, hi = _SCALARS[key]
            kw[key] = t.integer(key, lo=lo, hi=hi) if integer else t.number(key, lo=lo, hi=hi)
        elif key == "shapes":
            value = t.raw(key)
            if (
                not isinstance(value, list)
                or not 0 < len(value) <= 2
                or any(x not in ("circle", "polygon") for x in value)
            ):
                raise t.error(key, value, "a non-empty list of 'circle' and 'polygon'")
            kw[key] = tuple(value)
        else:
            raise t.error(key, t.data[key], f"one of {known}")
    return kw


def _pool_seeds(t: Fields) -> dict:
    seeds = {
        "train_seed": t.integer("train_seed", 1000, lo=0, hi=MAX_SEED),
        "test_seed": t.integer("test_seed", 2000, lo=0, hi=MAX_SEED),
    }
    t.done()
    if seeds["train_seed"] == seeds["test_seed"]:
        raise t.error("test_seed", seeds["test_seed"], "a seed different from train_seed")
    return seeds


def _family_from_dict(data: dict, source: str) -> Family:
    top = Fields(data, source)
    fid = top.string("id", max_len=64)
    description = top.string("description", "")
    problem_ref = top.string("problem")
    if problem_ref.endswith(".toml") and not Path(problem_ref).is_absolute():
        problem_ref = str(Path(source).parent / problem_ref)
    sampler_table = top.table("sampler", {})
    pools = top.table("pools", {})
    top.done()
    try:
        problem = load_problem(problem_ref)
    except (ValueError, OSError) as exc:
        if isinstance(exc, FileFormatError) and Path(problem_ref).is_file():
            raise  # a malformed problem file: its own message names that file and field
        # a missing, unknown or unreadable problem: the family's field is at fault
        raise top.error("problem", problem_ref, f"a shipped problem or a problem file ({exc})"
                        ) from None
    kw = _sampler_kwargs(sampler_table)
    seeds = _pool_seeds(pools)
    try:
        sampler = FamilySampler(problem, **kw)
    except ValueError as exc:
        raise FileFormatError(f"{shown_path(source)}: [sampler]: {exc}") from None
    return Family(id=fid, description=description, sampler=sampler, source=source, **seeds)
