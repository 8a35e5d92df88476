"""The ``mocap-stream`` command: argument parsing and printing around the library calls."""

from __future__ import annotations

import argparse
import json
import platform
import sys
from collections.abc import Sequence
from importlib.metadata import version
from pathlib import Path
from typing import Any

import numpy as np

from .archive import (
    Archive,
    build_archive,
    default_archive_path,
    load_archive,
    progress_bar,
    write_archive,
)
from .clips import bvh_features
from .errors import MocapError
from .evaluate import nearest, separation, zscore
from .features import FeatureParams
from .skeleton import load_joint_map

PAPER = "Miura 2022 (57 clips, 8 categories): proposed DB 0.494, 1-NN accuracy 1.000"


def _feature_options(parser: argparse.ArgumentParser) -> None:
    defaults = FeatureParams()
    parser.add_argument(
        "--k1", type=float, default=defaults.k1, help="q_I frequency weight (default 2)"
    )
    parser.add_argument(
        "--k2", type=float, default=defaults.k2, help="q_C frequency weight (default 1)"
    )
    parser.add_argument(
        "--sigma-s", type=float, default=defaults.sigma_s,
        help="Gaussian jitter filter, seconds (default 0.025)",
    )  # fmt: skip
    parser.add_argument("--no-trim", action="store_true", help="keep the whole speed signal")
    parser.add_argument("--fs-hz", type=float, default=None, help="resample to this rate, Hz")


