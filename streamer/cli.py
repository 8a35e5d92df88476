"""The ``mocap-stream`` command: argument parsing and printing around the library calls.

Exit status: 0 all went well; 1 an input, a file or a value failed (said on stderr); 2 the
command line is malformed, an option value included (argparse's usage message); 130 and 143 a
SIGINT (Ctrl-C) or SIGTERM stopped the command (see :func:`_signals_interrupt`).
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import platform
import signal
import sys
import threading
import warnings
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import asdict
from functools import partial
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from types import FrameType
from typing import Any

import numpy as np

from . import __version__
from .archive import (
    Archive,
    build_archive,
    default_archive_path,
    load_archive,
    unlisted_clips,
    write_archive,
)
from .bvh import read_bvh
from .clips import ClipFailure, ClipFeatures, bvh_features, try_clip
from .comparison_cli import COMPARISON_COMMANDS, add_comparison_parsers
from .errors import ArchiveError, MocapError
from .evaluate import neighbour_distances, place, scores, window_separation
from .features import MAX_SIGMA_S, FeatureParams
from .live_cli import LIVE_COMMANDS, add_live_commands, run_live
from .skeleton import load_joint_map
from .skeleton_report import describe_skeleton
from .spectrum import K1, K2
from .speed import MAX_RATE_HZ, SIGMA_S, TRIM_RATIO
from .windows import WindowConfig

PAPER = "Miura 2022 (57 clips, 8 categories): proposed DB 0.494, 1-NN accuracy 1.000"
_STOP_WORDS = {signal.SIGINT: "interrupted", signal.SIGTERM: "terminated"}


class Interrupted(KeyboardInterrupt):
    """SIGINT or SIGTERM arrived: the command stops (a KeyboardInterrupt, so that whatever
    cleans up after Ctrl-C cleans up after SIGTERM too)."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


