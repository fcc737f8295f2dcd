"""The command line under hostile input: errors by kind, options that are not options, batches
that would not fit in memory, tampered solution files, unwritable and escaping output folders.

Every test feeds the hostile input itself and checks the exit code (2 for a mistake of the
user, 1 for an internal error), that stderr holds one line without a traceback naming the bad
input, and that nothing is written outside the output folder. The memory bound is checked
against tracemalloc's measured peak of real evaluations (the oracle)."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import optimisers
from experiments import cli, solution_io
from experiments.solution_io import SOLUTION_FILE
from optimisers import base
from wmm_gym.rpa.evaluator import Evaluator


def _files(root: Path) -> set[Path]:
    return {p for p in Path(root).rglob("*")}


def _user_error(capsys, *needles: str) -> str:
    """stderr after a user error: one line, no traceback, every needle in it (the progress
    lines of the search and of drawing left aside)."""
    err = capsys.readouterr().err
    progress = ("drawing: ", "search: ")
    err = "".join(line for line in err.splitlines(True) if not line.startswith(progress))
    assert len(err.strip().splitlines()) == 1, err
    assert "Traceback" not in err and "internal error" not in err, err
    for needle in needles:
        assert needle in err, (needle, err)
    return err


@pytest.fixture(scope="module")
def solution(p1_solution) -> dict:
    """A real solution record of p1 (the shared solved run of conftest, read afresh)."""
    return json.loads((p1_solution / SOLUTION_FILE).read_text())


# --------------------------------------------------------------------------------------------
# Errors by kind, --version
# --------------------------------------------------------------------------------------------


def test_an_internal_value_error_exits_1_not_2(monkeypatch, tmp_path, capsys):
    def broken(self, X):
        raise ValueError("an internal bug deep in the library")

    monkeypatch.setattr(Evaluator, "evaluate", broken)
    args = ["solve", "p1", "--budget", "5", "--no-figures", "--out", str(tmp_path / "o")]
    assert cli.main(args) == cli.EXIT_INTERNAL
    err = capsys.readouterr().err
    assert "internal error" in err and "an internal bug" in err and "--debug" in err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert cli.main(["--debug", *args]) == cli.EXIT_INTERNAL
    err = capsys.readouterr().err
    assert "Traceback" in err and "broken" in err  # the traceback reaches the faulty frame


def test_version(capsys):
    import wmm_gym

    with pytest.raises(SystemExit) as exit_info:
        cli.main(["--version"])
    assert exit_info.value.code == 0
    assert capsys.readouterr().out.strip() == f"wmm-rpa {wmm_gym.__version__}"


# --------------------------------------------------------------------------------------------
# Options: reserved names, unknown names, batches beyond the memory limit
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["budget", "seed", "callback", "x0"])
def test_an_option_that_is_an_argument_of_the_run_exits_2(name, tmp_path, capsys):
    args = ["solve", "p1", "--budget", "5", "--no-figures", "--out", str(tmp_path)]
    assert cli.main([*args, "--option", f"{name}=3"]) == 2
    _user_error(capsys, repr(name))
    assert not (tmp_path / SOLUTION_FILE).exists()


@pytest.mark.parametrize(
    "method, option",
    [("cmaes", "popsize"), ("de", "popsize"), ("sa", "batch"), ("random", "batch")],
)
def test_a_population_beyond_the_memory_limit_is_refused_at_once(
    method, option, tmp_path, capsys, evaluator
):
    args = ["solve", "p2", "--optimiser", method, "--budget", "5", "--no-figures"]
    start = time.perf_counter()
    code = cli.main([*args, "--out", str(tmp_path), "--option", f"{option}=100000000"])
    assert code == 2 and time.perf_counter() - start < 10
    limit = base.MEMORY_LIMIT // base.candidate_bytes(evaluator("p2"))
    _user_error(capsys, option, "100000000", f"at most {limit}", "GiB")


def test_scipy_de_popsize_counts_per_dimension(capsys, tmp_path, evaluator):
    evaluator = evaluator("p2")
    limit = base.MEMORY_LIMIT // base.candidate_bytes(evaluator)
    per_dim = limit // evaluator.dim + 1  # the smallest popsize over the limit
    args = ["solve", "p2", "--optimiser", "scipy-de", "--budget", "5", "--no-figures"]
    assert cli.main([*args, "--out", str(tmp_path), "--option", f"popsize={per_dim}"]) == 2
    _user_error(capsys, "popsize", str(per_dim * evaluator.dim))
    base.check_options("scipy-de", evaluator, {"popsize": limit // evaluator.dim})  # fits


@pytest.mark.parametrize("problem", ["p1", "p2", "p7"])
def test_the_memory_estimate_bounds_the_measured_peak_of_an_evaluation(problem):
    """Oracle: tracemalloc's peak of one evaluator call of 48 candidates, per candidate."""
    evaluator = Evaluator(problem)
    rng = np.random.default_rng(0)
    X = np.clip(evaluator.initial_guess() + 0.05 * rng.standard_normal((48, evaluator.dim)), -1, 1)
    evaluator.evaluate(X[:2])  # caches built outside the measurement
    tracemalloc.start()
    evaluator.evaluate(X)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    estimate = base.candidate_bytes(evaluator)
    assert peak / 48 <= estimate <= 4 * peak / 48  # an upper bound, not a wild one


