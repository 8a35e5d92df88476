"""Building a reference archive: a dataset folder's labelled clips (its MANIFEST.tsv or its
category folders), each clip's point and cloud computed in parallel worker processes.

Reads the dataset's files and runs the process pool; the points and clouds come from
:mod:`mocap_stream.method.clips`, the file format from :mod:`mocap_stream.archive.format`. An
exception in the build, an interrupt above all, ends the worker processes at once.
"""

from __future__ import annotations

import csv
import hashlib
import os
import signal
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

from mocap_stream.archive.format import (
    FORMAT,
    SEGMENT_OPTIONS,
    VERSION,
    VERSION_CONFIGS,
    ArchiveClip,
    built_from_record,
    live_record,
    params_record,
)
from mocap_stream.errors import ArchiveError, FeatureError
from mocap_stream.method.clips import (
    ClipFailure,
    bvh_features,
    motion_features,
    read_role_positions,
    try_clip,
)
from mocap_stream.method.features import ClipPoint, FeatureParams
from mocap_stream.method.skeleton import load_joint_map
from mocap_stream.method.windows import WindowConfig, WindowPoints

_STOP_SIGNALS = {signal.SIGINT, signal.SIGTERM}


JOINT_MAP_FILE = "joint_map.json"  # in a folder of clips: the joint map of the clips under it


@dataclass(frozen=True)
class DatasetClip:
    """One labelled clip of a dataset folder: ``source`` relative to the folder, and the joint
    map its skeleton needs (a JSON file, relative to the folder too), if it needs one."""

    source: str
    category: str
    license: str | None
    joint_map: str | None = None


def dataset_clips(root: Path) -> list[DatasetClip]:
    """The labelled clips of ``root``: its MANIFEST.tsv (``path``, ``category`` columns, optional
    ``license`` and ``joint_map``) if there is one, else every ``<category>/**/*.bvh``, each with
    the :data:`JOINT_MAP_FILE` nearest above it in its category folder. Sorted by source."""
    manifest = root / "MANIFEST.tsv"
    if manifest.is_file():
        try:
            text = manifest.read_text(encoding="utf-8-sig")
        except UnicodeDecodeError as exc:
            raise ArchiveError(f"{manifest}: not UTF-8 text: {exc}") from exc
        reader = csv.DictReader(text.splitlines(), delimiter="\t")
        missing = {"path", "category"} - set(reader.fieldnames or ())
        if missing:
            raise ArchiveError(f"{manifest}:1: header lacks column(s) {sorted(missing)}")
        clips = []
        first_line: dict[str, int] = {}
        for line, row in enumerate(reader, start=2):
            if not row["path"] or not row["category"]:
                raise ArchiveError(f"{manifest}:{line}: empty path or category")
            if row["path"] in first_line:
                raise ArchiveError(
                    f"{manifest}:{line}: {row['path']} is listed again (first at line "
                    f"{first_line[row['path']]})"
                )
            first_line[row["path"]] = line
            clips.append(
                DatasetClip(
                    row["path"], row["category"], row.get("license") or None,
                    row.get("joint_map") or None,
                )
            )  # fmt: skip
    elif root.is_dir():
        clips = [
            DatasetClip(
                path.relative_to(root).as_posix(), path.relative_to(root).parts[0], None,
                _folder_joint_map(root, path),
            )
            for path in root.glob("*/**/*.bvh")
        ]  # fmt: skip
    else:
        raise ArchiveError(f"{root}: not a folder")
    if not clips:
        raise ArchiveError(
            f"{root}: no labelled BVH clips (sub-folders per category, or MANIFEST.tsv)"
        )
    return sorted(clips, key=lambda clip: clip.source)


Lives = WindowConfig | tuple[WindowConfig, ...]  # one live configuration, or several


def configs_of(live: Lives) -> tuple[WindowConfig, ...]:
    return live if isinstance(live, tuple) else (live,)


