"""Optimiser sweeps: the grid problems x optimisers x seeds, run in parallel, resumable.

Every finished run appends one JSON line to ``DIR/runs.jsonl`` as soon as it ends (one
``write`` of the whole line, then ``flush`` and ``fsync``), so an interrupted sweep loses only
the runs that were still going. Rerunning the same grid skips the runs already in the file (a run
is identified by :meth:`RunSpec.key`: problem, optimiser, seed, budget, variant, options), and a
torn last line (no newline, or not valid JSON) left by a crash is dropped before appending.
Each run is claimed just before it starts (:mod:`experiments.claims`), so sweeps started at once
on one folder, here or on machines sharing it, split the grid and never run a run twice.

Runs execute in local processes (``concurrent.futures.ProcessPoolExecutor`` with the ``spawn``
start method, one BLAS/OpenMP thread per worker) or on an existing Dask cluster
(``dask.distributed.Client(address)``; its nannies already start workers with one thread per
BLAS library). One worker runs in this process, without a pool.

A row of ``runs.jsonl`` holds the spec (``problem, optimiser, seed, budget, variant,
requested_options``), the result (``T, J, cost, feasible, evaluations, wall_time, cpu_time, x``
and the whole ``history``: arrays ``evaluations, wall_time, best_cost, best_T``, one entry per
evaluator call), the optimiser's full ``options``, ``problem_id`` and the library ``version``.
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import sys
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from experiments.claims import Claims, file_lock
from experiments.progress import Progress
from experiments.runs import (  # noqa: F401  (re-exported: the sweep's vocabulary)
    RunSpec,
    cached_evaluator,
    canonical_problem,
    grid,
    parse_names,
    parse_seeds,
    result_row,
    row_key,
    run_joint,
)
from experiments.solution_io import atomic_write
from experiments.two_step import run_two_step

RUNS_FILE = "runs.jsonl"
"""Name of the results file inside a sweep directory."""

THREAD_VARIABLES = (
    "OMP_NUM_THREADS",
    "OPENBLAS_NUM_THREADS",
    "MKL_NUM_THREADS",
    "NUMEXPR_NUM_THREADS",
    "VECLIB_MAXIMUM_THREADS",
)
"""Environment variables that cap the threads of the numerical libraries of a worker."""

ROW_SCHEMA: dict[str, tuple[str, bool]] = {
    "problem": ("string", True),
    "optimiser": ("string", True),
    "seed": ("count", True),
    "budget": ("count", True),
    "variant": ("string", False),
    "requested_options": ("object", False),
    "T": ("number?", True),
    "J": ("number?", True),
    "cost": ("number?", True),
    "feasible": ("bool", True),
    "evaluations": ("count", False),
    "wall_time": ("number", False),
    "cpu_time": ("number", False),
    "x": ("numbers", False),
    "history": ("object", True),
}
"""The fields of a row (``name -> (kind, required)``, kinds of
:data:`experiments.solution_io.SCHEMA`); a row breaking it is dropped and reported."""

ROW_KEYS = tuple(name for name, (_, required) in ROW_SCHEMA.items() if required)
"""Keys every valid row has."""

MAX_RUNS_BYTES = 128 << 20
"""Largest ``runs.jsonl`` read (128 MiB: about a thousand runs of long histories), so that a
hostile file cannot take the machine's memory."""

MAX_ROW_BYTES = 16 << 20
"""Longest line of ``runs.jsonl`` read as a row; a longer one is dropped unparsed."""

REJECTED_FILE = "runs.rejected.jsonl"
"""Where a repair of ``runs.jsonl`` keeps the lines it drops (appended, for the record)."""


VARIANTS: dict[str, Callable[[RunSpec], dict[str, Any]]] = {
    "joint": run_joint,
    "two-step": run_two_step,
}
"""Ways of running a spec: ``name -> function`` taking a :class:`RunSpec` and returning the row
of the run."""