def test_minimize_refuses_the_same_options_for_library_callers(evaluator):
    evaluator = evaluator("p1")
    with pytest.raises(ValueError, match="popsize.*memory limit"):
        optimisers.minimize("de", evaluator, budget=5, popsize=10**8)
    with pytest.raises(ValueError, match="'budget' is not an option"):
        base.check_options("sa", evaluator, {"budget": 3})
    with pytest.raises(ValueError, match="unknown option 'nosuch'"):
        base.check_options("cmaes", evaluator, {"nosuch": 1})


# --------------------------------------------------------------------------------------------
# Tampered solution files
# --------------------------------------------------------------------------------------------


def _without(key):
    return lambda r: {k: v for k, v in r.items() if k != key}


def _with(key, value):
    return lambda r: {**r, key: value}


def _deep(depth: int) -> str:
    return "[" * depth + "]" * depth


TAMPERED = {
    # name: (how to change the record or the file's text, a needle of the message)
    "no feasible": (_without("feasible"), "'feasible'"),
    "no T": (_without("T"), "'T'"),
    "no J": (_without("J"), "'J'"),
    "no cost": (_without("cost"), "'cost'"),
    "no x": (_without("x"), "'x'"),
    "no problem": (_without("problem"), "'problem'"),
    "x of objects": (lambda r: {**r, "x": [{"a": 1}] * len(r["x"])}, "x[0]"),
    "x 1e308": (lambda r: {**r, "x": [1e308] + r["x"][1:]}, "x[0]"),
    "x nan": (lambda r: {**r, "x": r["x"][:3] + [float("nan")] + r["x"][4:]}, "x[3]"),
    "x short": (lambda r: {**r, "x": r["x"][:5]}, "dimension"),
    "x empty": (_with("x", []), "'x'"),
    "x a string": (_with("x", "0.1, 0.2"), "'x'"),
    "T a string": (_with("T", "3.2"), "'T'"),
    "T infinite": (_with("T", float("inf")), "'T'"),
    "feasible a number": (_with("feasible", 1), "'feasible'"),
    "seed negative": (_with("seed", -1), "'seed'"),
    "margins of strings": (
        lambda r: {**r, "evaluation": {**r["evaluation"], "margins": {"torque": "big"}}},
        "evaluation.margins",
    ),
    "history of objects": (
        lambda r: {**r, "history": {**r["history"], "best_T": [{}]}},
        "history.best_T",
    ),
    "format": (_with("format", "wmm-rpa-solution/99"), "'format'"),
    "problem unknown": (
        lambda r: {**r, "problem": "p-nosuch", "problem_source": "/nonexistent/p.toml"},
        "p-nosuch",
    ),
    "just 5": ("5", "JSON object"),
    "just null": ("null", "JSON object"),
    "a list": ("[1, 2]", "JSON object"),
    "deep nesting": (_deep(100_000), "nested too deeply"),
    "deep object": ('{"a":' * 100_000 + "1" + "}" * 100_000, "nested too deeply"),
    "not json": ("{'x': [0.1]}", "not a valid JSON"),
    "truncated": (lambda r: json.dumps(r)[:200], "not a valid JSON"),
    "empty": ("", "not a valid JSON"),
}


