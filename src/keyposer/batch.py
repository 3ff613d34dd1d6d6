"""Many motion files at once: a process pool locally, Dask when asked.

Every file is one task, ``process_file``: load, choose key-frames, measure,
write ``<OUTDIR>/<relative path>.keys.json`` (and the reduced BVH or report),
return one summary row. Tasks never raise: a file that fails becomes a row with
``status = failed`` and its error. Outputs are written atomically, and each
``.keys.json`` carries its summary row, so ``--resume`` rebuilds the summary of
finished files without redoing them. A worker terminated mid-write removes its
temporary file; one killed outright (SIGKILL) cannot, so every run first
removes the temporary files an earlier run left beside the outputs it will
write.
"""

from __future__ import annotations

import glob
import json
import multiprocessing
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterable
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .errors import MotionFileError
from .io import MOTION_SUFFIXES, Reading, find_motion_files
from .request import Request
from .summary import COLUMNS, failed_row


@dataclass(frozen=True)
class Task:
    """One input file and everything needed to process it (picklable)."""

    path: str
    relative: str
    out_dir: str
    request: Request
    reading: Reading = Reading()
    reduce: bool = False
    report: bool = False
    timeout: float | None = None  # seconds; a file that takes longer is a failed row

    @property
    def keys_path(self) -> Path:
        return Path(self.out_dir) / (self.relative + ".keys.json")

    def outputs(self) -> list[Path]:
        out = [self.keys_path]
        if self.reduce:
            out.append(Path(self.out_dir) / (self.relative + ".keys.bvh"))
        if self.report:
            out.append(Path(self.out_dir) / (self.relative + ".report") / "index.html")
        return out


class BatchError(ValueError):
    """Bad batch arguments (exit status 2)."""


# -- inputs ----------------------------------------------------------------


def expand_inputs(inputs: Iterable[str | Path], out_dir: Path | None = None) -> list[tuple[Path, str]]:
    """Files, folders (recursive) and globs to motion files and their output names, in a stable order.

    A folder's files are named by their path below that folder, a glob's below
    its fixed leading folders, a file by its name: so a file's outputs keep
    their names whatever else is in the batch (``--resume`` relies on it), and
    no name climbs out of the output folder. Files inside ``out_dir`` (the
    outputs of an earlier run, a reduced BVH among them) are never inputs. ASF
    files are skeletons, not rows: they are paired with their AMC files when
    those are processed. The same file given twice is processed once.
    """
    out_real = Path(os.path.realpath(out_dir)) if out_dir is not None else None

    def inside_output(p: Path) -> bool:
        return out_real is not None and Path(os.path.realpath(p)).is_relative_to(out_real)

    found: list[tuple[Path, str]] = []
    for item in inputs:
        text = str(item)
        p = Path(text)
        if p.is_dir():
            found += [
                (f, f.relative_to(p).as_posix()) for f in find_motion_files([p]) if not inside_output(f)
            ]
        elif p.is_file():
            if inside_output(p):
                raise BatchError(f"{p}: input lies inside the output folder {out_dir}")
            if p.suffix.lower() != ".asf":
                found.append((p, p.name))
        else:
            matches = [Path(m) for m in sorted(glob.glob(text, recursive=True))]
            if not matches:
                raise BatchError(f"{text}: no such file, folder or matching files")
            base = _fixed_prefix(text)
            found += [
                (m, m.relative_to(base).as_posix() if m.is_relative_to(base) else m.name)
                for m in matches
                if m.is_file() and m.suffix.lower() in MOTION_SUFFIXES and not inside_output(m)
            ]
    unique: dict[str, tuple[Path, str]] = {}
    names: dict[str, Path] = {}
    for path, name in found:
        if os.path.realpath(path) in unique:
            continue
        if name in names:
            raise BatchError(
                f"{path} and {names[name]} would both write {name}.keys.json: give their folders"
            )
        unique[os.path.realpath(path)] = (path, name)
        names[name] = path
    return list(unique.values())


def _fixed_prefix(pattern: str) -> Path:
    """The leading folders of a glob pattern that hold no wildcard."""
    parts: list[str] = []
    for part in Path(pattern).parts[:-1]:
        if glob.has_magic(part):
            break
        parts.append(part)
    return Path(*parts) if parts else Path(".")


