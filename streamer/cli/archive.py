"""The ``mocap-stream archive build|eval|classify`` commands: building a reference archive from
labelled clips, its scores, and the nearest category of new clips.

Argument parsing and printing; the build is :mod:`mocap_stream.archive.format`'s, the scores
:mod:`mocap_stream.archive.evaluate`'s. The comparison verbs are
:mod:`mocap_stream.cli.comparison`'s.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
from mocap_stream.archive.build import Lives, build_archive, unlisted_clips
from mocap_stream.archive.evaluate import neighbour_distances, place, scores, window_separation
from mocap_stream.archive.format import (
    Archive,
    default_archive_path,
    describe_config,
    live_record,
    load_archive,
    params_record,
    without_cloud_reason,
    write_archive,
)
from mocap_stream.cli.comparison import COMPARISON_COMMANDS, add_comparison_parsers
from mocap_stream.cli.options import (
    JOINT_MAP_HELP,
    each_clip,
    feature_options,
    feature_params,
    job_count,
    live_config,
    live_options,
    plural,
    warn,
)
from mocap_stream.errors import ArchiveError
from mocap_stream.method.features import FeatureParams
from mocap_stream.method.windows import WindowConfig

PAPER = "Miura 2022 (57 clips, 8 categories): proposed DB 0.494, 1-NN accuracy 1.000"


def add_archive_parsers(commands: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """The ``archive`` command and its verbs, the comparison's included."""
    archive = commands.add_parser("archive", help="build, score and query a reference archive")
    verbs = archive.add_subparsers(dest="verb", required=True)
    build = verbs.add_parser("build", help="compute every labelled clip's point")
    build.add_argument(
        "folder", type=Path, metavar="DIR", nargs="?",
        help="clips in <category>/ sub-folders, or listed in DIR/MANIFEST.tsv",
    )  # fmt: skip
    build.add_argument(
        "--segments", type=Path, action="append", default=[], metavar="FILE.tsv",
        help="also labelled segments of recordings and BVH files: a tab-separated table of path, "
        "stream, start_s, end_s, category[, license]; repeatable",
    )  # fmt: skip
    build.add_argument(
        "--segments-from-marks", type=Path, action="append", default=[], metavar="REC.mrec",
        help="also every stream of a recording cut at its marks, each segment named by its "
        "mark's label; repeatable",
    )  # fmt: skip
    build.add_argument("--out", type=Path, required=True, metavar="FILE", help="archive to write")
    build.add_argument("--force", action="store_true", help="replace --out if it exists")
    build.add_argument("--notice", type=Path, help="text file of licences and citations to embed")
    build.add_argument("--jobs", type=job_count, help="processes (default: one per core)")
    feature_options(build)
    live_options(build)
    evaluate = verbs.add_parser("eval", help="DB index and 1-NN accuracy of an archive")
    evaluate.add_argument(
        "archive", type=Path, nargs="?", metavar="FILE", help="archive (default: the shipped one)"
    )
    evaluate.add_argument("--json", action="store_true", help="one JSON object")
    classify = verbs.add_parser("classify", help="nearest category of new clips")
    classify.add_argument("files", nargs="+", type=Path, metavar="CLIP", help="BVH files")
    classify.add_argument(
        "--archive", type=Path, metavar="FILE",
        help="archive to compare with (default: the shipped one)",
    )  # fmt: skip
    classify.add_argument("--joint-map", type=Path, help=JOINT_MAP_HELP)
    classify.add_argument("--json", action="store_true", help="one JSON object per line")
    add_comparison_parsers(verbs)


def run_archive(args: argparse.Namespace) -> int:
    """Run the ``archive`` verb ``args.verb``; returns the exit status."""
    if args.verb == "build":
        return _build(args)
    if args.verb in COMPARISON_COMMANDS:
        return COMPARISON_COMMANDS[args.verb](args)
    archive = load_archive(args.archive or default_archive_path())
    return _eval(archive, args.json) if args.verb == "eval" else _classify(archive, args)