def _write_tampered(directory: Path, record: dict, change) -> None:
    directory.mkdir(parents=True, exist_ok=True)
    if isinstance(change, str):
        text = change
    else:
        changed = change(json.loads(json.dumps(record)))
        text = changed if isinstance(changed, str) else json.dumps(changed)
    (directory / SOLUTION_FILE).write_text(text)


@pytest.mark.parametrize("name", sorted(TAMPERED))
def test_show_rejects_a_tampered_solution_naming_the_field(name, solution, tmp_path, capsys):
    change, needle = TAMPERED[name]
    _write_tampered(tmp_path / "run", solution, change)
    before = _files(tmp_path)
    assert cli.main(["show", str(tmp_path / "run"), "--out", str(tmp_path / "figs")]) == 2
    err = _user_error(capsys, needle)
    assert "library changed" not in err
    assert _files(tmp_path) - before <= {tmp_path / "figs"}  # no figure drawn


def test_show_rejects_non_utf8_and_oversized_files(solution, tmp_path, capsys, monkeypatch):
    run = tmp_path / "run"
    run.mkdir()
    (run / SOLUTION_FILE).write_bytes(b'{"problem": "\xff\xfe"}')
    assert cli.main(["show", str(run)]) == 2
    _user_error(capsys, "UTF-8", SOLUTION_FILE)
    (run / SOLUTION_FILE).write_text(json.dumps(solution))
    monkeypatch.setattr(solution_io, "MAX_SOLUTION_BYTES", 1000)
    assert cli.main(["show", str(run)]) == 2
    _user_error(capsys, "bytes", "1000")


def test_a_tampered_solution_exits_2_without_traceback_from_the_console(solution, tmp_path):
    _write_tampered(tmp_path, solution, _deep(100_000))
    command = [sys.executable, "-m", "experiments.cli", "show", str(tmp_path)]
    result = subprocess.run(command, capture_output=True, text=True, cwd=os.getcwd())
    assert result.returncode == 2, result.stderr
    assert "Traceback" not in result.stderr and "nested too deeply" in result.stderr


# --------------------------------------------------------------------------------------------
# Output folders
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("out", ["/proc/wmm-rpa-x", "/dev/null/x"])
def test_an_unwritable_out_is_found_before_the_search(out, monkeypatch, capsys):
    calls = []
    real = Evaluator.evaluate
    monkeypatch.setattr(Evaluator, "evaluate", lambda self, X: calls.append(1) or real(self, X))
    assert cli.main(["solve", "p1", "--budget", "50", "--out", out]) == 2
    _user_error(capsys, "--out", out, "cannot write there")
    assert calls == []  # refused before the first evaluation


def test_an_out_that_is_a_file_is_refused(tmp_path, capsys):
    (tmp_path / "file").write_text("x")
    assert cli.main(["solve", "p1", "--budget", "5", "--out", str(tmp_path / "file")]) == 2
    _user_error(capsys, "--out", "file")
    args = ["sweep", "--problems", "p1", "--optimisers", "random", "--seeds", "1"]
    assert cli.main([*args, "--budget", "5", "--out", str(tmp_path / "file")]) == 2
    _user_error(capsys, "--out")


def test_show_into_an_unwritable_out_exits_2(solution, tmp_path, capsys):
    _write_tampered(tmp_path / "run", solution, lambda r: r)
    assert cli.main(["show", str(tmp_path / "run"), "--out", "/proc/wmm-rpa-x"]) == 2
    _user_error(capsys, "/proc/wmm-rpa-x")


@given(st.text(max_size=60))
def test_safe_name_is_one_harmless_path_component(text):
    name = solution_io.safe_name(text)
    assert re.fullmatch(r"[A-Za-z0-9_][A-Za-z0-9._-]*", name)
    base_dir = Path("/base")
    assert (base_dir / name).parent == base_dir and name not in (".", "..")