def _folder_joint_map(root: Path, path: Path) -> str | None:
    """The :data:`JOINT_MAP_FILE` nearest above ``path`` in its category folder, relative to
    ``root``; None without one."""
    category = root / path.relative_to(root).parts[0]
    for folder in path.parents:
        if (folder / JOINT_MAP_FILE).is_file():
            return (folder / JOINT_MAP_FILE).relative_to(root).as_posix()
        if folder == category:
            return None
    return None


def clip_record(root: Path, clip: DatasetClip, params: FeatureParams, live: Lives) -> ArchiveClip:
    """One archive entry, with a cloud under each configuration of ``live``; raises MocapError
    for a clip that fails (its joint map's too)."""
    path = root / clip.source
    joint_map = load_joint_map(root / clip.joint_map) if clip.joint_map else None
    first, *more = configs_of(live)
    measured = bvh_features(path, params, live=first, joint_map=joint_map)
    assert measured.cloud is not None  # asked for with `live`
    clouds = [measured.cloud]
    if more:
        motion = read_role_positions(path, joint_map=joint_map)
        for config in more:
            try:
                _, cloud = motion_features(
                    motion.positions, params, dt_s=motion.dt_s,
                    pelvis_rotation=motion.pelvis_rotation, live=config,
                )  # fmt: skip
            except FeatureError as exc:
                raise FeatureError(f"{path}: {exc}") from exc
            assert cloud is not None
            clouds.append(cloud)
    sha256 = hashlib.sha256(path.read_bytes()).hexdigest()
    return archive_clip(
        clip.source.removesuffix(".bvh"), clip, sha256, measured.layout, measured.n_frames,
        measured.point, clouds,
    )  # fmt: skip


def archive_clip(
    clip_id: str,
    clip: DatasetClip,
    sha256: str,
    layout: str,
    n_frames: int,
    point: ClipPoint,
    clouds: list[WindowPoints],
) -> ArchiveClip:
    """An archive entry of measured frames (a file's, or a segment's), with its cloud under
    each live configuration (in a version-3 archive if more than one)."""
    cloud = clouds[0]
    return ArchiveClip(
        id=clip_id,
        category=clip.category,
        source=clip.source,
        sha256=sha256,
        license=clip.license,
        layout=layout,
        n_frames=n_frames,
        fs_hz=point.fs_hz,
        lead_in_frames=point.lead_in_frames,
        trim_range=point.trim_range,
        n_samples=point.n_samples,
        height=point.height,
        q_I=point.q_I,
        q_C=point.q_C,
        cloud_t_s=tuple(cloud.t_s.tolist()),
        cloud=tuple((q_i, q_c) for q_i, q_c in cloud.q.tolist()),
        clouds=None if len(clouds) == 1 else tuple(
            (tuple(c.t_s.tolist()), tuple((q_i, q_c) for q_i, q_c in c.q.tolist()))
            for c in clouds
        ),
    )  # fmt: skip


def unlisted_clips(root: Path) -> list[str]:
    """BVH files under ``root`` that its MANIFEST.tsv does not list, relative and sorted; none
    when there is no manifest (then every clip in a category folder is built)."""
    if not (root / "MANIFEST.tsv").is_file():
        return []
    listed = {(root / clip.source).resolve() for clip in dataset_clips(root)}
    return sorted(
        path.relative_to(root).as_posix()
        for path in root.glob("**/*.bvh")
        if path.resolve() not in listed
    )


def _record_or_error(
    root: Path, clip: DatasetClip, params: FeatureParams, live: Lives
) -> dict[str, Any]:
    result = try_clip(root / clip.source, partial(clip_record, root, clip, params, live))
    if isinstance(result, ClipFailure):
        return {"source": clip.source, "error": result.message}
    return result.as_dict()