def _params(args: argparse.Namespace) -> FeatureParams:
    return FeatureParams(
        k1=args.k1, k2=args.k2, sigma_s=args.sigma_s, trim=not args.no_trim, fs_hz=args.fs_hz
    )


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="mocap-stream",
        description="Motion intensity and complexity (Miura 2022) of motion capture.",
    )
    commands = parser.add_subparsers(dest="command", required=True)

    features = commands.add_parser("features", help="q_I and q_C of whole BVH clips")
    features.add_argument("files", nargs="+", type=Path, metavar="FILE")
    _feature_options(features)
    features.add_argument("--joint-map", type=Path, help="JSON file: role -> joint name")
    features.add_argument("--json", action="store_true", help="one JSON object per line")

    archive = commands.add_parser("archive", help="build, score and query a reference archive")
    verbs = archive.add_subparsers(dest="verb", required=True)
    build = verbs.add_parser("build", help="compute every labelled clip's point")
    build.add_argument("folder", type=Path, metavar="DIR")
    build.add_argument("--out", type=Path, required=True, metavar="FILE")
    build.add_argument("--notice", type=Path, help="text file of licences and citations to embed")
    build.add_argument("--jobs", type=int, default=None, help="processes (default: one per core)")
    _feature_options(build)
    evaluate = verbs.add_parser("eval", help="DB index and 1-NN accuracy of an archive")
    evaluate.add_argument("archive", type=Path, nargs="?", metavar="FILE", help="default: shipped")
    evaluate.add_argument("--json", action="store_true")
    classify = verbs.add_parser("classify", help="nearest category of new clips")
    classify.add_argument("archive", type=Path, metavar="FILE")
    classify.add_argument("files", nargs="+", type=Path, metavar="CLIP")
    classify.add_argument("--json", action="store_true")

    commands.add_parser("sys-info", help="versions, for bug reports")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status (0 ok, 1 some input failed, 2 usage)."""
    args = _parser().parse_args(argv)
    try:
        if args.command == "features":
            return _features(args)
        if args.command == "sys-info":
            return _sys_info()
        if args.verb == "build":
            return _build(args)
        archive = load_archive(args.archive or default_archive_path())
        return _eval(archive, args.json) if args.verb == "eval" else _classify(archive, args)
    except (MocapError, ValueError) as exc:
        print(f"mocap-stream: error: {exc}", file=sys.stderr)
        return 1


def _features(args: argparse.Namespace) -> int:
    params = _params(args)
    joint_map = load_joint_map(args.joint_map) if args.joint_map else None
    failed = 0
    for path in args.files:
        try:
            record = bvh_features(path, params, joint_map=joint_map).as_dict()
        except MocapError as exc:
            failed += 1
            print(f"mocap-stream: {exc}", file=sys.stderr)
            continue
        if args.json:
            print(json.dumps(record), flush=True)
        else:
            trim = record["trim"]
            print(
                f"{path}: q_I={record['q_I']:.4f} q_C={record['q_C']:.4f} "
                f"({record['layout']}, {record['fs_hz']:.2f} Hz, {record['n_frames']} frames, "
                f"lead-in {record['lead_in_frames']} dropped, trim {trim})",
                flush=True,
            )
    return 1 if failed else 0


def _build(args: argparse.Namespace) -> int:
    notice = args.notice.read_text(encoding="utf-8") if args.notice else ""
    archive = build_archive(
        args.folder, _params(args), notice=notice, jobs=args.jobs, progress=progress_bar
    )
    write_archive(archive, args.out)
    for failure in archive["failed"]:
        print(f"mocap-stream: skipped: {failure['error']}", file=sys.stderr)
    print(f"{args.out}: {len(archive['clips'])} clips, {len(archive['failed'])} failed")
    return 1 if archive["failed"] else 0


def _eval(archive: Archive, as_json: bool) -> int:
    points, labels = archive.points, archive.labels
    raw, scaled = separation(points, labels), separation(zscore(points), labels)
    counts = {c: int(np.sum(labels == c)) for c in raw.categories}
    report: dict[str, Any] = {
        "archive": str(archive.path),
        "n_clips": len(labels),
        "n_categories": len(raw.categories),
        "params": archive.params.as_dict(),
        "db_index": {"raw": raw.db_index, "zscored": scaled.db_index},
        "accuracy": raw.accuracy,
        "per_category": {
            c: {
                "n_clips": counts[c],
                "db_term_raw": float(raw.db_terms[i]),
                "db_term_zscored": float(scaled.db_terms[i]),
                "accuracy": float(raw.category_accuracy[i]),
            }
            for i, c in enumerate(raw.categories)
        },
    }
    if as_json:
        print(json.dumps(report))
        return 0
    p = archive.params
    print(f"{archive.path}: {len(labels)} clips, {len(raw.categories)} categories")
    print(f"parameters: k1={p.k1} k2={p.k2} sigma_s={p.sigma_s} trim={p.trim} fs_hz={p.fs_hz}")
    print(f"DB index (lower is better): raw {raw.db_index:.3f}, z-scored {scaled.db_index:.3f}")
    print(f"1-NN leave-one-out accuracy: {raw.accuracy:.3f}")
    print(f"{'category':<16}{'clips':>6}{'DB raw':>9}{'DB z':>9}{'1-NN':>7}")
    for c, row in report["per_category"].items():
        print(
            f"{c:<16}{row['n_clips']:>6}{row['db_term_raw']:>9.3f}"
            f"{row['db_term_zscored']:>9.3f}{row['accuracy']:>7.3f}"
        )
    print(f"for comparison, {PAPER}")
    return 0


def _classify(archive: Archive, args: argparse.Namespace) -> int:
    failed = 0
    for path in args.files:
        try:
            point = bvh_features(path, archive.params).point
        except MocapError as exc:
            failed += 1
            print(f"mocap-stream: {exc}", file=sys.stderr)
            continue
        index, distance = nearest(archive.points, np.array([[point.q_I, point.q_C]]))
        match = archive.clips[int(index[0])]
        record = {
            "path": str(path),
            "category": match["category"],
            "nearest_id": match["id"],
            "distance": float(distance[0]),
            "q_I": point.q_I,
            "q_C": point.q_C,
        }
        if args.json:
            print(json.dumps(record), flush=True)
        else:
            print(
                f"{path}: {record['category']} (nearest {record['nearest_id']}, "
                f"distance {record['distance']:.4f})",
                flush=True,
            )
    return 1 if failed else 0


def _sys_info() -> int:
    print(f"mocap-stream {version('mocap-stream')}")
    print(f"python {platform.python_version()} on {platform.platform()}")
    for package in ("numpy", "scipy", "python-osc", "websockets", "pyserial"):
        print(f"{package} {version(package)}")
    return 0