@pytest.mark.parametrize("problem_id", ["../../escaped_by_id", "/tmp/abs-id", "x\n\x1b[31mred"])
def test_a_hostile_problem_id_writes_nothing_outside_the_folder(
    problem_id, tmp_path, monkeypatch, capsys
):
    """Without --out, solve writes under ./runs/ in a folder named from the id's safe parts;
    if the loader refuses such ids, the refusal is a user error naming the field."""
    from wmm_gym.tasks import load_problem

    text = Path(load_problem("p1").source).read_text()
    line = f"id = {json.dumps(problem_id)}"
    text = re.sub(r'(?m)^id\s*=\s*".*"$', lambda m: line, text, count=1)
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    problem_file = cwd / "hostile.toml"
    problem_file.write_text(text)
    monkeypatch.chdir(cwd)
    outside = _files(tmp_path.parent)
    figures = [] if problem_id.startswith("..") else ["--no-figures"]  # figures named by id
    args = ["solve", str(problem_file), "--budget", "5", "--optimiser", "random", *figures]
    code = cli.main(args)
    captured = capsys.readouterr()
    assert "\x1b" not in captured.out + captured.err  # control characters never reach the tty
    new = _files(tmp_path.parent) - outside
    assert all(cwd / "runs" in p.parents or p == cwd / "runs" for p in new), new
    if code == 2:
        assert "id" in captured.err and "Traceback" not in captured.err
    else:
        assert code == 0
        (run,) = (cwd / "runs").iterdir()
        assert re.fullmatch(r"[A-Za-z0-9_][A-Za-z0-9._-]*", run.name)
        assert (run / SOLUTION_FILE).is_file()
        assert all(run in p.parents for p in new if p.is_file())


@pytest.mark.parametrize("problem", ["..", "/x/..", "a/../../..", "/tmp/.hidden.toml", "p1"])
def test_a_reproduction_folder_is_one_component_whatever_runs_jsonl_says(problem, tmp_path):
    from experiments.reproduce import run_label

    for variant in ("joint", "two-step"):
        label = run_label({"problem": problem, "variant": variant})
        assert (tmp_path / label).resolve().parent == tmp_path.resolve(), label
        assert not label.startswith(".")


# --------------------------------------------------------------------------------------------
# Safe outputs: planted links, reruns, a full disk
# --------------------------------------------------------------------------------------------

REPO = Path(__file__).resolve().parents[2]
QUICK_SOLVE = ["--budget", "5", "--optimiser", "random", "--no-refine"]


def _copy_run(source: Path, target: Path) -> Path:
    import shutil

    shutil.copytree(source, target, symlinks=True)
    return target


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in folder.iterdir() if p.is_file()}


@pytest.mark.slow
def test_show_replaces_links_planted_in_the_folder_and_writes_nothing_through_them(
    p1_solution, tmp_path, capsys
):
    run = _copy_run(p1_solution, tmp_path / "run")
    victim = tmp_path / "victim.txt"
    victim.write_text("not yours")
    planted = sorted(p for p in run.glob("p1_*.png"))
    assert planted  # the figures show redraws
    for path in planted:
        path.unlink()
        path.symlink_to(victim)
    assert cli.main(["show", str(run)]) == 0
    assert victim.read_text() == "not yours"
    for path in planted:
        assert path.is_file() and not path.is_symlink()
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not list(run.glob(".wmm-rpa-staging.*")) and not list(run.glob(".*.tmp"))


def test_show_out_a_file_is_refused_and_nothing_is_drawn_beside_it(p1_solution, tmp_path, capsys):
    run = _copy_run(p1_solution, tmp_path / "run")
    target = tmp_path / "figs" / "picture.png"
    target.parent.mkdir()
    target.write_bytes(b"mine")
    before = _files(tmp_path)
    assert cli.main(["show", str(run), "--out", str(target)]) == 2
    _user_error(capsys, "--out", "picture.png", "is a file, not a folder")
    assert _files(tmp_path) == before and target.read_bytes() == b"mine"


def test_a_solve_rerun_replaces_a_planted_solution_link(p1_solution, tmp_path, capsys):
    run = tmp_path / "run"
    run.mkdir()
    victim = tmp_path / "victim.json"
    victim.write_text('{"precious": true}')
    (run / SOLUTION_FILE).symlink_to(victim)
    (run / "trajectory.csv").symlink_to(victim)
    assert cli.main(["solve", "p1", *QUICK_SOLVE, "--no-figures", "--out", str(run)]) == 0
    assert victim.read_text() == '{"precious": true}'
    record = json.loads((run / SOLUTION_FILE).read_text())
    assert not (run / SOLUTION_FILE).is_symlink() and record["problem"] == "p1"
    assert not (run / "trajectory.csv").is_symlink()
    assert (run / "previous" / SOLUTION_FILE).is_symlink()  # moved aside, not followed