def validate(specs: Sequence[RunSpec]) -> None:
    """Check every problem loads and every optimiser, option and run variant exists and fits,
    before anything runs: each (problem, optimiser, options) is built once
    (``optimisers.base.prepare``: option names and values, the batch's memory) and closed.

    Raises :class:`~experiments.errors.UserError` (a ``ValueError``) naming the input: an
    unknown problem (listing the shipped ones) or a bad problem file, an unknown optimiser
    (listing the choices) or one whose optional dependency is missing, a bad option, an
    unknown variant, a budget < 1 or a seed < 0.
    """
    import optimisers
    from experiments.errors import UserError, user_input
    from experiments.solution_io import load_problem
    from optimisers.base import prepare

    for spec in specs:
        if spec.variant not in VARIANTS:
            raise UserError(
                f"unknown run variant {spec.variant!r}; available: {', '.join(sorted(VARIANTS))}"
            )
        if spec.budget < 1 or spec.seed < 0:
            raise UserError(f"run {spec.label}: budget must be >= 1 and seed >= 0")
    for name in dict.fromkeys(s.optimiser for s in specs):
        with user_input(f"optimiser {name!r}"):
            optimisers.get(name)
    for problem in dict.fromkeys(s.problem for s in specs):
        with user_input(f"problem {problem!r}"):
            load_problem(problem)
    checked = set()
    for spec in specs:
        what = json.dumps([spec.problem, spec.optimiser, dict(spec.options)], sort_keys=True)
        if what in checked:  # (options may hold lists: a JSON text, not a tuple, is the key)
            continue
        checked.add(what)
        evaluator = cached_evaluator(spec.problem)
        with user_input(f"the options of optimiser {spec.optimiser!r}"):
            prepare(
                spec.optimiser,
                evaluator,
                budget=spec.budget,
                seed=spec.seed,
                options=dict(spec.options),
            ).close()


def run_one(spec: RunSpec) -> dict[str, Any]:
    """Run ``spec`` (in whatever process this is) and return its row, with ``cpu_time``: the
    CPU seconds of this process during the run (unlike ``wall_time``, blind to other load)."""
    if "torch" in sys.modules:  # an RL method in a shared worker: one thread as for BLAS
        sys.modules["torch"].set_num_threads(1)
    start = time.process_time()
    row = VARIANTS[spec.variant](spec)
    row["cpu_time"] = time.process_time() - start
    return row


# --------------------------------------------------------------------------------------------
# The results file
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class RunsFile:
    """The valid rows of a ``runs.jsonl`` and what was dropped reading it.

    ``rows`` in file order, one per key (the first kept); ``dropped_partial``: a last line
    without its newline; ``dropped_invalid``: lines that are not JSON objects fitting
    :data:`ROW_SCHEMA`; ``dropped_duplicates``: rows whose key came earlier; ``problems``:
    ``"line N: why"`` of the first few invalid lines.
    """

    path: Path
    rows: list[dict[str, Any]]
    dropped_partial: int = 0
    dropped_invalid: int = 0
    dropped_duplicates: int = 0
    problems: tuple[str, ...] = ()

    @property
    def dropped(self) -> int:
        return self.dropped_partial + self.dropped_invalid + self.dropped_duplicates

    @property
    def corrupt(self) -> int:
        """Dropped lines that were not valid rows (torn or invalid), duplicates excluded."""
        return self.dropped_partial + self.dropped_invalid

    def keys(self) -> set[str]:
        return {row_key(row) for row in self.rows}


def row_problem(row: Any) -> str | None:
    """Why ``row`` (a parsed line) is not a valid row of ``runs.jsonl``, or ``None``."""
    from experiments.solution_io import HISTORY_SCHEMA, MAX_DIMENSION, field_problem

    if not isinstance(row, dict):
        return "not a JSON object"
    problem = field_problem(row, ROW_SCHEMA)
    if problem is None:
        problem = field_problem(row["history"], HISTORY_SCHEMA, "history.")
    if problem is None and len(row.get("x", ())) > MAX_DIMENSION:
        problem = f"field 'x' has more than {MAX_DIMENSION} entries"
    if problem is None and len({len(row["history"][k]) for k in HISTORY_SCHEMA}) != 1:
        problem = "the arrays of field 'history' differ in length"
    return problem


def _parse_line(line: bytes) -> tuple[dict[str, Any] | None, str]:
    """The row of one line and ``""``, or ``None`` and why it is not one."""
    from wmm_gym.fields import FileFormatError, parse_json

    if len(line) > MAX_ROW_BYTES:
        return None, f"longer than {MAX_ROW_BYTES} bytes"
    try:
        row = parse_json(line, "row", non_finite=True)  # the schema names a non-finite field
    except FileFormatError as exc:
        return None, str(exc).removeprefix("row: ")
    problem = row_problem(row)
    return (None, problem) if problem is not None else (row, "")


