"""Batches over a collection of captures: one job per object on a Dask cluster, each object's output one folder.

A collection is a folder whose sub-folders are captures (any layout :func:`strata.capture.formats.detect_layout`
knows). Object ``NAME`` gets the folder ``OUT/NAME/``, written by :func:`strata.core.outputs.atomic_path`: built
under a temporary name and renamed into place whole, with the output marker naming the command. It holds what the
job wrote, the job's ``log.txt`` (its stdout and stderr) and ``result.json`` (status, one-line reason, statistics).

- **Resumable.** An object whose folder this command wrote and whose result says ``done`` is skipped; a failed
  object is tried again (its folder holds only the log and the result); ``overwrite`` redoes done objects too.
- **Safe.** A folder at ``OUT/NAME`` that this command did not write (no marker, another command's marker, or files
  the marker does not list) fails that object with the reason and is left as it is.
- **Isolated.** One object's bad input (or crash) fails that object only; the others go on.

The job itself is given by the caller (``work(source, folder, options) -> statistics``, a module-level function so
that Dask sends it to the workers by reference): the command-line layer runs ``strata capture`` there, and this
module knows nothing of how a model is made.
"""

from __future__ import annotations

import contextlib
import contextvars
import csv
import io
import json
import os
import shutil
import tempfile
import time
import traceback
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from strata.capture.formats import detect_layout
from strata.core.errors import InputError
from strata.core.jsonio import read_json
from strata.core.outputs import FOLDER, Output, atomic_path, plan_outputs, read_marker

RESULT, LOG = "result.json", "log.txt"
SUMMARY_JSON, SUMMARY_CSV = "batch_summary.json", "batch_summary.csv"
DONE, FAILED, SKIPPED = "done", "failed", "done earlier"

# work(source capture, the object's (temporary) output folder, options) -> statistics for the summary
Work = Callable[[Path, Path, dict[str, Any]], dict[str, Any]]


@dataclass(frozen=True)
class BatchObject:
    """One object of the collection: its capture folder and its output folder."""

    name: str
    source: Path
    dest: Path


@dataclass
class Outcome:
    """What became of one object: ``status`` is :data:`DONE`, :data:`FAILED` or :data:`SKIPPED`."""

    name: str
    status: str
    reason: str | None = None
    seconds: float | None = None
    stats: dict[str, Any] = field(default_factory=dict)


def find_objects(collection: Path, out: Path) -> tuple[list[BatchObject], list[str]]:
    """The capture sub-folders of ``collection`` (sorted by name), and the names of the sub-folders that are not
    captures. Hidden folders (``.name``) are neither. Raises InputError when there is no capture at all."""
    if not collection.is_dir():
        raise InputError(collection, "COLLECTION", "not a folder (give a folder whose sub-folders are captures)")
    objects, others = [], []
    for sub in sorted(p for p in collection.iterdir() if p.is_dir() and not p.name.startswith(".")):
        try:
            detect_layout(sub)
        except InputError:
            others.append(sub.name)
            continue
        objects.append(BatchObject(sub.name, sub.resolve(), out.resolve() / sub.name))
    if not objects:
        what = (f"none of its {len(others)} sub-folders is a capture ({', '.join(others[:5])}"
                f"{', …' if len(others) > 5 else ''})") if others else "it has no sub-folders"
        raise InputError(collection, "COLLECTION", f"no captures to run: {what}")
    return objects, others


def _output(obj: BatchObject) -> Output:
    # overwrite=True in its plans: only a folder this command wrote passes (see refusal); a done one is skipped
    # before, unless the user asked to redo it
    return Output(obj.dest, FOLDER, option=f"-o (object {obj.name})")


def refusal(obj: BatchObject, command: str) -> str | None:
    """Why this object's output folder may not be written (it exists and this command did not write it), or None."""
    try:
        contextvars.copy_context().run(plan_outputs, command, [_output(obj)], [obj.source], True)
    except InputError as exc:
        return str(exc)
    return None


def earlier_result(obj: BatchObject, command: str) -> dict[str, Any] | None:
    """The result of an earlier run of ``command`` on this object when it is complete, else None."""
    marker = read_marker(obj.dest)
    if marker is None or marker.get("command") != command:
        return None
    try:
        result = read_json(obj.dest / RESULT)
    except InputError:
        return None
    if not isinstance(result, dict) or result.get("status") != DONE:
        return None
    # every file the result lists must still be there: a folder someone emptied is not done
    if not all((obj.dest / name).is_file() for name in result.get("files", [])):
        return None
    return result