def test_a_no_figures_rerun_moves_the_earlier_run_aside(p1_solution, tmp_path, capsys):
    run = _copy_run(p1_solution, tmp_path / "run")
    earlier = _snapshot(run)
    assert any(name.endswith(".png") for name in earlier)
    assert cli.main(["solve", "p1", *QUICK_SOLVE, "--no-figures", "--out", str(run)]) == 0
    assert not list(run.glob("*.png"))  # no figure of the earlier run beside the new solution
    assert _snapshot(run / "previous") == earlier  # every earlier file, byte for byte
    record = json.loads((run / SOLUTION_FILE).read_text())
    assert record["optimiser"] == "random" and record["budget"] == 5


def test_a_full_disk_while_drawing_keeps_the_solution_and_says_so(
    p1_solution, tmp_path, monkeypatch, capsys
):
    import errno

    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device", "p1_scene.png")

    monkeypatch.setattr(solution_io, "render_figures", full)
    run = tmp_path / "run"
    assert cli.main(["solve", "p1", *QUICK_SOLVE, "--out", str(run)]) == 2
    err = _user_error(capsys, "no room for the figures", SOLUTION_FILE, "wmm-rpa show")
    assert "No space left" in err
    record = solution_io.read_solution(run)  # the search's result is kept, whole
    assert record["evaluations"] == 5 and not record["interrupted"]


def _preexec_file_size_limit(limit: int):
    def apply() -> None:
        import resource

        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    return apply


@pytest.mark.slow
def test_a_file_size_limit_is_exit_2_and_the_earlier_solution_stays(p1_solution, tmp_path):
    """RLIMIT_FSIZE below the size of a solution file: without SIGXFSZ ignored the process
    would be killed; the write must fail with EFBIG, reported in one line, the complete earlier
    solution and its figures left as they were, and no temporary file left behind."""
    run = _copy_run(p1_solution, tmp_path / "run")
    earlier = _snapshot(run)
    limit = len(earlier[SOLUTION_FILE]) // 4
    command = [sys.executable, "-m", "experiments.cli", "solve", "p1", *QUICK_SOLVE,
               "--out", str(run)]
    result = subprocess.run(command, capture_output=True, text=True, cwd=REPO, timeout=600,
                            preexec_fn=_preexec_file_size_limit(limit))
    assert result.returncode == 2, result.stderr
    err = result.stderr.strip().splitlines()
    assert len(err) == 1 and "no room" in err[0] and "File too large" in err[0], err
    assert _snapshot(run) == earlier
    assert sorted(p.name for p in run.iterdir()) == sorted(earlier)  # no temporary file left


_MARK_SEARCH = """
import sys
from pathlib import Path
from wmm_gym.rpa.evaluator import Evaluator
real = Evaluator.evaluate
def evaluate(self, X):
    Path(sys.argv[1]).touch()
    return real(self, X)
Evaluator.evaluate = evaluate
from experiments import cli
sys.exit(cli.main(sys.argv[2:]))
"""
"""Runs ``wmm-rpa`` with a marker file touched at each evaluator call: the test signals the
process once the search has begun (no timing involved)."""


def _wait_for(predicate, what: str, guard: float = 300.0) -> None:
    """Poll ``predicate`` until it holds; ``guard`` seconds only bound a hang (no timing)."""
    deadline = time.monotonic() + guard
    while not predicate():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.05)


@pytest.mark.slow
def test_an_interrupted_rerun_keeps_the_complete_earlier_solution(p1_solution, tmp_path):
    import signal

    run = _copy_run(p1_solution, tmp_path / "run")
    earlier = _snapshot(run)
    marker = tmp_path / "searching"
    command = [sys.executable, "-c", _MARK_SEARCH, str(marker), "solve", "p1", "--budget",
               "100000000", "--optimiser", "random", "--no-figures", "--out", str(run)]
    proc = subprocess.Popen(command, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    try:
        _wait_for(marker.exists, "the search to start")
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=300)
    finally:
        proc.kill()
    assert proc.returncode == 130, err
    assert _snapshot(run) == earlier  # the complete solution and its figures, untouched
    partial = solution_io.read_solution(run / "interrupted")
    assert partial["interrupted"] and partial["evaluations"] < 100000000
    assert "kept" in out and "interrupted" in out