def make_tasks(files: list[tuple[Path, str]], out_dir: Path, **settings: Any) -> list[Task]:
    """One task per input file and output name; ``settings`` are the other fields of :class:`Task`.

    Every output must stay inside ``out_dir`` once symlinks are followed: a
    link left there that points elsewhere is refused, not written through.
    """
    out_dir = Path(out_dir)
    out_real = Path(os.path.realpath(out_dir))
    tasks = []
    for p, name in files:
        task = Task(str(p), name, str(out_dir), **settings)
        for out in task.outputs():
            if not Path(os.path.realpath(out)).is_relative_to(out_real):
                raise BatchError(f"{out}: leads outside the output folder {out_dir} (a symlink?)")
        tasks.append(task)
    return tasks


# -- one file --------------------------------------------------------------


def _failed(task: Task, message: str, fmt: str = "") -> dict[str, Any]:
    return failed_row(
        task.path, task.request.method, message, fmt or Path(task.path).suffix.lower().lstrip(".")
    )


class _Timeout(Exception):
    pass


def _on_alarm(signum, frame) -> None:
    raise _Timeout


def process_file(task: Task) -> dict[str, Any]:
    """Load, choose key-frames, measure and write the outputs of one file; never raises.

    With ``task.timeout``, a file still running after that many seconds stops
    (between two numpy calls) and becomes a failed row.
    """
    timed = task.timeout is not None and threading.current_thread() is threading.main_thread()
    if task.timeout is not None and timed:
        previous = signal.signal(signal.SIGALRM, _on_alarm)
        signal.setitimer(signal.ITIMER_REAL, task.timeout)
    try:
        return _process(task)
    except _Timeout:
        return _failed(task, f"took longer than --timeout {task.timeout:g} s")
    finally:
        if timed:
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, previous)


def _process(task: Task) -> dict[str, Any]:
    try:
        from .api import Comparison, extract, measure
        from .keys_file import keys_document, write_json
        from .metrics import Evaluator
        from .summary import summary_row

        motion = task.reading.load(task.path)
        result = extract(motion, task.request)
        task.keys_path.parent.mkdir(parents=True, exist_ok=True)  # inside OUTDIR (make_tasks checked)
        row = summary_row(motion, Comparison(result, measure(Evaluator(motion), result)))
        row["path"] = task.path
        if task.reduce:
            from .motion import MarkerMotion
            from .report import reduce_motion

            if isinstance(motion, MarkerMotion):
                raise MotionFileError(
                    task.path,
                    "--reduce writes BVH, which needs a skeleton; C3D markers have none (keys.json is their output)",
                )
            reduce_motion(motion, result, Path(task.out_dir) / (task.relative + ".keys.bvh"))
        if task.report:
            from .report import write_report

            write_report(
                motion, Path(task.out_dir) / (task.relative + ".report"), task.request, progress=False
            )
        # Timings stay out of the files, so that every output is identical whatever the
        # engine or worker count; only summary.csv's timing column has them.
        doc = keys_document(motion, result)
        doc.pop("seconds", None)
        doc["summary"] = dict(
            row, selection_seconds=""
        )  # lets --resume rebuild the summary without redoing the file
        doc["reading"] = task.reading.to_dict()
        write_json(task.keys_path, doc)  # last: its presence means the file is complete
        row["selection_seconds"] = result.seconds
        return row
    except MotionFileError as e:
        same_file = e.path is not None and os.path.realpath(e.path) == os.path.realpath(task.path)
        return _failed(task, e.without_path() if same_file else str(e))
    except _Timeout:
        raise
    except Exception as e:  # a bug or an exotic file: recorded, and the batch goes on
        return _failed(task, f"internal error: {type(e).__name__}: {e}")


def _remove_stale_partials(tasks: Iterable[Task]) -> None:
    """Remove the temporary files a killed earlier run left beside these tasks' outputs
    (in a report folder, all of them): one listing per output folder."""
    from .io.atomic import stale_partials

    wanted: dict[Path, set[str] | None] = {}  # folder -> output names (None: every file)
    for task in tasks:
        for out in task.outputs():
            names = wanted.setdefault(out.parent, set())
            if names is not None:
                names.add(out.name)
        if task.report:
            wanted[Path(task.out_dir) / (task.relative + ".report")] = None
    for folder, names in wanted.items():
        for tmp, target in stale_partials(folder):
            if names is None or target in names:
                tmp.unlink(missing_ok=True)