@contextlib.contextmanager
def _captured_output(path: Path) -> Iterator[None]:
    """The job's stdout and stderr into ``path`` (a worker runs one job at a time: one thread per worker)."""
    with open(path, "w", buffering=1) as log, contextlib.redirect_stdout(log), contextlib.redirect_stderr(log):
        yield


def _one_line(exc: BaseException) -> str:
    if isinstance(exc, InputError):
        return str(exc)
    lines = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {lines[0]}" if lines else type(exc).__name__


def run_object(work: Work, obj: BatchObject, options: dict[str, Any], command: str) -> Outcome:
    """Run ``work`` for one object into its atomic output folder; never raises for the object's own failure.

    Runs in a Dask worker (or in this process for ``workers=0``). A failure keeps the log and the result, so the
    folder says why; what the job wrote before failing is dropped, so a failed folder is never taken for a model.
    """
    def job() -> Outcome:
        # Re-checked here, in the worker: the folder may have changed since the batch looked, and the plan is what
        # names this command in the folder's marker.
        plan_outputs(command, [_output(obj)], [obj.source], True)
        start = time.perf_counter()
        with atomic_path(obj.dest) as tmp:
            tmp.mkdir()
            outcome = Outcome(obj.name, DONE)
            with _captured_output(tmp / LOG):
                try:
                    # the job's own plan (a command it runs plans its outputs) must not replace this one
                    outcome.stats = contextvars.copy_context().run(work, obj.source, tmp, options)
                except Exception as exc:  # one object's failure of any kind fails that object only
                    outcome.status, outcome.reason = FAILED, _one_line(exc)
                    traceback.print_exc()
            outcome.seconds = round(time.perf_counter() - start, 3)
            files = sorted(p.name for p in tmp.iterdir() if p.name != LOG)
            if outcome.status == FAILED:
                for name in files:
                    _remove_written(tmp / name)
                files = []
            (tmp / RESULT).write_text(json.dumps({**asdict(outcome), "files": files}, indent=1) + "\n")
        return outcome

    try:
        return contextvars.copy_context().run(job)
    except Exception as exc:  # the folder itself could not be planned or written (refused, disk full)
        return Outcome(obj.name, FAILED, _one_line(exc))


def _remove_written(path: Path) -> None:
    """Remove something the job wrote inside our own temporary folder."""
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path)
    else:
        path.unlink()