def check_runs_path(path: Path | str) -> Path:
    """``path`` (a sweep folder's ``runs.jsonl``), refused when it is a link leading outside
    its folder: the sweep would read and append to a file elsewhere.

    Raises :class:`~experiments.errors.UserError` naming the link and its target.
    """
    from experiments.errors import UserError, one_line

    path = Path(path)
    if path.is_symlink():
        target = path.resolve()
        folder = path.parent.resolve()
        if folder not in target.parents:
            raise UserError(one_line(
                f"{path} is a link to {str(target)!r}, outside its folder; expected the "
                "sweep's own file (remove the link)"
            ))
    return path


def read_runs(path: Path | str, *, repair: bool = True) -> RunsFile:
    """Read ``path`` (a ``runs.jsonl``; a missing file has no rows).

    Only a regular file inside its folder is read (:func:`check_runs_path`,
    :func:`wmm_gym.fields.open_regular`), at most :data:`MAX_RUNS_BYTES`; each line is strict
    JSON within limits (:func:`wmm_gym.fields.parse_json`) checked against :data:`ROW_SCHEMA`,
    and a line that fails is dropped and counted, never fatal.

    With ``repair``, a file with dropped lines is rewritten (atomically) with the valid rows
    only, so that appending after it gives well-formed lines again; the dropped lines are
    appended to :data:`REJECTED_FILE` beside it. The file's lock
    (:func:`experiments.claims.file_lock`) is held meanwhile, so no concurrent append is lost.

    Raises :class:`~experiments.errors.UserError`: the file is a folder, FIFO or device, a
    link outside its folder, or larger than :data:`MAX_RUNS_BYTES`.
    """
    path = check_runs_path(path)
    if repair and path.exists():
        with file_lock(path):
            return _read_runs(path, repair=True)
    return _read_runs(path, repair=False)


def _lines(path: Path) -> Iterator[tuple[bytes, bool]]:
    """``(line, ended)`` of each line of the regular file ``path`` (``ended``: it had its
    newline); a line beyond :data:`MAX_ROW_BYTES` is yielded cut (it is dropped anyway)."""
    from experiments.errors import UserError, one_line
    from wmm_gym.fields import FileFormatError, open_regular

    try:
        fh = open_regular(path, "runs file (JSON lines)")
    except FileNotFoundError:
        return
    except FileFormatError as exc:
        raise UserError(one_line(exc)) from None
    with fh:
        if os.fstat(fh.fileno()).st_size > MAX_RUNS_BYTES:
            raise UserError(one_line(
                f"{path}: larger than {MAX_RUNS_BYTES} bytes; expected a smaller runs file "
                "(split the sweep into several folders)"
            ))
        while True:
            line = fh.readline(MAX_ROW_BYTES + 1)
            if not line:
                return
            if len(line) > MAX_ROW_BYTES and not line.endswith(b"\n"):
                while (rest := fh.readline(1 << 20)) and not rest.endswith(b"\n"):
                    pass
                yield line, True
                continue
            yield line.removesuffix(b"\n"), line.endswith(b"\n")


def _read_runs(path: Path, repair: bool) -> RunsFile:
    rows: list[dict[str, Any]] = []
    raw: list[bytes] = []
    rejected: list[bytes] = []
    problems: list[str] = []
    seen: set[str] = set()
    invalid = duplicates = partial = 0
    blank_tail = False
    for number, (line, ended) in enumerate(_lines(path), start=1):
        if not ended:  # a torn last line (a writer killed mid-line)
            partial += int(bool(line.strip()))
            blank_tail = not line.strip()
            if line.strip():
                rejected.append(line)
            continue
        if not line.strip():
            continue
        row, why = _parse_line(line)
        if row is None:
            invalid += 1
            rejected.append(line[:MAX_ROW_BYTES])
            if len(problems) < 3:
                problems.append(f"line {number}: {why}")
            continue
        key = row_key(row)
        if key in seen:
            duplicates += 1
            continue
        seen.add(key)
        rows.append(row)
        raw.append(line)
    runs = RunsFile(path, rows, partial, invalid, duplicates, tuple(problems))
    if repair and (runs.dropped or blank_tail):
        if rejected:
            _append(path.with_name(REJECTED_FILE), b"".join(line + b"\n" for line in rejected))
        atomic_write(path, b"".join(line + b"\n" for line in raw))
    return runs