def finished_row(task: Task) -> dict[str, Any] | None:
    """The row of a file whose outputs are all there and newer than its inputs, else None."""
    try:
        newest_input = os.path.getmtime(task.path)
        if task.path.lower().endswith(".amc"):
            from .io import find_asf

            try:
                asf = task.reading.asf or find_asf(task.path)
                newest_input = max(newest_input, os.path.getmtime(asf))
            except MotionFileError:
                return None
        for out in task.outputs():
            if os.path.getmtime(out) < newest_input:
                return None
        doc = json.loads(task.keys_path.read_text(encoding="utf-8"))
        row = doc["summary"]
        # any setting that changes the result makes the file out of date (the request
        # carries the method, count, ratio, budget, options, interpolation and version)
        if (
            row.get("status") != "ok"
            or doc.get("request") != task.request.to_dict()
            or doc.get("reading") != task.reading.to_dict()
        ):
            return None
        return row
    except (OSError, ValueError, KeyError, TypeError):
        return None


# -- engines ---------------------------------------------------------------


class Progress:
    """A bar on a terminal (files, failures, rate, ETA); one line per file otherwise."""

    def __init__(self, total: int, already: int = 0, stream=None):
        from tqdm import tqdm

        self.stream = stream or sys.stderr
        self.total = total
        self.done = already
        self.failed = 0
        self.bar = None
        if self.stream.isatty():
            self.bar = tqdm(total=total, initial=already, unit="file", file=self.stream, dynamic_ncols=True)

    def update(self, row: dict[str, Any]) -> None:
        self.done += 1
        if row["status"] != "ok":
            self.failed += 1
        if self.bar is not None:
            self.bar.set_postfix(failed=self.failed)
            self.bar.update()
        else:
            what = f"{row['key_count']} keys" if row["status"] == "ok" else row["error"]
            print(
                f"[{self.done}/{self.total}] {row['status']} {row['path']}: {what}",
                file=self.stream,
                flush=True,
            )

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def run_local(
    tasks: list[Task], workers: int, on_row: Callable[[int, dict], None], task_fn: Callable = process_file
) -> None:
    """Tasks on a process pool.

    A worker that dies (killed, out of memory, a crash in native code) breaks
    the pool and every task not yet finished with it. Each worker marks the
    tasks it begins in shared memory, so the suspects are known: the tasks
    begun and not finished (at most one per worker). Each suspect runs again
    alone in a fresh one-worker pool (a task that kills that one too is marked
    failed); the other unfinished tasks go to a fresh pool of full width, so a
    crash costs a few pools, not the rest of the batch run one file at a time.
    """
    if workers <= 1:
        for i, t in enumerate(tasks):
            on_row(i, task_fn(t))
        return
    ctx = multiprocessing.get_context("fork" if sys.platform.startswith("linux") else "spawn")
    started = ctx.Array("b", len(tasks), lock=False)  # set by the worker that begins a task
    left = set(range(len(tasks)))
    while left:
        unfinished = _run_pool({i: tasks[i] for i in left}, workers, ctx, on_row, task_fn, started)
        suspects = {i for i in unfinished if started[i]} or unfinished  # none known: isolate them all
        for i in sorted(suspects):
            if _run_pool({i: tasks[i]}, 1, ctx, on_row, task_fn, started):
                on_row(i, _failed(tasks[i], "the worker process died while processing it"))
        left = unfinished - suspects