def _children(pid: int) -> set[int]:
    found = set()
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            found.add(int(stat.parent.name))
    return found


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state not in ("Z", "X")


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc (Linux)")
@pytest.mark.parametrize("how", ["SIGTERM", "SIGKILL"])
def test_a_stopped_sweep_leaves_no_worker_running(how, tmp_path):
    """SIGTERM: the sweep terminates its workers and exits 143; SIGKILL (no clean-up at all):
    the workers asked the kernel for SIGTERM when their parent dies."""
    import signal

    command = [sys.executable, "-m", "experiments.cli", "sweep", "--problems", "p1",
               "--optimisers", "random", "--seeds", "2", "--budget", "100000000",
               "--workers", "2", "--out", str(tmp_path / "sweep")]
    log = (tmp_path / "stderr").open("w")  # a file, not a pipe: a survivor cannot hold it open
    proc = subprocess.Popen(command, cwd=REPO, stdout=subprocess.DEVNULL, stderr=log)
    try:
        workers: set[int] = set()

        def two_workers() -> bool:
            workers.update(p for p in _children(proc.pid) if _alive(p)
                           and b"spawn_main" in Path(f"/proc/{p}/cmdline").read_bytes())
            return len(workers) >= 2

        _wait_for(two_workers, "two workers")
        proc.send_signal(getattr(signal, how))
        proc.wait(timeout=300)
    finally:
        proc.kill()
        log.close()
    err = (tmp_path / "stderr").read_text()
    assert proc.returncode == (143 if how == "SIGTERM" else -signal.SIGKILL), err
    _wait_for(lambda: not any(_alive(p) for p in workers), "the workers to stop", guard=60)


# --------------------------------------------------------------------------------------------
# Sweep folders: hostile runs.jsonl, links, FIFOs, grids beyond bounds
# --------------------------------------------------------------------------------------------

SWEEP = ["sweep", "--problems", "p1", "--optimisers", "random", "--budget", "5", "--workers", "1"]


@pytest.fixture(scope="module")
def sweep_folder(tmp_path_factory) -> Path:
    """A sweep folder of one real run (p1, random, seed 0, 5 evaluations)."""
    out = tmp_path_factory.mktemp("sweep") / "s"
    assert cli.main([*SWEEP, "--seeds", "1", "--out", str(out)]) == 0
    return out


def _alarm_guard(seconds: int = 120):
    """Fail instead of hanging if a FIFO blocks (SIGALRM raises in the main thread)."""
    import signal

    def expired(signum, frame):
        raise AssertionError("blocked reading a FIFO")

    signal.signal(signal.SIGALRM, expired)
    signal.alarm(seconds)


MALFORMED_ROWS = {
    # name: (a line of runs.jsonl built from a valid row, a needle of the reason reported)
    "5000-digit integer": (lambda r: json.dumps(r).replace('"seed": 0', '"seed": ' + "9" * 5000),
                           "digits"),
    "Infinity": (lambda r: json.dumps({**r, "T": float("inf")}), "field 'T'"),
    "T a string": (lambda r: json.dumps({**r, "T": "fast"}), "field 'T'"),
    "seed a list": (lambda r: json.dumps({**r, "seed": [0]}), "field 'seed'"),
    "history of strings": (
        lambda r: json.dumps({**r, "history": {**r["history"], "best_T": ["x"]}}),
        "history.best_T",
    ),
    "history lengths": (
        lambda r: json.dumps({**r, "history": {**r["history"], "best_T": []}}), "length"
    ),
    "deep nesting": (lambda r: "[" * 100_000 + "]" * 100_000, "nested too deeply"),
    "not an object": (lambda r: "[1, 2]", "not a JSON object"),
}


#: the rows of the default run (one of each kind of fault: size, value, type, shape, nesting);
#: the others in the slow run
QUICK_ROWS = ("5000-digit integer", "Infinity", "history lengths", "deep nesting")


@pytest.mark.parametrize("name", [n if n in QUICK_ROWS else pytest.param(n, marks=pytest.mark.slow)
                                  for n in sorted(MALFORMED_ROWS)])  # fmt: skip