@contextmanager
def _signals_interrupt() -> Iterator[None]:
    """SIGINT and SIGTERM say so in one line on stderr and raise :class:`Interrupted` in the
    main thread.

    After the first, a second one ends the process at once, so that a slow clean-up never holds
    the user: that handler stays until the process exits. Without a signal the caller's handlers
    come back. Elsewhere than in the main thread nothing changes (Python runs handlers there).
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def leave_now(signum: int, frame: FrameType | None) -> None:
        os._exit(128 + signum)

    def stop(signum: int, frame: FrameType | None) -> None:
        for stop_signal in _STOP_WORDS:
            signal.signal(stop_signal, leave_now)
        line = f"mocap-stream: {_STOP_WORDS[signal.Signals(signum)]}\n"
        try:  # os.write: the signal may have come in the middle of a print to sys.stderr
            os.write(2, line.encode())
        except OSError:  # no stderr to say it on: stop all the same
            pass
        raise Interrupted(signum)

    previous = {stop_signal: signal.getsignal(stop_signal) for stop_signal in _STOP_WORDS}
    for stop_signal in _STOP_WORDS:
        signal.signal(stop_signal, stop)
    try:
        yield
    finally:
        if signal.getsignal(signal.SIGINT) is stop:  # no signal came
            for stop_signal, handler in previous.items():
                signal.signal(stop_signal, handler)


def _param_type(name: str) -> Callable[[str], float]:
    """An argparse type for the :class:`FeatureParams` field ``name``, checked by its rule, so
    that a value that breaks it is a usage error."""

    def parse(text: str) -> float:
        try:  # a whole number stays one, so that the message shows what was typed
            value: float = int(text) if text.lstrip("+-").isdigit() else float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
        try:
            FeatureParams(**{name: value})  # type: ignore[arg-type]
        except ValueError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None
        return float(value)

    return parse


def _feature_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--k1", type=_param_type("k1"), default=K1,
        help=f"q_I frequency weight, >= 0 (default {K1:g})",
    )  # fmt: skip
    parser.add_argument(
        "--k2", type=_param_type("k2"), default=K2,
        help=f"q_C frequency weight, >= 0 (default {K2:g})",
    )  # fmt: skip
    parser.add_argument(
        "--sigma-s", type=_param_type("sigma_s"), default=SIGMA_S,
        help=f"Gaussian jitter filter, seconds, 0 to {MAX_SIGMA_S:g} (default {SIGMA_S:g})",
    )  # fmt: skip
    parser.add_argument(
        "--no-trim", action="store_true",
        help=f"keep the whole speed signal (default: from the first to the last sample above "
        f"{TRIM_RATIO:g} x its mean)",
    )  # fmt: skip
    parser.add_argument(
        "--fs-hz", type=_param_type("fs_hz"), default=None,
        help=f"resample to this rate, Hz, up to {MAX_RATE_HZ:g} (default: the file's own)",
    )  # fmt: skip


def _params(args: argparse.Namespace) -> FeatureParams:
    return FeatureParams(
        k1=args.k1, k2=args.k2, sigma_s=args.sigma_s, trim=not args.no_trim, fs_hz=args.fs_hz
    )


def _live_options(parser: argparse.ArgumentParser) -> None:
    defaults = WindowConfig()
    group = parser.add_argument_group(
        "live reference clouds",
        "the window configuration of the clips' clouds, which live points are compared with "
        "(k1, k2 and sigma-s as above; --fs-hz resamples the whole clips only)",
    )
    for option, name, unit in (
        ("--window-s", "window_s", "window length, seconds"),
        ("--hop-s", "hop_s", "seconds between two windows' ends"),
        ("--live-fs-hz", "fs_hz", "the windows' common grid rate, Hz"),
        ("--height-s", "height_s", "seconds the body height is measured over, < window-s"),
    ):
        value = getattr(defaults, name)
        group.add_argument(option, type=float, default=value, help=f"{unit} (default {value:g})")


def _live_config(args: argparse.Namespace) -> WindowConfig:
    return WindowConfig(
        window_s=args.window_s, hop_s=args.hop_s, fs_hz=args.live_fs_hz, sigma_s=args.sigma_s,
        k1=args.k1, k2=args.k2, height_s=args.height_s,
    )  # fmt: skip


def _job_count(text: str) -> int:
    if not (text.isascii() and text.isdigit() and 1 <= int(text) <= 256):
        raise argparse.ArgumentTypeError(f"{text!r} must be a whole number from 1 to 256")
    return int(text)


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="mocap-stream",
        description="Motion intensity and complexity (Miura 2022) of motion capture.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    commands = parser.add_subparsers(dest="command", required=True)
    joint_map_help = "JSON file of role -> joint name, for skeletons no layout knows"

    features = commands.add_parser("features", help="q_I and q_C of whole BVH clips")
    features.add_argument("files", nargs="+", type=Path, metavar="FILE", help="BVH files")
    _feature_options(features)
    features.add_argument("--joint-map", type=Path, help=joint_map_help)
    features.add_argument("--json", action="store_true", help="one JSON object per line")

    archive = commands.add_parser("archive", help="build, score and query a reference archive")
    verbs = archive.add_subparsers(dest="verb", required=True)
    build = verbs.add_parser("build", help="compute every labelled clip's point")
    build.add_argument(
        "folder", type=Path, metavar="DIR",
        help="clips in <category>/ sub-folders, or listed in DIR/MANIFEST.tsv",
    )  # fmt: skip
    build.add_argument("--out", type=Path, required=True, metavar="FILE", help="archive to write")
    build.add_argument("--notice", type=Path, help="text file of licences and citations to embed")
    build.add_argument("--jobs", type=_job_count, help="processes (default: one per core)")
    _feature_options(build)
    _live_options(build)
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
    classify.add_argument("--joint-map", type=Path, help=joint_map_help)
    classify.add_argument("--json", action="store_true", help="one JSON object per line")

    add_comparison_parsers(verbs)

    skeleton = commands.add_parser("skeleton", help="a BVH file's joints and the roles they fill")
    skeleton.add_argument("file", type=Path, metavar="FILE", help="BVH file")
    skeleton.add_argument("--joint-map", type=Path, help=joint_map_help)
    skeleton.add_argument("--json", action="store_true", help="one JSON object")
    view = commands.add_parser("view", help="the scatter viewer over an archive, in a browser")
    view.add_argument("clips", nargs="*", type=Path, metavar="CLIP", help="BVH files to mark")
    view.add_argument("--archive", type=Path, help="archive (default: the shipped one)")
    view.add_argument("--host", default="127.0.0.1", help="address to serve on (127.0.0.1)")
    view.add_argument("--port", type=int, default=8765, help="port of the page and socket (8765)")
    view.add_argument("--token", help="require ?token=TOKEN on every path (page, files, socket)")
    view.add_argument(
        "--allow-origin", action="append", default=[], metavar="ORIGIN",
        help="another page origin (http://name:port) that may open the socket; repeatable",
    )  # fmt: skip
    view.add_argument("--open", action="store_true", help="open the page in a browser")
    add_live_commands(commands)

    commands.add_parser("sys-info", help="versions, for bug reports")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status (see the module docstring)."""
    args = _parser().parse_args(argv)
    with _signals_interrupt():
        try:
            return _main(args)
        except Interrupted as exc:  # the handler has said so
            return 128 + exc.signum


