"""Nothing lost: reports replaced whole, results files appended whole, under interrupts and a full disk.

Issue #18 item 5: ``write_report`` wrote its files in place one after another, so SIGINT during ``reproduce``
left ``data.json`` at 0 bytes, an interrupted re-run over a complete folder turned a valid ``data.json`` into 0
bytes beside the old HTML and PNGs, and a full disk left a mixed old/new folder.

The oracle everywhere: after any interrupt or failure a report folder holds exactly the old files or exactly
the new ones (names and bytes), no temporary folder is left beside it, and a results file holds exactly its old
bytes or its old bytes plus whole records. Interrupts are delivered as real ``SIGINT`` signals
(``signal.raise_signal``) at every line executed in the writing code (a trace function counts the lines); the
disk is made full by an ``os.write`` that fails with ``ENOSPC`` at each write in turn, and for real by a file
size limit (``RLIMIT_FSIZE``) in a subprocess. The slow tests send ``SIGINT`` to ``reproduce`` and ``sweep``
subprocesses at 20 random moments each.
"""

from __future__ import annotations

import dataclasses
import errno
import json
import os
import pickle
import random
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from types import FrameType
from typing import Any

import pytest

from seqpred_verify import _atomic
from seqpred_verify.errors import InputError
from seqpred_verify.report import build
from seqpred_verify.report.document import Report
from seqpred_verify.verify.sweep import SweepSpec, load_records, run_sweep


@pytest.fixture(autouse=True)
def _python_sigint_handler():
    """Python's own SIGINT handler during each test: a process started with SIGINT ignored (a background job of a
    non-interactive shell, as some CI runners start their steps) never gets KeyboardInterrupt otherwise."""
    before = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, before)


ROOT = Path(__file__).resolve().parents[1]
ATOMIC = str(Path(_atomic.__file__).resolve())
WRITE_REPORT = build.write_report.__code__


@pytest.fixture(scope="module")
def reports() -> tuple[Report, Report]:
    """An old and a new report of linear-scalar (the new one differs in data.json, report.md and report.html)."""
    old = build.collect("linear-scalar", T=10.0, n_random=1, m_search=False)
    example = {**old.data["example"], "title": old.data["example"]["title"] + " (revised)"}
    return old, dataclasses.replace(old, data={**old.data, "example": example})


