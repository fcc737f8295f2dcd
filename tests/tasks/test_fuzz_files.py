"""Fuzz: mutated problem and robot files either load or raise a ValueError naming the file.

Mutations of p2 and wmm2 (a deleted or duplicated line, a value replaced by a hostile one: wrong
type, huge, negative, NaN, deeply nested, a control character; bytes that are not UTF-8; long
keys) must never raise anything but ``ValueError`` (``FileFormatError`` included), and the one
line must start with the problem's or the robot's file name. Bounded to a few seconds.
"""

from __future__ import annotations

import re
import warnings
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from wmm_gym.fields import FileFormatError, parse_json
from wmm_gym.model.robot import ROBOTS_DIR, load_robot
from wmm_gym.tasks import load_problem
from wmm_gym.tasks.families import FAMILIES_DIR, load_family
from wmm_gym.tasks.loader import PROBLEMS_DIR

P2 = (PROBLEMS_DIR / "p2.toml").read_text()
FAMILY_P2 = (FAMILIES_DIR / "p2.toml").read_text()
WMM2 = (ROBOTS_DIR / "wmm2.toml").read_text()
HOSTILE = [
    "-1",
    "0",
    "-0.0",
    "1e308",
    "-1e308",
    "1e-300",
    "nan",
    "inf",
    "-inf",
    "99999999999999999999",
    "1" + "0" * 400,  # an integer beyond float's range
    "-" + "9" * 4000,
    '"x"',
    '""',
    '"\\u001b[31m\\n"',
    '"../../x"',
    "true",
    "1979-05-27",
    "[]",
    "[[]]",
    "{}",
    "[1, 2, 3]",
    "[nan, nan]",
    "[[0, 0], [1, 1], [0, 1], [1, 0]]",
    "{ a = 1 }",
    "[" * 40 + "]" * 40,
    "[" * 20 + "]" * 20,
    "[" + "1e308, " * 3000 + "]",
]
ASSIGNMENT = re.compile(r"^(\s*[A-Za-z_][A-Za-z0-9_.]*\s*=\s*)(.*)$")
SETTINGS = settings(
    max_examples=40,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)


@st.composite
def mutated(draw, text: str) -> bytes:
    lines = text.splitlines()
    for _ in range(draw(st.integers(1, 3))):
        i = draw(st.integers(0, len(lines) - 1))
        kind = draw(st.sampled_from(["value", "value", "value", "delete", "dup", "key"]))
        values = [k for k, line in enumerate(lines) if ASSIGNMENT.match(line)]
        if kind == "value":
            i = draw(st.sampled_from(values))
            lines[i] = ASSIGNMENT.match(lines[i]).group(1) + draw(st.sampled_from(HOSTILE))
        elif kind == "delete":
            del lines[i]
        elif kind == "dup":
            lines.insert(i, lines[i])
        elif kind == "key":
            parts = draw(st.integers(1, 60))
            lines.insert(i, ".".join(["k"] * parts) + " = 1")
    data = "\n".join(lines).encode()
    if draw(st.booleans()) and draw(st.booleans()):
        at = draw(st.integers(0, len(data)))
        data = (
            data[:at]
            + draw(st.sampled_from([b"\xff", b"\xc3", b"\x00", b"\xed\xa0\x80"]))
            + data[at:]
        )
    return data


def _check(call, *paths: Path) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            call()
        except ValueError as exc:  # FileFormatError included
            msg = str(exc)
            assert any(msg.startswith(f"{p}: ") for p in paths), msg
            assert "\n" not in msg and "\x1b" not in msg, msg
            assert len(msg) < 2000, len(msg)


@SETTINGS
@given(data=mutated(P2))
def test_mutated_problem_files(data, tmp_path):
    path = tmp_path / "p.toml"
    path.write_bytes(data)
    _check(lambda: load_problem(path), path)


@SETTINGS
@given(data=mutated(WMM2))
def test_mutated_robot_files(data, tmp_path):
    robot = tmp_path / "robot.toml"
    robot.write_bytes(data)
    _check(lambda: load_robot(robot), robot)
    problem = tmp_path / "p.toml"
    problem.write_text(P2.replace('robot = "wmm2"', 'robot = "robot.toml"', 1))
    _check(lambda: load_problem(problem), problem, robot)


@pytest.mark.parametrize("text", [P2, WMM2], ids=["p2", "wmm2"])
def test_the_unmutated_files_load(text, tmp_path):
    assert 'robot = "wmm2"' in P2
    path = tmp_path / "f.toml"
    path.write_text(text)
    (load_problem if text is P2 else load_robot)(path)


@pytest.mark.slow
@SETTINGS
@given(data=mutated(FAMILY_P2))
def test_mutated_family_files(data, tmp_path):
    """Family files pass the same reading and checks as problem files: any mutation loads or
    raises a ValueError naming the family file (or the problem file it names)."""
    path = tmp_path / "family.toml"
    path.write_bytes(data)
    _check(lambda: load_family(path), path, PROBLEMS_DIR / "p2.toml")


JSON_ATOMS = st.one_of(
    st.none(), st.booleans(), st.integers(-(10**30), 10**30),
    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=8),
)


@settings(max_examples=80, deadline=None)
@given(
    doc=st.recursive(JSON_ATOMS, lambda c: st.lists(c, max_size=4)
                     | st.dictionaries(st.text(max_size=4), c, max_size=4), max_leaves=20),
    noise=st.binary(max_size=4),
)
def test_parse_json_accepts_exactly_strict_bounded_json(doc, noise):
    """Oracle: the standard library's parser. A document parses exactly when its text has no
    non-finite number and no integer of more than 19 digits; whatever the bytes, the only
    error is a FileFormatError naming the document."""
    import json
    import math

    text = json.dumps(doc)

    def bounded(v):
        if isinstance(v, bool) or v is None or isinstance(v, str):
            return True
        if isinstance(v, int):
            return len(str(abs(v))) <= 19
        if isinstance(v, float):
            return math.isfinite(v)
        items = v.values() if isinstance(v, dict) else v
        return all(bounded(x) for x in items)

    if bounded(doc):
        assert parse_json(text, "doc") == json.loads(text)
    else:
        with pytest.raises(FileFormatError, match="^doc: "):
            parse_json(text, "doc")
    try:
        parse_json(text.encode()[:-1] + noise, "doc")
    except FileFormatError as exc:
        assert str(exc).startswith("doc: ")