def append_row(path: Path | str, row: Mapping[str, Any]) -> None:
    """Append ``row`` as one JSON line: one ``write`` of the line (``O_APPEND``), then ``fsync``,
    holding the file's lock (:func:`experiments.claims.file_lock`). After a torn last line
    (a writer killed mid-line) a newline comes first, so the new row stays a line of its own."""
    line = (json.dumps(row, allow_nan=False, separators=(",", ":")) + "\n").encode()
    path = check_runs_path(path)
    with file_lock(path):
        _append(path, line)


def _append(path: Path, line: bytes) -> None:
    """Append ``line`` to the regular file ``path`` (created; a link at ``path`` is refused by
    the caller or here, a FIFO or folder there is an error naming it)."""
    import stat

    from experiments.errors import UserError

    flags = os.O_RDWR | os.O_APPEND | os.O_CREAT | os.O_NONBLOCK
    try:
        fd = os.open(path, flags | (os.O_NOFOLLOW if path.name == REJECTED_FILE else 0), 0o644)
    except OSError as exc:
        if exc.errno in (errno.EISDIR, errno.ELOOP):
            raise UserError(f"{path}: {exc.strerror}; expected a regular file to append to"
                            ) from None
        raise
    if not stat.S_ISREG(os.fstat(fd).st_mode):
        os.close(fd)
        raise UserError(f"{path}: not a regular file; expected a regular file to append to")
    try:
        size = os.fstat(fd).st_size
        if size and os.pread(fd, 1, size - 1) != b"\n":
            line = b"\n" + line
        written = os.write(fd, line)
        while written < len(line):  # a regular file takes it whole; this is only a safeguard
            written += os.write(fd, line[written:])
        os.fsync(fd)
    finally:
        os.close(fd)


# --------------------------------------------------------------------------------------------
# Running the grid
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class SweepSummary:
    """What :func:`run_sweep` did: runs ``ran`` now, ``skipped`` (already in the file, or
    finished meanwhile by a concurrent sweep), ``dropped`` corrupt lines removed,
    ``duplicates``: rows of a run already in the file, removed; ``elsewhere``: labels of runs
    left to a concurrent sweep that holds their claim; ``failed``: ``(label, message)`` of runs
    that raised; ``problems``: ``"line N: why"`` of the first corrupt lines dropped."""

    path: Path
    ran: int
    skipped: int
    dropped: int
    failed: tuple[tuple[str, str], ...] = ()
    duplicates: int = 0
    elsewhere: tuple[str, ...] = ()
    problems: tuple[str, ...] = ()


@contextlib.contextmanager
def single_threaded_children() -> Iterator[None]:
    """Set :data:`THREAD_VARIABLES` to 1 in ``os.environ`` for processes started inside.

    This process's libraries are loaded already and keep their threads; children spawned
    meanwhile read the variables when they load numpy.
    """
    saved = {name: os.environ.get(name) for name in THREAD_VARIABLES}
    os.environ.update({name: "1" for name in THREAD_VARIABLES})
    try:
        yield
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value


def ignore_interrupts(parent: int | None = None) -> None:
    """Workers leave Ctrl-C to the parent, which stops them (no traceback from each worker).

    On Linux a worker also asks to be sent ``SIGTERM`` when its parent dies
    (``prctl(PR_SET_PDEATHSIG)``), so no worker outlives a sweep killed outright (``kill -9``);
    one whose parent (pid ``parent``) died before the request took effect exits at once. A
    sweep stopped by ``SIGTERM`` or Ctrl-C terminates its workers itself."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    if sys.platform.startswith("linux"):
        import ctypes

        try:
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(1, signal.SIGTERM, 0, 0, 0)  # PR_SET_PDEATHSIG = 1
        except (OSError, AttributeError):  # no prctl: the parent's clean-up still applies
            pass
    if parent is not None and os.getppid() != parent:
        os._exit(1)


def spawn_pool(workers: int) -> Any:
    """A ``ProcessPoolExecutor`` of ``workers`` spawned processes that ignore Ctrl-C; start it
    inside :func:`single_threaded_children` for one BLAS thread per worker."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    return ProcessPoolExecutor(
        max_workers=workers,
        mp_context=multiprocessing.get_context("spawn"),
        initializer=ignore_interrupts,
        initargs=(os.getpid(),),
    )


