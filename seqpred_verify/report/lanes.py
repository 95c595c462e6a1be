"""``seqpred-verify reproduce``: the paper's reports built side by side in lanes (this process and spawned workers).

A case is three tasks: its checks (:func:`~seqpred_verify.report.build.design_checks`), its runs
(:func:`~seqpred_verify.report.build.case_runs`: the simulations, the stage table, the m-scan and three figures,
none of which needs the checks) and its finish (:func:`~seqpred_verify.report.build.finish`: the stage figure,
which draws the certified rates, and ``data.json``, then the report written). A lane is one process: lane 0 is
this one, lanes 1.. are spawned workers, each a pool of one process, so that a case's runs and finish share a
process (the runs stay there, ``_HELD``: tens of MB that need not cross a pipe). Lane 0 takes the checks first
and then the last cases' runs; the other lanes take the first cases' runs, or checks while no case's kernel is
ready (a cold compile). A case's finish waits for its checks; lane 0 takes every check before any runs, and a check
waits for nothing, so every check a finish waits for gets computed. Every lane is kept busy to the end, and each
process loads only the kernels of the cases it runs (the Lur'e kernel in the worker that builds the pendulum cases,
the checks' solvers in this process).

This module imports the report machinery only inside its functions: :func:`reproduce` spawns the workers first, so
that their imports (numpy, scipy, Matplotlib, numba: about 3 s) overlap this process's own.
"""

from __future__ import annotations

import collections
import concurrent.futures
import contextlib
import functools
import gc
import os
import subprocess
import sys
import threading
from collections.abc import Callable, Iterator, Mapping, Sequence
from typing import TYPE_CHECKING, Any, TextIO, cast

from .._validate import positive_int

if TYPE_CHECKING:
    from ..control.examples import Example
    from ..verdict import Check
    from .build import CaseRuns, Report

__all__ = ["reproduce"]

_HELD: dict[str, tuple[CaseRuns, Any]] = {}
"""In a lane's process: the runs (and the progress display) of the cases whose finish is still to come, by name."""


def reproduce(
    out_root: str | os.PathLike[str] = "reports",
    names: Sequence[str] | None = None,
    *,
    show_progress: bool | None = None,
    compile_ahead: bool = True,
    jobs: int | None = None,
    **options: Any,
) -> dict[str, Report]:
    """Build the paper's reports into ``out_root/<name>/`` (default: :data:`~seqpred_verify.report.build.PAPER_CASES`).

    Parameters
    ----------
    out_root : path
        Each case's report goes to ``out_root/<name>/`` (written atomically,
        :func:`~seqpred_verify.report.build.write_report`).
    names : sequence of str, optional
        The cases, as :func:`~seqpred_verify.control.examples.load_example` specs.
    show_progress : bool, optional
        As ``Progress(enabled=...)``; with several lanes each prints log lines (two bars would overwrite each other
        on one terminal).
    compile_ahead : bool
        Compile the closed-loop kernels the cases run on (:func:`~seqpred_verify.report.build.report_engine`) that
        numba's on-disk cache lacks in background processes: the Lur'e kernel while the checks run (every Lur'e
        case's runs wait for it), the traced kernels of the later cases while the first ones are built (a case's runs
        wait for its kernel). A cold compile takes one core for tens of seconds.
    jobs : int, optional
        Lanes building cases side by side (default: the CPUs this process may use, at most one per case): this
        process and ``jobs - 1`` spawned workers (module docstring); ``1`` builds the cases one after another in
        this process. Workers are spawned, not forked: a forked child inherits this process's solver and BLAS
        threads as locks held by no thread (a forked worker hung for good after a report built in this process),
        and spawned ones are this process's children (their CPU time counts in its ``RUSAGE_CHILDREN``, as
        ``benchmarks/bench_reproduce.py`` measures it).
    **options
        For :func:`~seqpred_verify.report.build.collect`.

    Returns
    -------
    dict of str to Report
        By name, in the order of ``names``. The reports do not depend on ``jobs``, ``compile_ahead`` or which lane
        built a case: a case depends only on its own inputs and seeds, and the same kernel is compiled either way.
    """
    from ..control.examples import PAPER_CASES

    wanted = positive_int("jobs", len(os.sched_getaffinity(0)) if jobs is None else jobs)
    cases = list(PAPER_CASES if names is None else names)
    workers = [_spawn() for _ in range(min(wanted, len(cases)) - 1)]  # first: their imports overlap ours
    try:
        return _reproduce(out_root, cases, workers, show_progress, compile_ahead, options)
    finally:
        for pool in workers:
            pool.shutdown(wait=True, cancel_futures=True)