def _build(args: argparse.Namespace) -> int:
    live = live_config(args)
    notice = _read_notice(args.notice) if args.notice else ""
    # Say so before the clips are computed, not after.
    if args.out.is_dir() or not os.access(args.out.parent, os.W_OK):
        raise ArchiveError(f"--out {args.out}: not a file in an existing, writable folder")
    if args.out.exists() and not args.force:
        raise ArchiveError(f"--out {args.out}: exists; give --force to replace it")
    if not args.notice:
        warn("no --notice FILE: the archive will carry no attribution (licences, citations)")
    if args.folder is None and not args.segments and not args.segments_from_marks:
        raise ArchiveError(
            "give a folder of clips DIR, --segments FILE.tsv or --segments-from-marks"
        )
    unlisted = unlisted_clips(args.folder) if args.folder is not None else []
    if unlisted:
        warn(
            f"{plural(len(unlisted), 'BVH file')} not listed in {args.folder / 'MANIFEST.tsv'}, "
            f"so not built: {', '.join(unlisted)}"
        )
    params = feature_params(args)
    segments = _segments(args, params, live)
    inputs = [*([args.folder] if args.folder else []), *args.segments, *args.segments_from_marks]
    archive = build_archive(
        args.folder,
        params,
        live=live,
        notice=notice,
        jobs=args.jobs,
        progress=_progress_bar,
        segments=segments,
        dataset=None if args.folder else inputs[0].stem,
        segment_files={
            "segments": [str(p) for p in args.segments],
            "segments_from_marks": [str(p) for p in args.segments_from_marks],
        },
    )
    for failure in archive["failed"]:
        print(f"mocap-stream: skipped: {failure['error']}", file=sys.stderr)
    if not archive["clips"]:
        where = ", ".join(map(str, inputs))
        raise ArchiveError(f"{where}: no clip could be computed; nothing written")
    write_archive(archive, args.out)
    print(f"{args.out}: {plural(len(archive['clips']), 'clip')}, {len(archive['failed'])} failed")
    written = load_archive(args.out)
    for config in written.configs:
        _say_clouds(written.select(config))
    return 1 if archive["failed"] else 0


def _say_clouds(archive: Archive) -> None:
    """How many cloud points the archive has under its live configuration, and which clips and
    categories have none."""
    assert archive.live is not None
    short = [clip.id for clip in archive.clips if not clip.cloud]
    n_points = sum(len(clip.cloud or ()) for clip in archive.clips)
    print(
        f"live reference clouds ({describe_config(archive.live)}): "
        f"{plural(n_points, 'point')} from {plural(len(archive.clips) - len(short), 'clip')}"
    )
    if short:
        print(
            f"{len(short)} of {plural(len(archive.clips), 'clip')} "
            f"{'is' if len(short) == 1 else 'are'} shorter than one window: "
            f"no cloud point for {', '.join(short)}"
        )
    for category in archive.categories_without_cloud():
        print(without_cloud(category, archive.live))


def without_cloud(category: str, live: WindowConfig) -> str:
    """What is said of a category with no cloud point under ``live``."""
    return (
        f"category {category!r} has no cloud point ({without_cloud_reason(live)}): live points "
        "are never placed in it"
    )


def _segments(args: argparse.Namespace, params: FeatureParams, live: Lives) -> list[dict[str, Any]]:
    """The entries of ``--segments`` tables and ``--segments-from-marks`` recordings."""
    if not args.segments and not args.segments_from_marks:
        return []
    from mocap_stream.recording.segments import (
        read_segments_table,
        segment_entries,
        segments_from_marks,
    )

    listed = [s for table in args.segments for s in read_segments_table(table)]
    listed += [s for take in args.segments_from_marks for s in segments_from_marks(take)]
    return segment_entries(listed, params, live)


def _progress_bar(done: int, total: int, source: str, *, width: int = 30) -> None:
    """A redrawn bar on a terminal's stderr; elsewhere (logs, CI) a line at each quarter."""
    if sys.stderr.isatty():
        filled = width * done // total
        bar = f"[{'#' * filled}{'.' * (width - filled)}] {done}/{total} {source[:40]:<40}"
        sys.stderr.write(f"\r{bar}" + ("\n" if done == total else ""))
    elif done == total or (4 * done) // total != (4 * (done - 1)) // total:
        sys.stderr.write(f"{done}/{total} clips ({source})\n")
    sys.stderr.flush()


def _read_notice(path: Path) -> str:
    try:
        return path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise ArchiveError(f"--notice {path}: not UTF-8 text: {exc}") from exc
    except OSError as exc:
        raise ArchiveError(f"--notice {path}: cannot read: {exc.strerror}") from exc


def _live_scores(archive: Archive) -> tuple[dict[str, Any] | None, str]:
    """The live configuration's separability for `eval` (JSON, or None) and its text lines,
    the categories without a cloud point named."""
    if archive.live is None:
        return None, f"live clouds: none (a version-{archive.version} archive; rebuild to add them)"
    report, text = _config_scores(archive)
    missing = archive.categories_without_cloud()
    return report, "\n".join([text, *(f"  {without_cloud(c, archive.live)}" for c in missing)])


def _config_scores(archive: Archive) -> tuple[dict[str, Any] | None, str]:
    assert archive.live is not None
    try:
        scores = window_separation([c.cloud_points for c in archive.clips], archive.labels)
    except ValueError as exc:
        return None, f"live clouds ({describe_config(archive.live)}): no scores: {exc}"
    report = {"config": live_record(archive.live), **scores.as_dict()}
    return report, (
        f"live clouds ({describe_config(archive.live)}): {scores.n_windows} windows of "
        f"{scores.n_clips} clips ({scores.n_clips_without_cloud} clips shorter than one window "
        f"left out)\n"
        f"  median cloud points: DB raw {scores.db_index_raw:.3f}, z-scored "
        f"{scores.db_index_zscored:.3f}; 1-NN accuracy {scores.accuracy:.3f}\n"
        f"  windows, each clip's own left out: 1-NN accuracy {scores.window_accuracy:.3f}"
    )