class _Serial:
    """Runs each spec in this process when it is submitted (a window of one run)."""

    window = 1

    def submit(self, spec: RunSpec) -> Any:
        from concurrent.futures import Future

        future: Future = Future()
        try:
            future.set_result(run_one(spec))
        except Exception as exc:  # noqa: BLE001  (a failed run is reported, the sweep goes on)
            future.set_exception(exc)
        return future

    def wait(self, futures: Sequence[Any]) -> list[Any]:
        return list(futures)

    def close(self, cancel: bool) -> None:
        pass


class _Pool:
    """Runs specs in ``workers`` spawned local processes (one BLAS thread each)."""

    def __init__(self, workers: int) -> None:
        self.window = workers
        # the pool spawns its processes on demand: keep the variables set while it lives
        self._threads = contextlib.ExitStack()
        self._threads.enter_context(single_threaded_children())
        self._pool = spawn_pool(workers)

    def submit(self, spec: RunSpec) -> Any:
        return self._pool.submit(run_one, spec)

    def wait(self, futures: Sequence[Any]) -> list[Any]:
        from concurrent.futures import FIRST_COMPLETED, wait

        return list(wait(futures, return_when=FIRST_COMPLETED).done)

    def close(self, cancel: bool) -> None:
        if cancel:  # Ctrl-C (or a failure here): stop the workers now
            for process in list((getattr(self._pool, "_processes", None) or {}).values()):
                process.terminate()
            self._pool.shutdown(wait=False, cancel_futures=True)
        else:
            self._pool.shutdown(wait=True)
        self._threads.close()


class _Dask:
    """Runs specs on the Dask scheduler at ``address``, as many at a time as it has threads."""

    def __init__(self, address: str) -> None:
        try:
            from dask.distributed import Client
        except ImportError as exc:  # pragma: no cover - dask is a dependency
            raise ImportError(f"--scheduler needs dask.distributed: {exc}") from exc
        try:
            self._client = Client(address, timeout=10)
        except OSError as exc:
            from experiments.errors import UserError

            raise UserError(f"cannot connect to the Dask scheduler at {address!r}: {exc}") from None
        self.window = max(1, sum(self._client.nthreads().values()))
        self._submitted = 0

    def submit(self, spec: RunSpec) -> Any:
        self._submitted += 1
        key = f"wmm-run-{os.getpid()}-{self._submitted}-{spec.label}"
        return self._client.submit(run_one, spec, pure=False, key=key)

    def wait(self, futures: Sequence[Any]) -> list[Any]:
        from dask.distributed import wait

        return list(wait(futures, return_when="FIRST_COMPLETED").done)

    def close(self, cancel: bool) -> None:
        try:
            if cancel:
                self._client.cancel(list(self._client.futures))
        finally:
            self._client.close()