def _spawn() -> concurrent.futures.ProcessPoolExecutor:
    """A worker lane: a pool of one spawned process, started at once on :func:`_prepare`."""
    import multiprocessing

    pool = concurrent.futures.ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn"))
    pool.submit(_prepare)
    return pool


def _prepare() -> None:
    """A worker's first task: import what the reports use (Matplotlib with :mod:`.build`, numba) while this process
    does its own start; then freeze those objects out of the garbage collector's passes (:func:`gc.freeze`: the
    worker lives for one ``reproduce``)."""
    from ..control import fast
    from . import build  # noqa: F401

    fast.numba_available()
    gc.freeze()


def _reproduce(
    out_root: str | os.PathLike[str],
    names: list[str],
    workers: list[concurrent.futures.ProcessPoolExecutor],
    show_progress: bool | None,
    compile_ahead: bool,
    options: Mapping[str, Any],
) -> dict[str, Report]:
    from threadpoolctl import threadpool_limits

    from .._progress import Progress
    from ..control.examples import load_example

    cases = [(name, load_example(name)) for name in names]
    kernels = _Kernels(cases, options.get("T"), options.get("h_max", 0.01), compile_ahead)
    show = Progress(1, "", enabled=show_progress).enabled  # resolved here: a worker does not inherit log_lines()
    lines = bool(workers)
    plan = _Plan(names, len(workers) + 1, kernels)
    seed = options.get("seed")
    reports: dict[str, Report] = {}

    def lane(index: int, run: Callable[..., Any]) -> None:
        while (task := plan.next(index)) is not None:
            kind, name = task
            if kind == "checks":
                plan.checked(name, functools.partial(run, _checks, name, seed, show, lines))
                continue
            kernels.wait(name)
            run(_runs, name, show, lines, options)
            reports[name] = run(_finish, name, out_root, plan.checks(name))

    threads = [
        threading.Thread(target=plan.guard, args=(lane, i + 1, _remote(pool)), daemon=True)
        for i, pool in enumerate(workers)
    ]
    try:
        for thread in threads:  # before this process imports the rest of the report machinery
            thread.start()
        with threadpool_limits(limits=1, user_api="blas"), _frozen():  # BLAS as build_report: small matrices
            plan.guard(lane, 0, _local)
        for thread in threads:
            thread.join()
        plan.raise_failure()
        return {name: reports[name] for name in names}
    finally:
        plan.stop()
        kernels.stop()


@contextlib.contextmanager
def _frozen() -> Iterator[None]:
    """The report machinery imported, and every object then alive left out of the garbage collector's full passes
    until the end (:func:`gc.freeze`, undone by :func:`gc.unfreeze`): the imported modules are most of the objects
    (a jobs=1 reproduce spent 0.67 s in 6 full collections, 0.23 s with them frozen). A caller that froze objects
    of its own keeps its choice: nothing is frozen or unfrozen then."""
    from . import build  # noqa: F401

    if gc.get_freeze_count():
        yield
        return
    gc.freeze()
    try:
        yield
    finally:
        gc.unfreeze()


def _local(func: Callable[..., Any], *args: Any) -> Any:
    return func(*args)


def _remote(pool: concurrent.futures.ProcessPoolExecutor) -> Callable[..., Any]:
    return lambda func, *args: pool.submit(func, *args).result()


