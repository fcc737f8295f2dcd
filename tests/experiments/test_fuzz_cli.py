"""Fuzz of the command line: seeded random tampering of a solution file and random argument
lists. Whatever the input, ``wmm-rpa`` ends with exit code 0 or 2 (never an internal error), a
user error is one line naming the bad input without a traceback, and nothing is written
outside the chosen output folder.

The searches themselves are replaced by a sentinel (a fully valid argument list stops there),
and ``show``'s drawing by a stub writing one file into its target, so the fuzz runs in
seconds; both are tested for real elsewhere."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

from experiments import cli, reproduce, solution_io, sweep
from experiments.solution_io import SOLUTION_FILE

CASES = 60


class ReachedTheSearch(Exception):
    """Raised instead of a search: the arguments were valid."""


def _files(root: Path) -> set[Path]:
    return set(Path(root).rglob("*"))


@pytest.fixture(scope="module")
def record(tmp_path_factory) -> dict:
    out = tmp_path_factory.mktemp("fuzz-solution")
    cli.solve("p1", budget=10, seed=0, out=out, figures=False, progress=False)
    return json.loads((out / SOLUTION_FILE).read_text())


@pytest.fixture
def no_search(monkeypatch):
    import optimisers

    def sentinel(*args, **kwargs):
        raise ReachedTheSearch

    monkeypatch.setattr(optimisers, "minimize", sentinel)
    monkeypatch.setattr(sweep, "run_sweep", sentinel)
    monkeypatch.setattr(reproduce, "reproduce", sentinel)

    def draw(problem, trajectory, out_dir, **kwargs):
        path = Path(out_dir) / "figure.png"
        path.write_bytes(b"stub")
        return [path]

    def draw_solution(problem, evaluator, record, out_dir, **kwargs):
        solution_io.delivered(problem, evaluator, record)  # what the figures read of the record
        return draw(problem, None, out_dir)

    monkeypatch.setattr(solution_io, "render_figures", draw)
    monkeypatch.setattr(solution_io, "render_solution", draw_solution)


VALUES = [
    None,
    True,
    False,
    0,
    -1,
    1.5,
    1e308,
    -1e308,
    2**70,
    "",
    "x",
    "p99",
    "../..",
    [],
    {},
    [None],
    [[[]]],
    {"a": None},
    [0.1, "a"],
    "NaN",
    [1e308],
    {"x": [0.0]},
]


def _paths(data, prefix=()):
    """Every (path, value) in a JSON document, containers included."""
    yield prefix, data
    if isinstance(data, dict):
        for k, v in data.items():
            yield from _paths(v, (*prefix, k))
    elif isinstance(data, list):
        for i, v in enumerate(data[:3]):
            yield from _paths(v, (*prefix, i))


def _set(data, path, value):
    if not path:
        return value
    *head, last = path
    node = data
    for key in head:
        node = node[key]
    if value is _DELETE:
        del node[last]
    else:
        node[last] = value
    return data


_DELETE = object()


def _tamper(rng: np.random.Generator, record: dict) -> tuple[bytes, str]:
    """A tampered solution file and the name of the field changed ("" for the whole file)."""
    data = json.loads(json.dumps(record))
    kind = rng.integers(5)
    paths = [p for p, _ in _paths(data) if p]
    path = paths[rng.integers(len(paths))]
    field = str(path[0])
    if kind == 0:  # a field removed
        return json.dumps(_set(data, path, _DELETE)).encode(), field
    if kind == 1:  # a field of another type or value
        value = VALUES[rng.integers(len(VALUES))]
        return json.dumps(_set(data, path, value)).encode(), field
    text = json.dumps(data).encode()
    if kind == 2:  # truncated
        return text[: rng.integers(len(text))], ""
    if kind == 3:  # bytes flipped
        raw = bytearray(text)
        for i in rng.integers(len(raw), size=3):
            raw[i] = int(rng.integers(256))
        return bytes(raw), ""
    depth = int(rng.integers(1, 200_000))  # nested
    return (b"[" * depth + b"0" + b"]" * depth), ""


def _check_exit(code: int, err: str) -> None:
    assert code in (0, 2), err
    assert "Traceback" not in err and "internal error" not in err, err
    if code == 2:
        assert len(err.strip().splitlines()) == 1, err


@pytest.mark.slow
def test_show_survives_tampered_solution_files(record, no_search, tmp_path, capsys):
    rng = np.random.default_rng(20261215)
    rejected = 0
    for case in range(CASES):
        run, figures = tmp_path / f"run{case}", tmp_path / f"figs{case}"
        run.mkdir()
        text, field = _tamper(rng, record)
        (run / SOLUTION_FILE).write_bytes(text)
        before = _files(tmp_path)
        code = cli.main(["show", str(run), "--out", str(figures)])
        err = capsys.readouterr().err
        _check_exit(code, err)
        new = _files(tmp_path) - before
        assert all(p == figures or figures in p.parents for p in new), new
        if code == 2:
            rejected += 1
            named = field and field in err or SOLUTION_FILE in err or "solution" in err
            assert named, (field, err)
    assert rejected >= CASES // 2  # most tampering is caught, not drawn


TOKENS = {
    "problem": ["p1", "p99", "", "../../etc", "/proc/x", "x" * 300, "p1,p1", "\x1b[31m"],
    "name": ["cmaes", "random", "nosuch", "", "sa,", ",", "ppo"],
    "count": ["3", "0", "-1", "abc", "1e999", "nan", "2.5", "99999999999999999999"],
    "seeds": ["2", "0", "1,1", "5-2", "-3", "a-b", "2,x", ""],
    "option": [
        "sigma0=0.2",
        "budget=3",
        "seed=1",
        "callback=1",
        "popsize=100000000",
        "batch=0",
        "nosuch=1",
        "=3",
        "sigma0=abc",
        "batch=1e400",
        "popsize=[1]",
        "x0=[2]",
    ],
    "out": ["out", "/proc/wmm-x", "/dev/null/x", "../out2", "", "out/../../out3"],
    "float": ["0.5", "0", "-1", "nan", "inf", "abc"],
}

COMMANDS = {
    "solve": lambda t: [
        "solve",
        t("problem"),
        "--optimiser",
        t("name"),
        "--budget",
        t("count"),
        "--seed",
        t("count"),
        "--option",
        t("option"),
        "--out",
        t("out"),
    ],
    "sweep": lambda t: [
        "sweep",
        "--problems",
        t("problem"),
        "--optimisers",
        t("name"),
        "--seeds",
        t("seeds"),
        "--budget",
        t("count"),
        "--option",
        t("option"),
        "--out",
        t("out"),
        "--workers",
        "1",
    ],
    "show": lambda t: ["show", t("out"), "--out", t("out")],
    "plot": lambda t: ["plot", t("out")],
    "reproduce": lambda t: [
        "reproduce",
        "--problems",
        t("problem"),
        "--budget-scale",
        t("float"),
        "--optimiser",
        t("name"),
        "--out",
        t("out"),
    ],
}


def _argument_lists(rng: np.random.Generator, random_cases: int):
    """Every argument list with exactly one hostile token (each slot, each hostile value),
    then ``random_cases`` lists with each token hostile with probability 0.3."""

    def build(command, pick):
        slots = iter(range(100))
        return COMMANDS[command](lambda kind: pick(next(slots), kind))

    for command in sorted(COMMANDS):
        kinds: list[str] = []
        build(command, lambda i, kind, kinds=kinds: kinds.append(kind) or TOKENS[kind][0])
        for slot, kind in enumerate(kinds):
            for value in TOKENS[kind][1:]:
                yield build(command, lambda i, k, s=slot, v=value: v if i == s else TOKENS[k][0])
    names = sorted(COMMANDS)
    for _ in range(random_cases):
        yield build(
            names[rng.integers(len(names))],
            lambda i, k: (
                TOKENS[k][rng.integers(1, len(TOKENS[k]))] if rng.random() < 0.3 else TOKENS[k][0]
            ),
        )


def _outcome(args: list[str], capsys) -> tuple[int, str, str]:
    try:
        code = cli.main(args)
    except SystemExit as exc:  # argparse: usage line + error line, exit 2
        code = exc.code
    captured = capsys.readouterr()
    return code, captured.out, captured.err


@pytest.mark.slow
def test_hostile_argument_lists_end_in_exit_2_or_reach_the_search(
    no_search, tmp_path, monkeypatch, capsys
):
    rng = np.random.default_rng(7)
    cwd = tmp_path / "a" / "b"  # relative outs (``../..``) stay inside tmp_path
    cwd.mkdir(parents=True)
    monkeypatch.chdir(cwd)
    outcomes = {"valid": 0, "refused": 0}
    for args in _argument_lists(rng, CASES // 2):
        before = _files(tmp_path)
        code, out, err = _outcome(args, capsys)
        if code == 1 and "ReachedTheSearch" in err:
            outcomes["valid"] += 1  # every argument was valid: the search was reached
        else:
            outcomes["refused"] += 1
            assert code == 2, (args, err)
            assert "Traceback" not in err, (args, err)
        assert "\x1b" not in out + err, args
        new = _files(tmp_path) - before
        assert all(tmp_path in p.parents for p in new), (args, new)
    assert os.getcwd() == str(cwd)
    assert min(outcomes.values()) >= 10, outcomes  # both kinds of input were tried


ROW = {
    "problem": "p1", "optimiser": "random", "seed": 0, "budget": 5, "variant": "joint",
    "requested_options": {}, "T": 4.6, "J": 4.6, "cost": 4.6, "feasible": True,
    "evaluations": 5, "wall_time": 0.5, "x": [0.1, -0.2],
    "history": {"evaluations": [1, 5], "wall_time": [0.1, 0.5], "best_cost": [5.0, 4.6],
                "best_T": [5.0, 4.6]},
}
ROW_VALUES = [None, True, -1, 0, 2.5, 1e308, "x", [], [None], ["a"], {}, {"a": 1}, [[1]],
              float("inf"), 10**30]


def _mutated_line(rng: np.random.Generator) -> bytes:
    """A row of runs.jsonl with one to three fields replaced, removed or nested, or its bytes
    cut, or non-JSON tokens (NaN, huge integers, deep nesting) spliced in."""
    row = json.loads(json.dumps(ROW))
    for _ in range(int(rng.integers(1, 4))):
        key = str(rng.choice(sorted(row)))
        kind = int(rng.integers(4))
        if kind == 0:
            row[key] = ROW_VALUES[int(rng.integers(len(ROW_VALUES)))]
        elif kind == 1:
            row.pop(key, None)
        elif kind == 2 and isinstance(row.get("history"), dict) and row["history"]:
            name = str(rng.choice(sorted(row["history"])))
            row["history"][name] = ROW_VALUES[int(rng.integers(len(ROW_VALUES)))]
        else:
            row[key] = {"nested": row.get(key)}
    line = json.dumps(row).encode()
    splice = int(rng.integers(5))
    if splice == 0:
        line = line[: int(rng.integers(len(line)))]
    elif splice == 1:
        line = line.replace(b'"T": 4.6', b'"T": NaN')
    elif splice == 2:
        line = line.replace(b'"seed": 0', b'"seed": ' + b"9" * int(rng.integers(18, 6000)))
    elif splice == 3:
        line = b"[" * 50_000 + b"]" * 50_000
    return line


def test_random_runs_files_never_break_reading(tmp_path):
    """Whatever the lines, read_runs returns: every kept row fits the schema, every line is a
    kept row or counted as dropped, and the repair rewrites exactly the kept rows."""
    rng = np.random.default_rng(11)
    good = json.dumps(ROW).encode()
    for case in range(CASES):
        lines = [good if rng.random() < 0.3 else _mutated_line(rng) for _ in range(4)]
        path = tmp_path / f"case{case}" / sweep.RUNS_FILE
        path.parent.mkdir()
        path.write_bytes(b"\n".join(lines) + b"\n")
        runs = sweep.read_runs(path)
        assert all(sweep.row_problem(r) is None for r in runs.rows)
        nonblank = sum(1 for line in lines if line.strip())
        assert len(runs.rows) + runs.dropped == nonblank, (case, runs)
        kept = [json.loads(line) for line in path.read_bytes().splitlines()]
        assert kept == runs.rows
        if good in lines:  # the valid row survives whatever came before it
            assert ROW in runs.rows or any(sweep.row_key(r) == sweep.row_key(ROW)
                                           for r in runs.rows)