def _eval(archive: Archive, as_json: bool) -> int:
    labels = archive.labels
    if len(set(labels.tolist())) < 2:
        raise ArchiveError(
            f"{archive.path}: field 'clips' holds one category ({archive.clips[0].category!r}); "
            "the DB index needs at least 2"
        )
    result = scores(archive.points, labels)
    raw, scaled = result.raw, result.zscored
    report: dict[str, Any] = {
        "archive": str(archive.path),
        "n_clips": len(labels),
        "n_categories": len(raw.categories),
        "params": params_record(archive.params),
        "db_index": {"raw": raw.db_index, "zscored": scaled.db_index},
        "accuracy": raw.accuracy,
        "per_category": {
            stats.category: {k: v for k, v in asdict(stats).items() if k != "category"}
            for stats in result.per_category
        },
    }
    report["live"], live_text = _live_scores(archive)
    report["categories_without_cloud"] = archive.categories_without_cloud() if archive.live else []
    if len(archive.configs) > 1:  # version 3: the first as "live", each under "configs"
        every = [_live_scores(archive.select(config)) for config in archive.configs]
        report["configs"] = [scored for scored, _ in every]
        live_text = "\n".join(text for _, text in every)
    if as_json:
        print(json.dumps(report))
        return 0
    p = archive.params
    print(f"{archive.path}: {len(labels)} clips, {len(raw.categories)} categories")
    print(
        f"parameters: k1={p.k1} k2={p.k2} sigma_s={p.sigma_s} trim={p.trim} fs_hz={p.resample_hz}"
    )
    print(f"DB index (lower is better): raw {raw.db_index:.3f}, z-scored {scaled.db_index:.3f}")
    print(f"1-NN leave-one-out accuracy: {raw.accuracy:.3f}")
    print(live_text)
    print(
        f"{'category':<16}{'clips':>6}{'q_I mean':>10}{'sd':>6}{'q_C mean':>10}{'sd':>6}"
        f"{'DB raw':>9}{'DB z':>9}{'1-NN':>7}"
    )
    for c, row in report["per_category"].items():
        print(
            f"{c:<16}{row['n_clips']:>6}{row['q_I_mean']:>10.2f}{row['q_I_sd']:>6.2f}"
            f"{row['q_C_mean']:>10.2f}{row['q_C_sd']:>6.2f}{row['db_term_raw']:>9.3f}"
            f"{row['db_term_zscored']:>9.3f}{row['accuracy']:>7.3f}"
        )
    print("(sd: population standard deviation over the category's clips)")
    print(f"for comparison, {PAPER}")
    return 0


def _classify(archive: Archive, args: argparse.Namespace) -> int:
    if len(archive.clips) < 2:
        raise ArchiveError(
            f"{archive.path}: field 'clips' holds 1 clip; classify compares a clip's distance "
            "with the archive clips' distances to each other, so it needs at least 2"
        )
    points = archive.points
    lengths = np.array([c.n_samples for c in archive.clips])
    nn_distances = neighbour_distances(points)
    failed: list[Path] = []
    for clip in each_clip(args.files, archive.params, args.joint_map, failed):
        point = clip.point
        where = place(
            np.array([point.q_I, point.q_C]), point.n_samples,
            points=points, lengths=lengths, nn_distances=nn_distances,
        )  # fmt: skip
        match = archive.clips[where.index]
        record = {
            "path": clip.path,
            "q_I": point.q_I,
            "q_C": point.q_C,
            "n_samples": point.n_samples,
            "category": match.category,
            "nearest_id": match.id,
            "distance": where.distance,
            "distance_percentile": where.percentile,
            "far_from_categories": where.far,
            "length_outside_archive": where.length_outside,
        }
        if args.json:
            print(json.dumps(record), flush=True)
            continue
        print(
            f"{clip.path}: {match.category} (nearest {match.id} at {where.distance:.4f}, "
            f"percentile {where.percentile:.0f} of the archive's nearest-neighbour distances; "
            f"q_I={point.q_I:.4f} q_C={point.q_C:.4f})",
            flush=True,
        )
        if where.far:
            print(
                "  warning: far from every category: farther than any archive clip is from its "
                f"nearest other clip ({nn_distances.max():.4f})",
                flush=True,
            )
        if where.length_outside:
            print(
                f"  warning: {point.n_samples} speed samples, outside the archive's "
                f"{lengths.min()} to {lengths.max()}; q_C grows with record length",
                flush=True,
            )
    return 1 if failed else 0