class _Plan:
    """Which task each lane runs next (module docstring), the checks' results, and the first failure of a lane."""

    def __init__(self, names: Sequence[str], lanes: int, kernels: _Kernels) -> None:
        self.lock = threading.Lock()
        self.todo_checks = collections.deque(names)
        self.todo_runs = collections.deque(names)
        self.lanes = lanes
        self.kernels = kernels
        self.results: dict[str, concurrent.futures.Future[tuple[Check, ...]]] = {
            name: concurrent.futures.Future() for name in names
        }
        self.failure: BaseException | None = None

    def next(self, lane: int) -> tuple[str, str] | None:
        """``("checks", name)``, ``("runs", name)`` (its finish follows in the same lane) or None (nothing left)."""
        with self.lock:
            if self.failure is not None:
                return None
            if lane == 0:  # this process: the checks first, then the cases from the end
                if self.todo_checks:
                    return "checks", self.todo_checks.popleft()
                if self.todo_runs:
                    return "runs", self.todo_runs.pop() if self.lanes > 1 else self.todo_runs.popleft()
                return None
            if self.todo_runs and self.kernels.ready(self.todo_runs[0]):  # its finish waits for its checks, if need be
                return "runs", self.todo_runs.popleft()
            if self.todo_checks:  # no case can start its runs yet (a kernel compiles): help with the checks
                return "checks", self.todo_checks.popleft()
            return ("runs", self.todo_runs.popleft()) if self.todo_runs else None

    def checked(self, name: str, compute: Callable[[], tuple[Check, ...]]) -> None:
        """Compute a case's checks into its future (an error too: its finish then raises it)."""
        try:
            self.results[name].set_result(compute())
        except BaseException as exc:
            self.results[name].set_exception(exc)
            raise

    def checks(self, name: str) -> tuple[Check, ...]:
        return self.results[name].result()

    def guard(self, lane: Callable[[int, Callable[..., Any]], None], index: int, run: Callable[..., Any]) -> None:
        """Run a lane; its first error stops every lane (each after its current task) and is raised at the end."""
        try:
            lane(index, run)
        except BaseException as exc:
            with self.lock:
                self.failure = self.failure or exc
            if index == 0:
                raise

    def raise_failure(self) -> None:
        if self.failure is not None:
            raise self.failure

    def stop(self) -> None:
        """No new task for any lane; a finish waiting for checks that will not come raises."""
        with self.lock:
            self.failure = self.failure or RuntimeError("reproduce stopped")
        for future in self.results.values():
            if not future.done():
                future.set_exception(RuntimeError("reproduce stopped before these checks were computed"))


class _Kernels:
    """The background compiles of the cases' closed-loop kernels (``compile_ahead``), and whether each case's is
    in numba's cache yet."""

    def __init__(self, cases: Sequence[tuple[str, Example]], T: float | None, h_max: float, ahead: bool) -> None:
        from .engines import report_engine

        engines = {name: report_engine(ex.design, ex.report_T if T is None else T, h_max) for name, ex in cases}
        self.procs: dict[str, subprocess.Popen[bytes]] = {}
        if not ahead:
            return
        lure = _lure_ahead([name for name, _ in cases if engines[name] == "lure"])
        if lure is not None:
            self.procs.update((name, lure) for name in engines if engines[name] == "lure")
        traced = _traced_ahead([(name, ex) for name, ex in cases[1:] if engines[name] == "compiled"])
        if traced is not None:
            self.procs.update(traced)

    def ready(self, name: str) -> bool:
        proc = self.procs.get(name)
        return proc is None or proc.poll() is not None

    def wait(self, name: str) -> None:
        """Until the case's background compile exited (whatever it exits with: the case compiles the kernel itself
        if it failed)."""
        proc = self.procs.get(name)
        if proc is not None:
            proc.wait()

    def stop(self) -> None:
        for proc in set(self.procs.values()):
            proc.kill()
            proc.wait()