def _cluster_client(workers: int, scheduler: str | None, scratch_in: Path | None, stack: contextlib.ExitStack):
    """A Dask client: on the scheduler at ``scheduler``, or on a new LocalCluster of ``workers`` processes."""
    from distributed import Client, LocalCluster

    if scheduler is not None:
        try:
            return stack.enter_context(Client(scheduler, timeout="10s"))
        except (OSError, TimeoutError) as exc:
            raise InputError(scheduler, "--scheduler", f"cannot reach the Dask scheduler: {exc}") from None
    # Each worker runs one object at a time (one thread); its numba kernels get its share of the cores, so the
    # workers do not fight over them. Worker processes, not threads: the stages hold the GIL in places, and
    # each object's peak memory is then its own process's.
    threads = str(max(1, (os.cpu_count() or 1) // workers))
    scratch = stack.enter_context(tempfile.TemporaryDirectory(prefix=".dask-", dir=scratch_in))
    cluster = stack.enter_context(LocalCluster(
        n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None,
        local_directory=scratch, silence_logs=40,  # logging.ERROR: worker chatter stays off the console
        env={"NUMBA_NUM_THREADS": threads}))
    return stack.enter_context(Client(cluster))


def run_batch(objects: list[BatchObject], work: Work, options: dict[str, Any], command: str, *, workers: int = 2,
              scheduler: str | None = None, scratch_in: Path | None = None,
              progress: Callable[[Outcome], None] | None = None) -> list[Outcome]:
    """Run ``work`` on every object, on Dask (``workers`` ≥ 1 local worker processes, or the cluster at
    ``scheduler``) or, with ``workers=0`` and no scheduler, one after the other in this process. Returns the
    outcomes in the order of ``objects``; ``progress`` is called as each finishes.

    The local cluster's scratch space goes in a temporary folder inside ``scratch_in`` (the batch's output
    folder) and is removed at the end, so the batch writes nothing outside its output.
    """
    outcomes: dict[str, Outcome] = {}

    def finished(outcome: Outcome) -> None:
        outcomes[outcome.name] = outcome
        if progress is not None:
            progress(outcome)

    if not objects:
        return []
    if workers == 0 and scheduler is None:
        for obj in objects:
            finished(run_object(work, obj, options, command))
        return [outcomes[o.name] for o in objects]
    if workers < 1:
        raise InputError("--workers", "workers", f"expected 0 (this process) or more workers, got {workers}")
    from distributed import as_completed

    with contextlib.ExitStack() as stack:
        # no idle workers: a resumed batch often has only a few objects left
        client = _cluster_client(min(workers, len(objects)), scheduler, scratch_in, stack)
        futures = {client.submit(run_object, work, obj, options, command, pure=False, retries=0,
                                 key=f"strata-batch-{obj.name}-{os.getpid()}-{time.time_ns()}"): obj
                   for obj in objects}
        for future in as_completed(futures):
            obj = futures[future]
            try:
                finished(future.result())
            except Exception as exc:  # the worker itself died (killed for memory, crashed in native code)
                finished(Outcome(obj.name, FAILED, f"its worker died ({_one_line(exc)}); run it alone to see why"))
    return [outcomes[o.name] for o in objects]


COLUMNS = ("object", "status", "views", "faces", "seconds", "peak_mb", "iou_min", "iou_mean", "reason")


def summary_rows(outcomes: list[Outcome]) -> list[dict[str, Any]]:
    """One flat row per object, in :data:`COLUMNS` order (missing statistics are None)."""
    return [{"object": o.name, "status": o.status, **{k: o.stats.get(k) for k in COLUMNS[2:4]},
             "seconds": o.seconds, **{k: o.stats.get(k) for k in COLUMNS[5:8]}, "reason": o.reason}
            for o in outcomes]


def summary_table(outcomes: list[Outcome]) -> list[str]:
    """The summary as aligned text lines (the reason last, whole, so it is never cut)."""
    def cell(value: Any, digits: int = 0) -> str:
        if value is None:
            return "–"
        return f"{value:.{digits}f}" if isinstance(value, float) else str(value)

    width = max([len("object"), *(len(o.name) for o in outcomes)])
    lines = [f"  {'object':{width}s} {'status':12s} {'views':>5s} {'faces':>6s} {'seconds':>8s} {'peak MB':>8s} "
             f"{'IoU min':>7s} {'IoU mean':>8s}  reason"]
    for row in summary_rows(outcomes):
        lines.append(f"  {row['object']:{width}s} {row['status']:12s} {cell(row['views']):>5s} "
                     f"{cell(row['faces']):>6s} {cell(row['seconds'], 1):>8s} {cell(row['peak_mb']):>8s} "
                     f"{cell(row['iou_min'], 3):>7s} {cell(row['iou_mean'], 3):>8s}  {row['reason'] or ''}")
    return lines


def is_summary_of(path: Path, command: str) -> bool:
    """Whether ``path`` is a summary this command wrote (so a later run may replace it)."""
    try:
        doc = read_json(path)
    except InputError:
        return False
    return isinstance(doc, dict) and doc.get("written_by") == f"strata {command}"


def write_summary(out: Path, outcomes: list[Outcome], command: str, collection: Path) -> tuple[Path, Path]:
    """``OUT/batch_summary.json`` (with the collection and the counts) and ``OUT/batch_summary.csv``."""
    rows = summary_rows(outcomes)
    counts = {s: sum(o.status == s for o in outcomes) for s in (DONE, SKIPPED, FAILED)}
    paths = out / SUMMARY_JSON, out / SUMMARY_CSV
    with atomic_path(paths[0]) as tmp:
        tmp.write_text(json.dumps({"written_by": f"strata {command}", "collection": str(collection.resolve()),
                                   "counts": counts, "objects": rows}, indent=1) + "\n")
    text = io.StringIO()
    writer = csv.DictWriter(text, fieldnames=COLUMNS, lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    with atomic_path(paths[1]) as tmp:
        tmp.write_text(text.getvalue())
    return paths