def _main(args: argparse.Namespace) -> int:
    try:
        with warnings.catch_warnings():
            warnings.showwarning = _print_warning
            status = _run(args)
        sys.stdout.flush()  # here, so that a closed pipe is met inside the try
        return status
    except (MocapError, ValueError, OSError) as exc:
        if isinstance(exc, BrokenPipeError):  # the reader left (`| head`): stop quietly
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
            return 1
        print(f"mocap-stream: error: {exc}", file=sys.stderr)
        return 1


def _run(args: argparse.Namespace) -> int:
    if args.command == "features":
        return _features(args)
    if args.command == "sys-info":
        return _sys_info()
    if args.command == "skeleton":
        return _skeleton(args)
    if args.command == "view":
        return _view(args)
    if args.command in LIVE_COMMANDS:
        return run_live(args)
    if args.verb == "build":
        return _build(args)
    if args.verb in COMPARISON_COMMANDS:
        return COMPARISON_COMMANDS[args.verb](args)
    archive = load_archive(args.archive or default_archive_path())
    return _eval(archive, args.json) if args.verb == "eval" else _classify(archive, args)


def _each_clip(
    paths: list[Path], params: FeatureParams, joint_map_path: Path | None, failed: list[Path]
) -> Iterator[ClipFeatures]:
    """Each file's features; a file that fails is reported on stderr, added to ``failed`` and
    skipped, so the others still run."""
    joint_map = load_joint_map(joint_map_path) if joint_map_path else None
    for path in paths:
        result = try_clip(path, partial(bvh_features, path, params, joint_map=joint_map))
        if isinstance(result, ClipFailure):
            failed.append(path)
            print(f"mocap-stream: {result.message}", file=sys.stderr)
        else:
            yield result


def _features(args: argparse.Namespace) -> int:
    failed: list[Path] = []
    for clip in _each_clip(args.files, _params(args), args.joint_map, failed):
        record = {**clip.as_dict(), "substituted_roles": list(clip.substituted)}
        substituted = f"; substituted {', '.join(clip.substituted)}" if clip.substituted else ""
        if args.json:
            print(json.dumps(record), flush=True)
        else:
            print(
                f"{clip.path}: q_I={record['q_I']:.4f} q_C={record['q_C']:.4f} "
                f"({record['layout']}, {record['fs_hz']:.2f} Hz, {record['n_frames']} frames, "
                f"lead-in {record['lead_in_frames']} dropped, "
                f"trim {record['trim_range']}{substituted})",
                flush=True,
            )
    return 1 if failed else 0


def _warn(message: str) -> None:
    print(f"mocap-stream: warning: {message}", file=sys.stderr)


def _build(args: argparse.Namespace) -> int:
    notice = _read_notice(args.notice) if args.notice else ""
    # Say so before the clips are computed, not after.
    if args.out.is_dir() or not os.access(args.out.parent, os.W_OK):
        raise ArchiveError(f"--out {args.out}: not a file in an existing, writable folder")
    if not args.notice:
        _warn("no --notice FILE: the archive will carry no attribution (licences, citations)")
    unlisted = unlisted_clips(args.folder)
    if unlisted:
        _warn(
            f"{len(unlisted)} BVH file(s) not listed in {args.folder / 'MANIFEST.tsv'}, "
            f"so not built: {', '.join(unlisted)}"
        )
    live = _live_config(args)
    archive = build_archive(
        args.folder,
        _params(args),
        live=live,
        notice=notice,
        jobs=args.jobs,
        progress=_progress_bar,
    )
    for failure in archive["failed"]:
        print(f"mocap-stream: skipped: {failure['error']}", file=sys.stderr)
    if not archive["clips"]:
        raise ArchiveError(f"{args.folder}: no clip could be computed; nothing written")
    write_archive(archive, args.out)
    print(f"{args.out}: {len(archive['clips'])} clips, {len(archive['failed'])} failed")
    short = [clip["id"] for clip in archive["clips"] if not clip["cloud"]]
    n_points = sum(len(clip["cloud"]) for clip in archive["clips"])
    print(
        f"live reference clouds ({_describe(live)}): {n_points} points from "
        f"{len(archive['clips']) - len(short)} clips"
    )
    if short:
        print(
            f"{len(short)} of {len(archive['clips'])} clips are shorter than one window: "
            f"no cloud point for {', '.join(short)}"
        )
    return 1 if archive["failed"] else 0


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