def test_a_malformed_row_is_skipped_and_reported_not_fatal(name, sweep_folder, tmp_path, capsys):
    import shutil

    out = tmp_path / "s"
    shutil.copytree(sweep_folder, out)
    runs = out / "runs.jsonl"
    good = runs.read_text()
    make, needle = MALFORMED_ROWS[name]
    bad = make(json.loads(good.splitlines()[0]))
    runs.write_text(bad + "\n" + good)
    capsys.readouterr()
    assert cli.main(["plot", str(out)]) == 0  # the good row is still plotted
    err = capsys.readouterr().err
    assert "skipped 1 malformed lines" in err and "line 1" in err and needle in err, err
    assert runs.read_text() == bad + "\n" + good  # plot only reads
    assert cli.main([*SWEEP, "--seeds", "1", "--out", str(out)]) == 0  # no rerun needed
    printed = capsys.readouterr().out
    assert "0 runs done, 1 already there, 1 corrupt lines dropped" in printed, printed
    assert runs.read_text() == good  # repaired: the valid row kept as it was
    assert (out / "runs.rejected.jsonl").read_text() == bad + "\n"  # the dropped line kept


def test_a_runs_file_linked_outside_its_folder_is_refused(sweep_folder, tmp_path, capsys):
    import shutil

    out = tmp_path / "s"
    shutil.copytree(sweep_folder, out)
    outside = tmp_path / "elsewhere.jsonl"
    shutil.move(out / "runs.jsonl", outside)
    (out / "runs.jsonl").symlink_to(outside)
    before = outside.read_bytes()
    assert cli.main([*SWEEP, "--seeds", "2", "--out", str(out)]) == 2
    _user_error(capsys, "runs.jsonl", "outside its folder")
    assert cli.main(["plot", str(out)]) == 2
    _user_error(capsys, "outside its folder")
    assert outside.read_bytes() == before


@pytest.mark.parametrize("kind", ["folder", "fifo"])
def test_a_folder_or_fifo_in_place_of_runs_jsonl_is_refused(kind, tmp_path, capsys):
    out = tmp_path / "s"
    out.mkdir()
    runs = out / "runs.jsonl"
    runs.mkdir() if kind == "folder" else os.mkfifo(runs)
    _alarm_guard()
    try:
        assert cli.main(["plot", str(out)]) == 2
        _user_error(capsys, "runs.jsonl")
        assert cli.main([*SWEEP, "--seeds", "1", "--out", str(out)]) == 2
        err = _user_error(capsys, "runs.jsonl")
    finally:
        import signal

        signal.alarm(0)
    assert ("directory" in err) if kind == "folder" else ("FIFO" in err)


@pytest.mark.parametrize(
    "seeds, needle",
    [("0-1000000000", "at most 10000"), ("1000000000", "[1, 10000]"),
     ("4294967296-4294967297", "4294967295"), ("9" * 5000, "--seeds")],
    ids=["range", "count", "beyond", "digits"],
)
def test_seeds_beyond_the_bounds_are_refused_before_anything_is_built(seeds, needle, tmp_path,
                                                                      capsys):
    tracemalloc.start()
    code = cli.main([*SWEEP, "--seeds", seeds, "--out", str(tmp_path / "s")])
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert code == 2 and peak < 32 << 20, peak
    _user_error(capsys, needle)
    assert not (tmp_path / "s").exists()


def test_a_grid_beyond_the_bound_is_refused(tmp_path, capsys):
    from wmm_gym.tasks import available_problems

    methods, problems = optimisers.available(), available_problems()
    assert len(problems) * len(methods) * 10_000 > 100_000  # the grid below exceeds the bound
    args = ["sweep", "--problems", ",".join(problems), "--optimisers", ",".join(methods),
            "--budget", "5",
            "--seeds", "0-9999", "--out", str(tmp_path / "s")]
    assert cli.main(args) == 2
    _user_error(capsys, "runs; expected at most 100000")