def _files(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def _expected(report: Report, tmp: Path) -> dict[str, bytes]:
    build.write_report(report, tmp)
    return _files(tmp)


def _leftovers(parent: Path) -> list[str]:
    return sorted(p.name for p in parent.iterdir() if p.name.startswith(".")) if parent.exists() else []


def _lines_run(call: Callable[[], object], at: int | None) -> int:
    """Run ``call``, counting the lines executed by ``write_report`` itself and in ``_atomic``; deliver SIGINT at
    line ``at``."""
    count = 0

    def tracer(frame: FrameType, event: str, arg: Any) -> Any:
        nonlocal count
        if frame.f_code is not WRITE_REPORT and frame.f_code.co_filename != ATOMIC:
            return None  # no line events elsewhere (rendering runs at full speed)
        if event == "line":
            count += 1
            if count == at:
                signal.raise_signal(signal.SIGINT)
        return tracer

    sys.settrace(tracer)
    try:
        call()
    finally:
        sys.settrace(None)
    return count


def _moments(total: int, every: bool) -> list[int]:
    """Every line, or (the default suite) 15 of them, seeded, with the first and the last."""
    if every or total <= 15:
        return list(range(1, total + 1))
    return sorted({1, total, *random.Random(0).sample(range(2, total), 13)})


EVERY = [pytest.param(False, id="15-lines"), pytest.param(True, id="every-line", marks=pytest.mark.slow)]


def test_a_report_replaces_the_folder_whole(reports: tuple[Report, Report], tmp_path: Path) -> None:
    old, new = reports
    out = tmp_path / "r" / "linear-scalar"
    paths = build.write_report(old, out)
    assert set(paths) == {"data", "markdown", "html", "transient", "prediction", "stages", "property"}
    assert all(Path(p).is_file() and Path(p).parent == out for p in paths.values())
    assert json.loads(Path(paths["data"]).read_text()) == old.data
    build.write_report(new, out)
    assert _files(out) == _expected(new, tmp_path / "ref") and _leftovers(out.parent) == []


@pytest.mark.parametrize("every", EVERY)
@pytest.mark.parametrize("exchange", [True, False], ids=["renameat2", "two renames"])
def test_sigint_anywhere_leaves_the_old_or_the_new_report(
    reports: tuple[Report, Report], tmp_path: Path, monkeypatch: pytest.MonkeyPatch, exchange: bool, every: bool
) -> None:
    old, new = reports
    if not exchange:
        monkeypatch.setattr(_atomic, "_exchange", lambda a, b: False)
    want_old, want_new = _expected(old, tmp_path / "old"), _expected(new, tmp_path / "new")
    out = tmp_path / "out" / "linear-scalar"
    build.write_report(old, out)
    total = _lines_run(lambda: build.write_report(new, out), None)
    assert total > 20
    outcomes = {"old": 0, "new": 0}
    for at in _moments(total, every):
        build.write_report(old, out)
        try:
            _lines_run(lambda: build.write_report(new, out), at)
        except KeyboardInterrupt:
            pass
        files = _files(out)
        assert files in (want_old, want_new), f"SIGINT at line {at}: a mixed folder {sorted(files)}"
        assert _leftovers(out.parent) == [], f"SIGINT at line {at}"
        outcomes["old" if files == want_old else "new"] += 1
    assert outcomes["old"] and outcomes["new"]  # interrupts before and after the exchange were both delivered


def test_sigint_on_a_first_write_leaves_nothing_or_the_report(reports: tuple[Report, Report], tmp_path: Path) -> None:
    _, new = reports
    want = _expected(new, tmp_path / "ref")
    out = tmp_path / "fresh" / "linear-scalar"
    total = _lines_run(lambda: build.write_report(new, tmp_path / "count"), None)
    for at in _moments(total, False):
        try:
            _lines_run(lambda: build.write_report(new, out), at)
        except KeyboardInterrupt:
            pass
        assert not out.exists() or _files(out) == want, f"SIGINT at line {at}"
        assert _leftovers(out.parent) == []
        if out.exists():
            for p in out.iterdir():
                p.unlink()
            out.rmdir()


class FullDisk:
    """``os.write`` to files under ``root`` that fills the disk at write number ``at``: that write stores half its
    bytes (a short write; with ``short=False`` it raises at once), every later one raises ``OSError(ENOSPC)``."""

    def __init__(self, monkeypatch: pytest.MonkeyPatch, root: Path, at: int, short: bool = True) -> None:
        self.root, self.at, self.short, self.count = str(root.resolve()), at, short, 0
        self.real = os.write
        monkeypatch.setattr(os, "write", self.write)

    def write(self, fd: int, data: Any) -> int:
        try:
            target = os.readlink(f"/proc/self/fd/{fd}")
        except OSError:
            target = ""
        if not target.startswith(self.root):
            return self.real(fd, data)
        self.count += 1
        if self.count > self.at or (self.count == self.at and not self.short):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        if self.count == self.at:
            return self.real(fd, bytes(data)[: max(len(data) // 2, 1)])
        return self.real(fd, data)


linux_only = pytest.mark.skipif(not os.path.isdir("/proc/self/fd"), reason="needs /proc/self/fd")


@linux_only
def test_a_full_disk_leaves_the_old_report(
    reports: tuple[Report, Report], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    old, new = reports
    want_old = _expected(old, tmp_path / "old")
    out = tmp_path / "out" / "linear-scalar"
    build.write_report(old, out)
    writes = 0
    for at in range(1, 64):
        with monkeypatch.context() as m:
            disk = FullDisk(m, out.parent, at)
            try:
                build.write_report(new, out)
            except OSError as exc:
                assert exc.errno == errno.ENOSPC
            else:
                writes = disk.count
                break
        assert _files(out) == want_old and _leftovers(out.parent) == [], f"disk full at write {at}"
    assert writes >= 7  # every file was written at least once: each write was a point of failure above


def test_a_real_file_size_limit_leaves_the_old_report(reports: tuple[Report, Report], tmp_path: Path) -> None:
    """The same with the kernel's own error: RLIMIT_FSIZE below the largest file (EFBIG), in a subprocess."""
    resource = pytest.importorskip("resource")
    old, new = reports
    want_old = _expected(old, tmp_path / "old")
    out = tmp_path / "out" / "linear-scalar"
    build.write_report(old, out)
    (tmp_path / "new.pickle").write_bytes(pickle.dumps(new))
    largest = max(len(v) for v in _expected(new, tmp_path / "new").values())
    script = f"""
import pickle, resource, signal
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
resource.setrlimit(resource.RLIMIT_FSIZE, ({largest // 2}, {largest // 2}))
from seqpred_verify.report.build import write_report
try:
    write_report(pickle.load(open({str(tmp_path / "new.pickle")!r}, "rb")), {str(out)!r})
except OSError as exc:
    raise SystemExit(f"errno {{exc.errno}}")
"""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    run = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True, timeout=300)
    assert run.returncode == 1 and run.stderr.strip().endswith(f"errno {errno.EFBIG}"), run.stderr[-2000:]
    assert resource.RLIMIT_FSIZE
    assert _files(out) == want_old and _leftovers(out.parent) == []


def test_a_folder_with_other_files_is_refused(reports: tuple[Report, Report], tmp_path: Path) -> None:
    old, _ = reports
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("keep me")
    (out / "data.json").write_text("{}")
    with pytest.raises(InputError, match=r"out_dir=.*holds entries this write does not own \(notes.txt\)"):
        build.write_report(old, out)
    assert _files(out) == {"data.json": b"{}", "notes.txt": b"keep me"}
    file = tmp_path / "file"
    file.write_text("x")
    with pytest.raises(InputError, match="is a file, not a folder"):
        build.write_report(old, file)


def test_a_symbolic_link_is_followed_and_the_mode_kept(reports: tuple[Report, Report], tmp_path: Path) -> None:
    old, new = reports
    real = tmp_path / "real"
    build.write_report(old, real)
    real.chmod(0o750)
    link = tmp_path / "link"
    link.symlink_to(real, target_is_directory=True)
    build.write_report(new, link)
    assert link.is_symlink() and _files(real) == _expected(new, tmp_path / "ref")
    assert real.stat().st_mode & 0o777 == 0o750
    umask = os.umask(0)
    os.umask(umask)
    assert all(p.stat().st_mode & 0o777 == 0o666 & ~umask for p in real.iterdir())


# ------------------------------------------------------------------------------------------------ appending lines


@linux_only
@pytest.mark.parametrize("short", [True, False], ids=["short-write", "no-write"])
def test_append_never_leaves_a_partial_line(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, short: bool) -> None:
    path = tmp_path / "log.jsonl"
    _atomic.create(str(path), b"header\n")
    fd = os.open(path, os.O_WRONLY | os.O_APPEND)
    try:
        _atomic.append(fd, b"one\n")
        with monkeypatch.context() as m:
            FullDisk(m, tmp_path, 1, short)
            with pytest.raises(OSError) as info:
                _atomic.append(fd, b"two, a long line that is written in two parts\n")
            assert info.value.errno == errno.ENOSPC
        assert path.read_bytes() == b"header\none\n"  # the half-written line was cut back
        _atomic.append(fd, b"three\n")
    finally:
        os.close(fd)
    assert path.read_bytes() == b"header\none\nthree\n"


def test_sigint_during_an_append_is_held_until_the_line_is_complete(tmp_path: Path) -> None:
    path = tmp_path / "log.jsonl"
    _atomic.create(str(path), b"h\n")
    fd = os.open(path, os.O_WRONLY | os.O_APPEND)
    try:
        total = _lines_run(lambda: _atomic.append(fd, b"x\n"), None)
        for at in range(1, total + 1):
            before = path.read_bytes()
            with pytest.raises(KeyboardInterrupt):
                _lines_run(lambda: _atomic.append(fd, b"y\n"), at)
            after = path.read_bytes()
            assert after in (before, before + b"y\n"), f"SIGINT at line {at}"
    finally:
        os.close(fd)


def test_create_leaves_no_file_on_failure(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = tmp_path / "new.jsonl"
    with monkeypatch.context() as m:
        m.setattr(os, "fsync", lambda fd: (_ for _ in ()).throw(OSError(errno.EIO, "I/O error")))
        with pytest.raises(OSError):
            _atomic.create(str(path), b"header\n")
    assert not path.exists()
    _atomic.create(str(path), b"header\n")
    with pytest.raises(FileExistsError):
        _atomic.create(str(path), b"other\n")
    assert path.read_bytes() == b"header\n"


def test_deferred_interrupts_deliver_after_the_block() -> None:
    steps = []
    with pytest.raises(KeyboardInterrupt):
        with _atomic.deferred_interrupts():
            signal.raise_signal(signal.SIGINT)
            steps.append("after the signal")
    assert steps == ["after the signal"]
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


# ------------------------------------------------------------------------------------------- SIGINT to subprocesses

CLI = [sys.executable, "-m", "seqpred_verify.cli"]
ENV = {**os.environ, "PYTHONPATH": str(ROOT), "OPENBLAS_NUM_THREADS": "1"}


def _run(args: list[str], cwd: Path) -> float:
    """Run the command line to its end (exit 0, or 1/3 for its verdicts); return the seconds it took."""
    start = time.perf_counter()
    run = subprocess.run([*CLI, *args], cwd=cwd, env=ENV, capture_output=True, text=True, timeout=900)
    assert run.returncode in (0, 1, 3), run.stderr[-3000:]
    return time.perf_counter() - start


def _default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _interrupt(args: list[str], cwd: Path, delay: float) -> int:
    """Start the command line, send it SIGINT after ``delay`` seconds, return its exit code."""
    proc = subprocess.Popen(
        [*CLI, *args],
        cwd=cwd,
        env=ENV,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        preexec_fn=_default_sigint,  # a child inherits an ignored SIGINT (a shell's background job): undo it
    )
    try:
        proc.wait(timeout=delay)
    except subprocess.TimeoutExpired:
        proc.send_signal(signal.SIGINT)
    return proc.wait(timeout=900)


def _copy(files: dict[str, bytes], folder: Path) -> None:
    if folder.exists():
        for p in folder.iterdir():
            p.unlink()
    else:
        folder.mkdir(parents=True)
    for name, data in files.items():
        (folder / name).write_bytes(data)


@pytest.mark.slow
def test_sigint_at_20_random_moments_of_reproduce(tmp_path: Path) -> None:
    options = ["reproduce", "--only", "linear-scalar", "--no-m-search", "--random", "1", "--T", "10"]
    _run([*options, "--seed", "1", "--out", "old"], tmp_path)
    full = _run([*options, "--seed", "0", "--out", "new"], tmp_path)
    old, new = _files(tmp_path / "old" / "linear-scalar"), _files(tmp_path / "new" / "linear-scalar")
    assert old != new and old.keys() == new.keys()
    rng = random.Random(18)
    seen = {"old": 0, "new": 0, "absent": 0}
    for trial in range(20):
        root = tmp_path / f"trial{trial}"
        folder = root / "linear-scalar"
        if trial % 4:  # three trials in four re-run over a complete earlier report, the fourth writes a first one
            _copy(old, folder)
        code = _interrupt([*options, "--seed", "0", "--out", str(root)], tmp_path, rng.uniform(0.0, 1.1 * full))
        files = _files(folder) if folder.exists() else None
        assert files in (old, new, None), f"trial {trial} (exit {code}): a mixed folder {sorted(files or ())}"
        assert trial % 4 == 0 or files is not None
        assert _leftovers(root) == [], f"trial {trial}: leftovers"
        seen["absent" if files is None else "old" if files == old else "new"] += 1
    assert seen["old"] + seen["absent"] and seen["new"], seen  # interrupted before and after the exchange


@pytest.mark.slow
def test_sigint_at_20_random_moments_of_sweep(tmp_path: Path) -> None:
    grid = ["--m", "1", "2", "3", "--d", "1.0", "--N", "2", "--T", "10"]
    spec = SweepSpec("linear-scalar", m=(1, 2, 3), d=(1.0,), n_histories=2, T=10.0)
    full = _run(["sweep", "linear-scalar", *grid, "--executor", "serial", "--out", "ref.jsonl"], tmp_path)
    reference = {k: dataclasses.replace(r, seconds=0.0) for k, r in load_records(tmp_path / "ref.jsonl", spec).items()}
    assert len(reference) == 3
    rng = random.Random(18)
    path = tmp_path / "results.jsonl"
    lost = completed = 0
    for trial in range(20):
        executor = "serial" if trial % 2 else "process"
        before = path.read_bytes() if path.exists() else b""
        delay = rng.uniform(0.0, 1.2 * full * (1.5 if executor == "process" else 1.0))
        _interrupt(["sweep", "linear-scalar", *grid, "--executor", executor, "--out", str(path)], tmp_path, delay)
        after = path.read_bytes() if path.exists() else b""
        assert after.startswith(before), f"trial {trial}: the file lost bytes"
        records = load_records(path, spec)  # a valid results file: header, whole lines, checksums
        lost += len(before.splitlines()) - sum(1 for line in after.splitlines()[: len(before.splitlines())])
        assert {k: dataclasses.replace(r, seconds=0.0) for k, r in records.items()} == {
            k: reference[k] for k in records
        }, f"trial {trial}: a record differs from the uninterrupted run"
        if len(records) == 3:
            completed += 1
            path.unlink()  # start again, so that later interrupts land in a run that still has work
    assert lost == 0
    resumed = run_sweep(spec, path, executor="serial", progress=False)
    assert (
        resumed.complete
        and {k: dataclasses.replace(r, seconds=0.0) for k, r in load_records(path, spec).items()} == reference
    )
