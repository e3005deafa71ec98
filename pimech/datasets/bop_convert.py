"""Converting a whole BOP dataset: ``pimech bop convert``.

Every model of ``models/`` is analysed once (through the report cache and an
engine, :mod:`pimech.datasets.collection`); then every ``scene_gt.json`` of
the chosen splits is converted with :func:`pimech.labels.convert`, one scene
at a time (memory is bounded by the largest scene, not the dataset), keeping
every other key and every record of objects it does not know. The output
mirrors the input::

    OUTPUT_DIR/<split>/<scene>/scene_gt.json
    OUTPUT_DIR/<split>/<scene>/scene_gt_sym.json   (canonical labels: sym_index, sym_angle_deg per record)
    OUTPUT_DIR/models_info.json                    (pimech's BOP symmetries)
    OUTPUT_DIR/pimech_frames.json                  (per obj_id: object id, V, origin, group)

Each file is written atomically (temporary file and rename), and each folder
keeps a manifest of what it was made from (the input's hash, the model object
ids, the operation) and of the hash of every file written
(:mod:`pimech.datasets.outputs`); ``resume`` skips the scenes whose manifest
matches, so a run killed at any moment and started again produces the same
output as an uninterrupted one. Nothing is written inside the dataset or the
models, and no file the run did not write is replaced.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import poseio
from .._accel import expect_json
from ..bop import model_files, model_info
from ..errors import OptionError, OutputError, PoseError, internal_error
from ..files import read_regular
from ..operations import FRAMES, OPERATIONS
from ..poseio import UNLIMITED, Update, records
from ..poseio.records import RecordsTable
from ..process import collection_paused
from .collection import analyze_collection, progress_bar
from .engine import LocalEngine, open_engine
from .outputs import check_replaceable, is_complete, refuse_inside, write_owned

#: The frame of each operation's labels when none is named: canonical labels of a
#: dataset stay in its models' frames, as the rest of BOP's tools expect.
DEFAULT_FRAME = {"to-principal": "principal", "canonicalize": "model", "to-original": "principal"}
MANIFEST = ".pimech_scene.json"
RUN_MANIFEST = ".pimech_run.json"
SCENE_GT = "scene_gt.json"
SCENE_SYM = "scene_gt_sym.json"
MODELS_INFO = "models_info.json"
FRAMES_FILE = "pimech_frames.json"


@dataclass
class SceneResult:
    """What converting one scene did."""

    scene: str
    converted: int = 0
    passed_through: int = 0
    skipped: bool = False
    error: str | None = None
    unknown_objects: set[int] = field(default_factory=set)


def _has_scene(folder: Path) -> bool:
    """Whether ``folder`` names a ``scene_gt.json`` (of any kind: a bad one is a listed failure).
    A folder that cannot be searched counts, so that its failure is listed, not dropped."""
    try:
        os.lstat(folder / SCENE_GT)
    except (FileNotFoundError, NotADirectoryError):
        return False
    except OSError:
        return True
    return True


def _folders(folder: Path) -> list[Path]:
    return sorted(p for p in folder.iterdir() if p.is_dir())


def find_splits(dataset: Path) -> list[str]:
    """Sub-folders holding scene folders with a ``scene_gt.json`` (``models*`` excluded)."""
    out = []
    for sub in _folders(dataset):
        if sub.name.startswith("models"):
            continue
        try:
            scenes = _folders(sub)
        except OSError:
            out.append(sub.name)  # unreadable: listed as a failure by find_scenes
            continue
        if any(_has_scene(scene) for scene in scenes):
            out.append(sub.name)
    return out


def find_scenes(dataset: Path, splits: list[str]) -> tuple[list[tuple[str, str]], list[str]]:
    """``(split, scene)`` of every scene folder with a ``scene_gt.json``, in order, and the
    splits that could not be read."""
    out, failures = [], []
    for split in splits:
        folder = dataset / split
        if not folder.is_dir():
            raise OptionError("split", f"{folder} is not a folder")
        try:
            out += [(split, s.name) for s in _folders(folder) if _has_scene(s)]
        except OSError as exc:
            failures.append(f"{split}: cannot read folder ({exc.strerror or exc})")
    return out, failures


def _manifest(digest: str, models: dict[str, str], operation: str, frame: str) -> dict[str, Any]:
    return {"input_sha256": digest, "models": models, "to": operation, "frame": frame}


def _read_scene(src: Path, name: str) -> tuple[RecordsTable, str]:
    """The scene's records and the input's hash; a ``PoseError`` names what is wrong."""
    raw = read_regular(src, poseio.MAX_FILE_BYTES, f"{name}/{SCENE_GT}", error=PoseError)
    table = records.read(raw, f"{name}/{SCENE_GT}", UNLIMITED)
    if not table.scene:
        raise PoseError(table.where, "expected a scene_gt.json mapping of image ids to record lists")
    return table, hashlib.sha256(raw).hexdigest()


def _objects(table: RecordsTable, reports: dict[int, Any], result: SceneResult) -> dict[int, NDArray[np.bool_]]:
    """The rows of each known object; every other record passes through (and is counted)."""
    rows = table.object_ids()
    ids, named, odd = rows.ids, rows.named, rows.odd
    known = named & ~odd & np.isin(ids, list(reports))
    result.passed_through = int((~known).sum())
    result.unknown_objects = set(ids[named & ~odd & ~known].tolist())
    return {obj: known & (ids == obj) for obj in sorted(set(ids[known].tolist()))}


def convert_scene(input_path: str, out_dir: str, reports: dict[int, Any], operation: str, frame: str,
                  resume: bool, expected_json: int) -> SceneResult:
    """Convert one ``scene_gt.json`` (a worker task; writes its outputs, then its manifest).

    ``expected_json``: the bytes of all the run's scenes, which decide whether the compiled
    kernels load (in every worker alike: their answers differ from numpy's in
    the last bits, and the same run must not depend on ``--jobs``)."""
    expect_json(expected_json)
    with collection_paused():  # the scene's records are a tree of containers: nothing to collect
        return _convert_scene(Path(input_path), Path(out_dir), reports, operation, frame, resume)


def _convert_scene(src: Path, dst: Path, reports: dict[int, Any], operation: str, frame: str,
                   resume: bool) -> SceneResult:
    name = f"{src.parent.parent.name}/{src.parent.name}"
    result = SceneResult(name)
    try:
        table, digest = _read_scene(src, name)
    except PoseError as exc:
        result.error = str(exc)
        return result
    objects = _objects(table, reports, result)
    expected = _manifest(digest, {str(obj): reports[obj].object_id for obj in objects}, operation, frame)
    if resume and is_complete(dst, MANIFEST, expected):
        result.skipped, result.passed_through = True, 0
        return result
    update = Update.nothing(table.size, symmetry=operation == "canonicalize")
    for obj, rows in objects.items():
        try:
            poseio.convert_rows(table, reports[obj], operation, rows, update, frame=frame)
        except PoseError as exc:
            result.error = f"{exc.where} (obj_id {obj}): {exc.what}"
            return result
    result.converted = int(update.rows.sum())
    files = {SCENE_GT: records.write(table, update.poses_only(), pretty=True)}  # BOP's keys only
    if operation == "canonicalize":
        files[SCENE_SYM] = records.dumps(table.symmetries(update), pretty=True)
    try:
        write_owned(dst, MANIFEST, expected, files)
    except OutputError as exc:
        result.error, result.converted = str(exc), 0
    return result


@dataclass
class ConvertSummary:
    scenes: int = 0
    skipped: int = 0
    failed_scenes: int = 0
    converted: int = 0
    passed_through: int = 0
    failures: list[str] = field(default_factory=list)
    seconds: float = 0.0
    flagged: list[dict[str, Any]] = field(default_factory=list)

    def line(self) -> str:
        done = self.scenes - self.skipped - self.failed_scenes
        return (f"{self.scenes} scenes ({done} converted, {self.skipped} already done, {self.failed_scenes} "
                f"failed), {self.converted} records converted, {self.passed_through} passed through, "
                f"{len(self.failures)} failures, {self.seconds:.1f} s")


def frames_document(reports: dict[int, Any]) -> dict[str, Any]:
    return {str(obj): {"object_id": r.object_id, "rotation": r.rotation.tolist(), "origin": r.origin.tolist(),
                       "centroid": r.centroid.tolist(),
                       "group": None if r.symmetry is None else r.symmetry.name}
            for obj, r in sorted(reports.items())}


def _check_operation(operation: str, frame: str | None) -> str:
    if operation not in OPERATIONS:
        raise OptionError("to", f"must be one of {', '.join(OPERATIONS)}, got {operation!r}")
    frame = frame or DEFAULT_FRAME[operation]
    if frame not in FRAMES:
        raise OptionError("frame", f"must be one of {', '.join(FRAMES)}")
    if operation != "canonicalize" and frame != "principal":
        raise OptionError("frame", "applies to canonical labels only (to: canonicalize)")
    return frame


def _claim_output(output: Path, inputs: list[Path], scenes: list[tuple[str, str]]) -> int:
    """Check, before any analysis, every place the run will write; create and lock ``output``.

    Returns the descriptor holding the lock (one run per output folder at a time).
    """
    if output.exists() and not output.is_dir():
        raise OutputError(str(output), "exists and is not a folder")
    refuse_inside(output, inputs)
    for name in (MODELS_INFO, FRAMES_FILE):
        refuse_inside(output / name, inputs)
    for split, scene in scenes:
        refuse_inside(output / split / scene, inputs)
    output.mkdir(parents=True, exist_ok=True)
    fd = os.open(output, os.O_RDONLY | os.O_DIRECTORY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        check_replaceable(output, RUN_MANIFEST, [MODELS_INFO, FRAMES_FILE])
    except BlockingIOError:
        os.close(fd)
        raise OutputError(str(output), "another pimech bop convert is writing this folder") from None
    except BaseException:
        os.close(fd)
        raise
    return fd


def _write_models_info(output: Path, reports: dict[int, Any]) -> None:
    info = json.dumps({str(k): model_info(r) for k, r in sorted(reports.items())}, indent=2).encode()
    frames = json.dumps(frames_document(reports), indent=2).encode()
    write_owned(output, RUN_MANIFEST, {"written_by": "pimech bop convert"}, {MODELS_INFO: info, FRAMES_FILE: frames})


def _scene_bytes(dataset: Path, scenes: list[tuple[str, str]]) -> int:
    """The bytes of the scenes' ``scene_gt.json`` files (those that can be read)."""
    total = 0
    for split, scene in scenes:
        with contextlib.suppress(OSError):
            total += os.stat(dataset / split / scene / SCENE_GT).st_size
    return total