class _ClaimedRuns:
    """Runs ``todo`` on a runner, claiming each run just before it starts (at most the
    runner's window at a time), so concurrent sweeps on the folder share the runs; appends
    each row, then marks its claim done. The counts make the :class:`SweepSummary`."""

    def __init__(self, todo: Sequence[RunSpec], out: Path, runner: Any) -> None:
        self.queue = list(reversed(todo))
        self.path = out / RUNS_FILE
        self.claims = Claims(out)
        self.runner = runner
        self.running: dict[Any, tuple[RunSpec, Any]] = {}
        self.ran = self.finished_elsewhere = 0
        self.failed: list[tuple[str, str]] = []
        self.elsewhere: list[str] = []

    def _finished_elsewhere(self, spec: RunSpec) -> bool:
        """A ``.done`` marker: the row is in the file unless the file was replaced since."""
        if not self.claims.done(spec.key()):
            return False
        if spec.key() in read_runs(self.path, repair=False).keys():
            return True
        self.claims.forget(spec.key())  # a stale marker (runs.jsonl was removed or edited)
        return False

    def fill(self, bar: Any) -> None:
        while self.queue and len(self.running) < self.runner.window:
            spec = self.queue.pop()
            claim = self.claims.take(spec.key())
            if claim is None:
                self.elsewhere.append(spec.label)
                owner = self.claims.owner(spec.key())
                bar.done(spec.label, f"left to the sweep running it ({owner or 'elsewhere'})")
            elif self._finished_elsewhere(spec):
                claim.release()
                self.finished_elsewhere += 1
                bar.done(spec.label, "finished meanwhile by another sweep")
            else:
                try:
                    self.running[self.runner.submit(spec)] = (spec, claim)
                except BaseException:
                    claim.release()
                    raise

    def collect(self, future: Any, bar: Any, on_row: Any) -> None:
        spec, claim = self.running.pop(future)
        try:
            row = future.result()
        except Exception as exc:  # noqa: BLE001  (a failed run is reported, the sweep goes on)
            claim.release()
            self.failed.append((spec.label, f"{type(exc).__name__}: {exc}"))
            bar.failed(spec.label, f"{type(exc).__name__}: {exc}")
            return
        try:
            append_row(self.path, row)
        except BaseException:
            claim.release()
            raise
        claim.finish()
        self.ran += 1
        if on_row is not None:
            on_row(row)
        bar.done(spec.label, "infeasible" if not row["feasible"] else f"J={row['J']:.3f}")

    def release_all(self) -> None:
        for _, claim in self.running.values():
            claim.release()
        self.running.clear()


def pending(specs: Sequence[RunSpec], out_dir: Path | str) -> tuple[list[RunSpec], RunsFile]:
    """The specs not yet in ``out_dir/runs.jsonl`` (duplicates removed) and the file's state
    (after dropping corrupt lines and duplicate rows)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    runs = read_runs(out / RUNS_FILE)
    done = runs.keys()
    todo = {}
    for spec in specs:
        if spec.key() not in done:
            todo.setdefault(spec.key(), spec)
    return list(todo.values()), runs


def _runner(workers: int, scheduler: str | None, runs: int) -> Any:
    if scheduler:
        return _Dask(scheduler)
    if workers > 1 and runs > 1:
        return _Pool(min(workers, runs))
    return _Serial()


def run_sweep(
    specs: Sequence[RunSpec],
    out_dir: Path | str,
    *,
    workers: int = 1,
    scheduler: str | None = None,
    progress: bool = True,
    on_row: Callable[[dict[str, Any]], None] | None = None,
) -> SweepSummary:
    """Run the specs not yet in ``out_dir/runs.jsonl``, appending each row as it finishes.

    Each run is claimed (:mod:`experiments.claims`) just before it starts, so sweeps started
    at once on the same folder (here or on other machines sharing it) split the grid between
    them and no run is done twice; a run claimed by a live concurrent sweep is left to it
    (``SweepSummary.elsewhere``), one whose sweep died is taken over.

    Parameters
    ----------
    specs : the runs (see :func:`grid`); validate them first with :func:`validate`.
    out_dir : the sweep directory (created).
    workers : local processes (1: run here, serially). Ignored with ``scheduler``.
    scheduler : address of a Dask scheduler (``"tcp://host:8786"``) to run on instead.
    progress : show progress (:class:`experiments.progress.Progress`: a bar on a terminal,
        a line per finished run otherwise).
    on_row : called with each new row after it is written.

    Returns
    -------
    SweepSummary
        On ``KeyboardInterrupt`` the rows written so far stay; the interrupt propagates.
    """
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    out = Path(out_dir)
    todo, runs = pending(specs, out)
    skipped = len({s.key() for s in specs}) - len(todo)
    runner = _runner(workers, scheduler, len(todo))
    state = _ClaimedRuns(todo, out, runner)
    with Progress(len(todo), enabled=progress) as bar:
        try:
            state.fill(bar)
            while state.running:
                for future in runner.wait(list(state.running)):
                    state.collect(future, bar, on_row)
                state.fill(bar)
        except BaseException:
            state.release_all()
            runner.close(cancel=True)
            raise
        runner.close(cancel=False)
    return SweepSummary(
        out / RUNS_FILE,
        state.ran,
        skipped + state.finished_elsewhere,
        runs.corrupt,
        tuple(state.failed),
        runs.dropped_duplicates,
        tuple(state.elsewhere),
        runs.problems,
    )