def _background(code: str) -> subprocess.Popen[bytes]:
    """``python -c code`` with this checkout of the package importable, silent (a compile takes one core)."""
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([root, *filter(None, [os.environ.get("PYTHONPATH")])]))
    return subprocess.Popen([sys.executable, "-c", code], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def _lure_ahead(lure: Sequence[str]) -> subprocess.Popen[bytes] | None:
    """A background process compiling the one-lane Lur'e kernel (:func:`_compile_lure_kernel`, on the first case that
    runs on it) when some case runs on it and numba's on-disk cache lacks it, else None."""
    from ..integrate import _lanes

    kern = _lanes.kernel(1)
    if not lure or kern.signatures or _lanes.cache_state(kern)[0]:
        return None
    return _background(f"from seqpred_verify.report import lanes; lanes._compile_lure_kernel({lure[0]!r})")


def _compile_lure_kernel(name: str) -> None:
    """Compile the one-lane Lur'e kernel into numba's cache: a short simulation of one trajectory of case ``name``
    (the kernel is the same for every Lur'e design; the reports' batches of 13 run on it)."""
    import numpy as np

    from ..control.examples import load_example
    from ..control.simulate import simulate
    from ..model.history import ConstantHistory

    ex = load_example(name)
    x0 = ConstantHistory(ex.x_history(np.zeros(1))[:1, 0])
    simulate(ex.design, x0, ex.z_history, T=min(ex.T, 2 * ex.design.window), engine="lure")


def _traced_ahead(cases: Sequence[tuple[str, Example]]) -> dict[str, subprocess.Popen[bytes]] | None:
    """A background process (``seqpred_verify.control.simulate.warmup``) compiling the traced kernels of the
    ``(name, example)`` cases that numba's on-disk cache lacks, by name (one process for all), or None."""
    from ..control.fast import traced_kernel_cached

    todo = [name for name, ex in cases if not traced_kernel_cached(ex.design)]
    if not todo:
        return None
    proc = _background(f"from seqpred_verify.control.simulate import warmup; warmup({todo!r})")
    return dict.fromkeys(todo, proc)


# ------------------------------------------------------------------------------------------------ the tasks


def _stream(lines: bool) -> TextIO | None:
    """The progress stream of a task: log lines when several lanes share stderr, else None (the default)."""
    return cast(TextIO, _LineStream(sys.stderr)) if lines else None


class _LineStream:
    """A stderr that is not a terminal: several lanes' progress as log lines, not bars on one line."""

    def __init__(self, stream: TextIO) -> None:
        self.stream = stream

    def write(self, text: str) -> int:
        return self.stream.write(text)

    def flush(self) -> None:
        self.stream.flush()

    def isatty(self) -> bool:
        return False


def _blas_one_thread() -> Any:
    from threadpoolctl import threadpool_limits

    return threadpool_limits(limits=1, user_api="blas")


def _checks(name: str, seed: int | None, show: bool | None, lines: bool) -> tuple[Check, ...]:
    """A case's checks (:func:`~seqpred_verify.report.build.design_checks`, BLAS on one thread; ``seed`` None: the
    reports' default)."""
    from .._progress import Progress
    from ..control.examples import load_example
    from .build import DEFAULT_SEED, design_checks

    bar = Progress(1, f"{name} checks", stream=_stream(lines), enabled=show)
    with _blas_one_thread():
        checks = design_checks(load_example(name).design, seed=DEFAULT_SEED if seed is None else seed)
    bar.step("done")
    bar.close()
    return checks


def _runs(name: str, show: bool | None, lines: bool, options: Mapping[str, Any]) -> None:
    """A case's runs (:func:`~seqpred_verify.report.build.case_runs`), held in this process for its finish; the
    GAS criterion from its linearisation checks (the rest of its checks may still be under way elsewhere)."""
    from .._progress import Progress
    from ..control.examples import load_example
    from .build import case_runs, exponential, linearisation_checks, report_steps

    example = load_example(name)
    bar = Progress(report_steps(example, options.get("m_search", True)), name, stream=_stream(lines), enabled=show)
    bar.step("checks")
    with _blas_one_thread():
        lin = exponential(linearisation_checks(example.design))
        runs = case_runs(example, exponential=lin, progress=bar, **options)
    _HELD[name] = (runs, bar)


def _finish(name: str, out_root: str | os.PathLike[str], checks: Sequence[Check]) -> Report:
    """A case's finish in the process that holds its runs (:func:`~seqpred_verify.report.build.finish`), written to
    ``out_root/name``."""
    from .build import finish, write_report

    runs, bar = _HELD.pop(name)
    with _blas_one_thread():
        report = finish(runs, checks, bar)
    write_report(report, os.path.join(out_root, name))
    bar.close()
    return report