def _describe(live: WindowConfig) -> str:
    return (
        f"window_s={live.window_s:g} hop_s={live.hop_s:g} fs_hz={live.fs_hz:g} "
        f"height_s={live.height_s:g}"
    )


def _live_scores(archive: Archive) -> tuple[dict[str, Any] | None, str]:
    """The live configuration's separability for `eval` (JSON, or None) and its text lines."""
    if archive.live is None:
        return None, f"live clouds: none (a version-{archive.version} archive; rebuild to add them)"
    try:
        scores = window_separation([c.cloud_points for c in archive.clips], archive.labels)
    except ValueError as exc:
        return None, f"live clouds ({_describe(archive.live)}): no scores: {exc}"
    report = {"config": archive.live.as_dict(), **scores.as_dict()}
    return report, (
        f"live clouds ({_describe(archive.live)}): {scores.n_windows} windows of "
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
        "params": archive.params.as_dict(),
        "db_index": {"raw": raw.db_index, "zscored": scaled.db_index},
        "accuracy": raw.accuracy,
        "per_category": {
            stats.category: {k: v for k, v in asdict(stats).items() if k != "category"}
            for stats in result.per_category
        },
    }
    report["live"], live_text = _live_scores(archive)
    if as_json:
        print(json.dumps(report))
        return 0
    p = archive.params
    print(f"{archive.path}: {len(labels)} clips, {len(raw.categories)} categories")
    print(f"parameters: k1={p.k1} k2={p.k2} sigma_s={p.sigma_s} trim={p.trim} fs_hz={p.fs_hz}")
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
    for clip in _each_clip(args.files, archive.params, args.joint_map, failed):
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


def _skeleton(args: argparse.Namespace) -> int:
    bvh = read_bvh(args.file)
    joint_map = load_joint_map(args.joint_map) if args.joint_map else None
    report = describe_skeleton(
        bvh.joint_names, bvh.parents.tolist(), joint_map=joint_map, source=str(args.file)
    )
    print(json.dumps(report.as_dict()) if args.json else report.text())
    return 0


def _print_warning(message: Warning | str, *_: object, **__: object) -> None:
    """A warning as one line on stderr, without the source line a traceback would show."""
    print(f"mocap-stream: warning: {message}", file=sys.stderr)


def _sys_info() -> int:
    print(f"mocap-stream {version('mocap-stream')}")
    print(f"python {platform.python_version()} on {platform.platform()}")
    for package in ("numpy", "scipy", "python-osc", "websockets", "pyserial"):
        print(f"{package} {version(package)}")
    for package in ("pylsl", "pyxdf"):  # the lsl extra
        try:
            print(f"{package} {version(package)}")
        except PackageNotFoundError:
            print(f"{package} not installed (pip install 'mocap-stream[lsl]')")
    return 0


def _view(args: argparse.Namespace) -> int:
    """Serve the viewer with no live source until Ctrl-C; the clips drawn as labelled points."""
    from .viewer.offline import clip_marks
    from .viewer.running import ViewerOptions, serve_until_stopped
    from .viewer.scene import archive_scene
    from .viewer.server import ViewerHub

    archive = load_archive(args.archive or default_archive_path())
    failed: list[Path] = []
    marks = [
        m
        for c in _each_clip(args.clips, archive.params, None, failed)
        for m in clip_marks(c, archive)
    ]
    hub = ViewerHub(archive_scene(archive, marks=tuple(marks)))
    options = ViewerOptions(args.host, args.port, args.token, tuple(args.allow_origin), args.open)
    stopped = asyncio.run(serve_until_stopped(hub, options))
    if stopped is not None:
        print(f"mocap-stream: {_STOP_WORDS[stopped]}", file=sys.stderr)
        return 128 + stopped
    return 1 if failed else 0