def _run_pool(pending: dict[int, Task], workers: int, ctx, on_row, task_fn, started) -> set[int]:
    """Run ``pending`` on one pool; the indices left unfinished if the pool broke.

    On Ctrl-C (or SIGTERM) the rows already finished are kept, the workers are
    terminated at once rather than left to finish their files, and the
    interrupt goes on to the caller.
    """
    left = set(pending)
    for i in pending:
        started[i] = 0
    pool = ProcessPoolExecutor(
        max_workers=workers, mp_context=ctx, initializer=_init_worker, initargs=(started,)
    )
    futures: dict[Future, int] = {}
    try:
        # Largest files first: the pool's tail is then short files, so workers finish together.
        order = sorted(pending, key=lambda i: -_size(pending[i].path))
        for i in order:
            try:
                futures[pool.submit(_begin, task_fn, i, pending[i])] = i
            except BrokenProcessPool:  # a worker already died: the rest are left unfinished
                break
        while futures:
            done, _ = wait(futures, return_when=FIRST_COMPLETED)
            for fut in done:
                i = futures.pop(fut)
                try:
                    row = fut.result()
                except BrokenProcessPool:
                    continue
                left.discard(i)
                on_row(i, row)
    except KeyboardInterrupt:
        signal.signal(signal.SIGINT, signal.SIG_IGN)  # a second Ctrl-C must not break the clean-up
        for fut, i in futures.items():  # finished before the signal, not yet collected
            if fut.done() and not fut.cancelled() and fut.exception() is None:
                on_row(i, fut.result())
        _terminate(pool)
        raise
    pool.shutdown(wait=True)
    return left


def _terminate(pool: ProcessPoolExecutor) -> None:
    """Stop a pool now: its workers get SIGTERM (they remove their temporary files), then SIGKILL."""
    processes = list(getattr(pool, "_processes", {}).values())  # no public handle on the workers
    pool.shutdown(wait=False, cancel_futures=True)
    for p in processes:
        if p.is_alive():
            p.terminate()
    deadline = time.monotonic() + 1.0
    for p in processes:
        p.join(max(0.0, deadline - time.monotonic()))
        if p.is_alive():
            p.kill()
            p.join(1.0)


_started = None  # in a worker: the shared flags of the tasks begun (see run_local)


def _begin(task_fn: Callable, index: int, task: Task) -> dict[str, Any]:
    if _started is not None:
        _started[index] = 1
    return task_fn(task)


def _size(path: str) -> int:
    try:
        return os.path.getsize(path)
    except OSError:
        return 0


def _die_with_parent() -> None:
    """Linux: the kernel kills this worker when the batch process dies, however it dies."""
    if not sys.platform.startswith("linux"):
        return
    import ctypes

    try:
        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        return
    if os.getppid() == 1:  # the parent died before prctl took effect
        os._exit(1)


def _init_worker(started=None) -> None:
    """Ctrl-C is the parent's to handle; a terminated worker (the pool shuts down its
    workers when one of them dies) removes the temporary file it was writing; native
    libraries use one thread each, since the workers already share the cores."""
    global _started
    _started = started
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, _terminated)
    _die_with_parent()
    from threadpoolctl import threadpool_limits

    threadpool_limits(1)


def _terminated(signum, frame) -> None:
    from .io.atomic import discard_partial_writes

    discard_partial_writes()
    os._exit(128 + signum)


def _private_local_cluster(workers: int):
    """A local Dask cluster that other users and processes of this machine cannot use:
    TLS with a temporary certificate (a client needs it to connect), loopback only, and
    HTTP servers that answer only ``/health`` on random ports (no dashboard)."""
    import dask
    from dask.distributed import Client, LocalCluster
    from distributed.security import Security

    try:
        security = Security.temporary()
    except ImportError:
        raise BatchError(
            "--dask local needs the cryptography package: pip install 'keyposer[dask]'"
        ) from None
    health_only = ["distributed.http.health"]
    with dask.config.set(
        {"distributed.scheduler.http.routes": health_only, "distributed.worker.http.routes": health_only}
    ):
        cluster = LocalCluster(
            n_workers=max(1, workers), threads_per_worker=1, processes=True, host="127.0.0.1",
            protocol="tls://", security=security, dashboard_address="127.0.0.1:0", worker_dashboard_address=None,
        )  # fmt: skip
    return Client(cluster, security=security), cluster


def run_dask(tasks: list[Task], address: str, workers: int, on_row: Callable[[int, dict], None]) -> None:
    try:
        from dask.distributed import Client, as_completed
    except ImportError:
        raise BatchError("--dask needs Dask: pip install 'keyposer[dask]'") from None
    cluster = None
    if address == "local":
        client, cluster = _private_local_cluster(workers)
    else:
        try:
            client = Client(address, timeout="10s")
        except (OSError, TypeError, ValueError) as e:
            raise BatchError(f"cannot reach the Dask scheduler at {address}: {e}") from None
    try:
        order = sorted(range(len(tasks)), key=lambda i: -_size(tasks[i].path))  # largest first
        futures = client.map(process_file, [tasks[i] for i in order], pure=False, retries=1)
        index = {f.key: i for f, i in zip(futures, order, strict=True)}
        for fut in as_completed(futures):
            i = index[fut.key]
            try:
                row = fut.result()
            except Exception as e:  # a lost worker, twice: recorded
                row = _failed(tasks[i], f"Dask task failed: {type(e).__name__}: {e}")
            on_row(i, row)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