@pytest.mark.parametrize(
    "value, needle",
    [("1e999", "beyond float"), ("Infinity", "Infinity"),
     ("[" * 100_000 + "]" * 100_000, "nested too deeply"),
     ("9" * 30, "digits")],
    ids=["overflow", "infinity", "deep", "digits"],
)
def test_option_values_beyond_the_json_limits_are_refused(value, needle, tmp_path, capsys):
    args = ["solve", "p1", *QUICK_SOLVE, "--no-figures", "--out", str(tmp_path / "o")]
    with pytest.raises(SystemExit) as exit_info:  # argparse's own exit: usage, then the error
        cli.main([*args, "--option", f"sigma={value}"])
    err = capsys.readouterr().err
    assert exit_info.value.code == 2 and "Traceback" not in err, err
    last = err.strip().splitlines()[-1]
    assert last.startswith("wmm-rpa solve: error: argument --option: --option sigma")
    assert needle in last and len(last) < 400, last
    assert not (tmp_path / "o").exists()


def test_train_policy_out_a_file_is_refused(tmp_path, capsys):
    target = tmp_path / "policy"
    target.write_text("mine")
    assert cli.main(["train-policy", "--out", str(target), "--minutes", "0.01"]) == 2
    _user_error(capsys, "--out", "an existing file; expected a directory")
    assert target.read_text() == "mine"


@pytest.mark.parametrize(
    "extra, needle",
    [(["--split", "9" * 5000], "--split"), (["--seed", "-3"], "--seed"),
     (["--tasks", "1000000000"], "--tasks"), (["--out", "DIR"], "not a regular file")],
    ids=["split", "seed", "tasks", "out-folder"],
)
def test_solve_pool_arguments_are_checked_before_the_pool_is_built(extra, needle, tmp_path,
                                                                    capsys, monkeypatch):
    from wmm_gym.envs import task

    monkeypatch.setattr(task, "TaskPool", lambda *a, **k: pytest.fail("the pool was built"))
    out = ["--out", str(tmp_path / "pool.jsonl")]
    extra = [str(tmp_path) if v == "DIR" else v for v in extra]
    try:  # refused by the parser (SystemExit 2) or by the command's own checks (return 2)
        code = cli.main(["solve-pool", "--tasks", "2", "--budget", "5", *out, *extra])
    except SystemExit as exc:
        code = exc.code
    assert code == 2
    assert needle in capsys.readouterr().err


def test_a_reference_that_is_a_fifo_is_refused_without_blocking(tmp_path):
    from experiments.errors import UserError
    from experiments.policy import read_references

    fifo = tmp_path / "reference.jsonl"
    os.mkfifo(fifo)
    _alarm_guard()
    try:
        with pytest.raises(UserError, match="FIFO"):
            read_references(fifo, "p2")
    finally:
        import signal

        signal.alarm(0)
    (tmp_path / "r.jsonl").write_text('{"index": ' + "9" * 5000 + "}\n")
    with pytest.raises(UserError, match="line 1.*digits"):
        read_references(tmp_path / "r.jsonl", "p2")


def test_a_solution_of_millions_of_empty_arrays_is_refused_before_parsing(tmp_path, capsys):
    """Six MB of ``[],`` would be two million Python lists (over 100 MB) once parsed; the
    containers are counted first."""
    run = tmp_path / "run"
    run.mkdir()
    (run / SOLUTION_FILE).write_text('{"x": [' + "[]," * 2_000_000 + "[]]}")
    tracemalloc.start()
    code = cli.main(["show", str(run)])
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert code == 2 and peak < 64 << 20, peak
    _user_error(capsys, SOLUTION_FILE, "more than 1000000 arrays and objects")


def test_an_interrupted_rerun_goes_beside_a_complete_solution_until_a_complete_one(
    p1_solution, tmp_path
):
    """In process (``stop`` does what Ctrl-C does): the interrupted result goes to
    DIR/interrupted, the complete one stays; a later complete run moves both aside."""
    run = _copy_run(p1_solution, tmp_path / "run")
    earlier = _snapshot(run)
    written, record = cli.solve("p1", optimiser="random", budget=50, out=run, figures=False,
                                progress=False, stop=lambda: True)
    assert record["interrupted"] and written == run / "interrupted"
    assert _snapshot(run) == earlier
    assert solution_io.read_solution(written)["evaluations"] < 50
    written, record = cli.solve("p1", optimiser="random", budget=5, out=run, figures=False,
                                progress=False, refine=False)
    assert written == run and not record["interrupted"]
    assert _snapshot(run / "previous") == earlier
    assert (run / "previous" / "interrupted" / SOLUTION_FILE).is_file()
    assert not (run / "interrupted").exists() and not list(run.glob("*.png"))