def _start_worker() -> None:
    """In each worker: a terminal sends SIGINT to the whole process group, and the parent ends
    the pool itself, so a worker ignores SIGINT; SIGTERM ends it. Then the signals that were
    blocked while the pool started are let through."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, _STOP_SIGNALS)


def _end_now(pool: ProcessPoolExecutor) -> None:
    """Terminate the workers mid-clip and drop the clips not started (no public call before
    Python 3.14's ``terminate_workers``)."""
    for worker in list(pool._processes.values()):
        worker.terminate()
    pool.shutdown(wait=True, cancel_futures=True)


def build_archive(
    root: Path | None,
    params: FeatureParams,
    *,
    live: Lives,
    notice: str = "",
    jobs: int | None = None,
    progress: Callable[[int, int, str], None] | None = None,
    segments: Sequence[dict[str, Any]] = (),
    dataset: str | None = None,
    segment_files: Mapping[str, Sequence[str]] | None = None,
) -> dict[str, Any]:
    """Compute every clip's point with ``params`` and its cloud with ``live``, ``jobs`` processes
    at once (default: one per core). Returns the archive file's JSON object: version 2 for one
    live configuration, version 3 (a cloud per configuration) for several.

    Clips that fail go to the archive's ``failed`` list with their error; the rest still land.
    A clip shorter than one window lands with an empty cloud.
    ``progress(done, total, source)`` is called as each clip finishes. ``segments`` are entries
    measured already (segments of takes: clips, or failures with an ``error``), put in after the
    folder's clips in their order; ``root`` may then be None, and ``dataset`` names the
    archive's data (default: ``root``'s name), and ``segment_files`` the files they came from,
    as ``archive build`` named them: ``{"segments": [...], "segments_from_marks": [...]}``, which
    the archive records (``built_from``) for the command that rebuilds it.
    """
    folder = root or Path()  # with no folder, no clip of it
    clips = dataset_clips(root) if root is not None else []
    jobs = jobs or os.cpu_count() or 1
    results: dict[str, dict[str, Any]] = {}
    if root is not None and not (root / "MANIFEST.tsv").is_file():  # no label beside the folders
        for path in sorted(root.glob("*.bvh")):
            results[path.name] = {"source": path.name, "error": f"{path}: not in a category folder"}
    pool = ProcessPoolExecutor(max_workers=jobs, initializer=_start_worker)
    try:
        # The workers fork during the first submit: with SIGINT and SIGTERM blocked, none can
        # meet one before _start_worker has set its handlers. A signal that comes meanwhile is
        # delivered when the mask is restored.
        mask = signal.pthread_sigmask(signal.SIG_BLOCK, _STOP_SIGNALS)
        try:
            futures = {
                pool.submit(_record_or_error, folder, clip, params, live): clip for clip in clips
            }
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, mask)
        for done, future in enumerate(as_completed(futures), start=1):
            clip = futures[future]
            try:
                results[clip.source] = future.result()
            except BrokenProcessPool as exc:  # a worker was killed (out of memory, a signal)
                results[clip.source] = {"source": clip.source, "error": f"worker died: {exc}"}
            if progress is not None:
                progress(done, len(clips), clip.source)
    except BaseException:
        _end_now(pool)
        raise
    pool.shutdown()
    ordered = sorted(results.values(), key=lambda record: record["source"]) + list(segments)
    return {
        "format": FORMAT,
        "version": VERSION if len(configs_of(live)) == 1 else VERSION_CONFIGS,
        "params": params_record(params),
        "live": [live_record(c) for c in live] if isinstance(live, tuple) else live_record(live),
        "dataset": dataset if dataset is not None else root.resolve().name if root else "",
        "built_from": built_from_record(
            root is not None, *((segment_files or {}).get(k, ()) for k in SEGMENT_OPTIONS)
        ),
        "attribution": notice,
        "clips": [r for r in ordered if "error" not in r],
        "failed": [r for r in ordered if "error" in r],
    }