# -- the whole batch ---------------------------------------------------------


def _interrupt(signum, frame) -> None:
    """SIGTERM to the batch process: stop as Ctrl-C does (finished rows kept)."""
    raise KeyboardInterrupt


@dataclass
class BatchResult:
    rows: list[dict[str, Any]]
    total: int
    skipped: int
    interrupted: bool
    summary_path: Path

    @property
    def failed(self) -> int:
        return sum(r["status"] != "ok" for r in self.rows)


def write_summary(rows: list[dict[str, Any]], out_dir: Path) -> Path:
    from .io.atomic import atomic_write_text
    from .summary import to_csv

    path = Path(out_dir) / "summary.csv"
    atomic_write_text(path, to_csv(rows))
    return path


def run_batch(
    inputs: Iterable[str | Path],
    out_dir: Path,
    request: Request,
    reading: Reading = Reading(),
    workers: int | None = None,
    dask: str | None = None,
    resume: bool = False,
    timeout: float | None = None,
    reduce: bool = False,
    report: bool = False,
    stream=None,
    _task_fn: Callable = process_file,  # tests inject faults (a worker that dies) here
) -> BatchResult:
    """Process every motion file of ``inputs`` into ``out_dir``; see the module docs.

    Ctrl-C (SIGINT) or SIGTERM stops the run within a second or two: the rows
    finished by then are in ``summary.csv`` and ``interrupted`` is set.
    """
    if timeout is not None and dask:
        raise BatchError("--timeout is not available with --dask (Dask runs files in threads)")
    if timeout is not None and not (timeout > 0):
        raise BatchError(f"--timeout must be a positive number of seconds, got {timeout}")
    out_dir = Path(out_dir)
    paths = expand_inputs(inputs, out_dir)
    if not paths:
        raise BatchError("no motion files (.bvh, .amc, .c3d, .fbx, .glb, .gltf) in the inputs")
    tasks = make_tasks(
        paths, out_dir, request=request, reading=reading, reduce=reduce, report=report, timeout=timeout
    )
    out_dir.mkdir(parents=True, exist_ok=True)
    rows: list[dict[str, Any] | None] = [None] * len(tasks)
    todo = []
    for i, t in enumerate(tasks):
        row = finished_row(t) if resume else None
        if row is not None:
            rows[i] = row
        else:
            todo.append(i)
    skipped = len(tasks) - len(todo)
    sub = [tasks[i] for i in todo]
    _remove_stale_partials(sub)  # what a killed earlier run was writing
    progress = Progress(len(tasks), skipped, stream)

    def on_row(j: int, row: dict[str, Any]) -> None:
        rows[todo[j]] = row
        progress.update(row)

    interrupted = False
    previous_term = signal.signal(signal.SIGTERM, _interrupt)
    try:
        if dask:
            run_dask(sub, dask, workers or os.cpu_count() or 1, on_row)
        else:
            run_local(sub, workers or os.cpu_count() or 1, on_row, _task_fn)
    except KeyboardInterrupt:
        interrupted = True
        # A file whose keys were written just as the signal came may not have sent its row:
        # its keys file carries the row (written last, atomically), so nothing finished is lost.
        for i in todo:
            if rows[i] is None:
                row = finished_row(tasks[i])
                if row is not None:
                    rows[i] = row
        # The workers are gone; one killed mid-write (too busy to heed SIGTERM within a second)
        # left its temporary file: remove what the unfinished files were writing.
        _remove_stale_partials([tasks[i] for i in todo if rows[i] is None])
    finally:
        signal.signal(signal.SIGTERM, previous_term)
        progress.close()
    done = [r for r in rows if r is not None]
    summary = write_summary(done, out_dir)
    return BatchResult(done, len(tasks), skipped, interrupted, summary)


__all__ = ["COLUMNS", "BatchError", "BatchResult", "Task", "expand_inputs", "process_file", "run_batch"]
