"""``strata batch COLLECTION -o OUT``: ``strata capture`` for every capture in COLLECTION, on a Dask cluster.

Each sub-folder of COLLECTION that is a capture (any supported layout) is one object; it becomes ``OUT/NAME/``
(``model.glb``, ``model.json``, ``log.txt``, ``result.json``), written whole or not at all. The options of
``strata capture`` apply to every object (``--masks NAME``: each object's own sub-folder NAME). A local Dask
cluster of ``--workers`` processes runs the objects (``--scheduler ADDRESS``: an existing cluster whose workers see
the same paths; ``--workers 0``: one after the other in this process). Resumable: objects done by an earlier run
are skipped, failed ones are tried again, ``--overwrite`` redoes them all. One object's bad input fails that object
only; the summary (printed, and ``OUT/batch_summary.json`` and ``.csv``) gives per object its views, faces, time,
peak memory, the hull's reprojection IoU, or its failure's one-line reason. Exit status 1 when any object failed.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
from pathlib import Path
from typing import Any

from tqdm import tqdm

from strata.apps.batch import (
    FAILED,
    SKIPPED,
    SUMMARY_CSV,
    SUMMARY_JSON,
    Outcome,
    earlier_result,
    find_objects,
    is_summary_of,
    refusal,
    run_batch,
    summary_table,
    write_summary,
)
from strata.cli import capture
from strata.cli.outputs import FILE, Output, add_overwrite_option, command_name, plan
from strata.cli.relight import parse_basis
from strata.core.errors import InputError
from strata.core.jsonio import read_json

MODEL = "model.glb"


def capture_option_names() -> list[str]:
    """The ``strata capture`` options a batch passes on: those :func:`capture.add_capture_options` defines,
    ``--basis`` and ``--unlit``."""
    parser = argparse.ArgumentParser(add_help=False)
    capture.add_capture_options(parser)
    return [*vars(parser.parse_args([])), "basis", "unlit"]


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("batch", help="strata capture for every capture in a folder, on a Dask cluster",
                                   description=__doc__.splitlines()[0].replace("``", ""))
    parser.add_argument("collection", metavar="COLLECTION", type=Path,
                        help="a folder whose sub-folders are captures (one object each)")
    parser.add_argument("-o", "--output", type=Path, required=True, metavar="OUT",
                        help="one folder per object and the summary (batch_summary.json, batch_summary.csv)")
    add_overwrite_option(parser)
    parser.add_argument("--workers", type=int, default=2, metavar="N",
                        help="local Dask worker processes, one object at a time each (default 2; 0: one after the "
                             "other in this process)")
    parser.add_argument("--scheduler", metavar="ADDRESS",
                        help="use the Dask cluster at this scheduler (e.g. tcp://host:8786) instead of a local one; "
                             "its workers must see COLLECTION and OUT at the same paths")
    parser.add_argument("--basis", type=parse_basis, default=None, metavar="Y,U,V",
                        help="basis images per channel, as for strata capture (default: by each object's views)")
    capture.add_unlit_option(parser)
    capture.add_capture_options(parser)
    for action in parser._actions:  # the capture option's help speaks of one capture; here it is per object
        if action.dest == "masks":
            action.metavar, action.help = "NAME", "each object's silhouettes from its sub-folder NAME"
    parser.set_defaults(func=run)


def capture_object(source: Path, folder: Path, options: dict[str, Any]) -> dict[str, Any]:
    """``strata capture`` of one object into ``folder``; its statistics from the stage table it writes.

    Module-level, so that Dask sends it to the workers by reference (they import this module).
    """
    masks = options.get("masks")
    args = argparse.Namespace(**{**options, "masks": None if masks is None else source / masks}, command="capture",
                              capture=source, output=folder / MODEL, overwrite=False)
    capture.run(args)
    doc = read_json(args.output.with_suffix(".json"))
    stages, ious = doc["stages"], list(doc["reprojection_iou"].values())
    return {"views": len(ious), "faces": stages.get("simplify", stages["hull"])["faces"],
            # each stage's peak is its own (the mark is reset before it), so the object's is the largest
            "peak_mb": round(max(e["peak_mb"] for e in stages.values())),
            "iou_min": round(min(ious), 4), "iou_mean": round(sum(ious) / len(ious), 4)}


def run(args: argparse.Namespace) -> int:
    command = command_name(args)
    if args.workers < 0:
        raise InputError("--workers", "workers", f"expected 0 or more, got {args.workers}")
    if args.masks is not None and args.masks.is_absolute():
        raise InputError(args.masks, "--masks", "in a batch, name the mask sub-folder inside each object (relative)")
    out: Path = args.output
    summary_json = out / SUMMARY_JSON
    ours = is_summary_of(summary_json, command)  # an earlier batch's summary is replaced; a user's file is not
    plan(args, [Output(summary_json, FILE, replaceable=ours), Output(out / SUMMARY_CSV, FILE, replaceable=ours)],
         [args.collection])
    objects, others = find_objects(args.collection, out)

    outcomes: dict[str, Outcome] = {}
    todo = []
    for obj in objects:
        earlier = None if args.overwrite else earlier_result(obj, command)
        reason = refusal(obj, command) if earlier is None else None
        if earlier is not None:
            outcomes[obj.name] = Outcome(obj.name, SKIPPED, seconds=earlier.get("seconds"),
                                         stats=earlier.get("stats") or {})
        elif reason is not None:
            outcomes[obj.name] = Outcome(obj.name, FAILED, reason)
        else:
            todo.append(obj)
    where = ("nowhere" if not todo else f"the Dask cluster at {args.scheduler}" if args.scheduler else
             "this process" if args.workers == 0 else f"a local Dask cluster of {args.workers} workers")
    print(f"batch {args.collection}: {len(objects)} captures; {sum(o.status == SKIPPED for o in outcomes.values())} "
          f"done earlier, {len(todo)} to run on {where}")
    if others:
        print(f"  not captures, left out: {', '.join(others)}")

    made = not out.exists()
    out.mkdir(parents=True, exist_ok=True)
    with tqdm(total=len(todo), desc="objects", unit="object", disable=None) as bar:
        def progress(outcome: Outcome) -> None:
            bar.update(1)
            if outcome.status == FAILED:
                tqdm.write(f"  {outcome.name}: failed: {outcome.reason}", file=sys.stderr)

        options = {name: getattr(args, name) for name in capture_option_names()}
        try:
            for outcome in run_batch(todo, capture_object, options, command, workers=args.workers,
                                     scheduler=args.scheduler, scratch_in=out, progress=progress):
                outcomes[outcome.name] = outcome
        except BaseException:  # no cluster, or Ctrl-C: the finished objects stay, an OUT left empty goes
            if made:
                with contextlib.suppress(OSError):  # not empty: objects were done, keep them
                    out.rmdir()
            raise
    ordered = [outcomes[o.name] for o in objects]
    for line in summary_table(ordered):
        print(line)
    paths = write_summary(out, ordered, command, args.collection)
    print(f"summary: {paths[0]}, {paths[1]}")
    failed = [o.name for o in ordered if o.status == FAILED]
    if failed:
        print(f"strata {command}: {len(failed)} of {len(ordered)} objects failed: {', '.join(failed)}", file=sys.stderr)
        return 1
    return 0