def _convert_scenes(work: Any, jobs: int | None, summary: ConvertSummary, progress: bool, started: float) -> None:
    bar = None
    if progress:
        bar = progress_bar(summary.scenes, "scene")
    local = LocalEngine(jobs, (__name__,))  # scenes are read and written here: local processes
    try:
        for _, res, error in local.map_unordered(convert_scene, work):
            if error is not None:
                summary.failed_scenes += 1
                summary.failures.append(internal_error(error))
            elif res.error is not None:
                summary.failed_scenes += 1
                summary.failures.append(res.error)
            else:
                summary.skipped += res.skipped
                summary.converted += res.converted
                summary.passed_through += res.passed_through
            if bar is not None:
                bar.update()
                rate = summary.converted / max(time.perf_counter() - started, 1e-9)
                bar.set_postfix_str(f"{rate:,.0f} poses/s")
    finally:
        local.close()
        if bar is not None:
            bar.close()


def convert_dataset(dataset: Path, output: Path, operation: str, frame: str | None, splits: list[str] | None,
                    models: Path | None, options: Any, jobs: int | None, scheduler: str | None, cache: Any,
                    resume: bool, progress: bool, overrides: dict[str, Any] | None = None) -> ConvertSummary:
    """The whole dataset; see the module text.

    Raises ``OptionError`` for bad arguments and ``OutputError`` for an output
    that would write inside the dataset or the models, or over files this
    command did not write, before anything is analysed.
    """
    frame = _check_operation(operation, frame)
    if not dataset.is_dir():
        raise OptionError(str(dataset), "is not a folder")
    models = models or dataset / "models"
    splits = splits or find_splits(dataset)
    if not splits:
        raise OptionError(str(dataset), "holds no split folder of scenes with scene_gt.json")
    scenes, unreadable = find_scenes(dataset, splits)
    files = model_files(models)
    lock = _claim_output(output, [dataset, models], scenes)
    try:
        started = time.perf_counter()
        summary = ConvertSummary(scenes=len(scenes), failures=unreadable)
        engine = open_engine(jobs, scheduler)
        try:
            result = analyze_collection(files, options, engine, cache, keep_going=True, progress=progress,
                                        overrides=overrides)
        finally:
            engine.close()
        summary.failures += [f"{path}: {message.removeprefix(path + ': ')}" for path, message in result.failures]
        summary.flagged = result.flagged()
        _write_models_info(output, result.reports)
        # Every worker decides on the whole dataset, so that --jobs never changes an output's bits.
        scene_bytes = _scene_bytes(dataset, scenes)
        work = (((split, scene), (str(dataset / split / scene / SCENE_GT), str(output / split / scene),
                                  result.reports, operation, frame, resume, scene_bytes))
                for split, scene in scenes)
        _convert_scenes(work, jobs, summary, progress, started)
        summary.seconds = time.perf_counter() - started
        return summary
    finally:
        os.close(lock)
