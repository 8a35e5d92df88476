"""The live commands of ``mocap-stream`` (``watch``, ``send``, ``serve``, ``demo``, and from
:mod:`~mocap_stream.cli.recording` ``record`` and ``recording``): their options, and the asyncio
run around the engine and the sources. :mod:`mocap_stream.cli.main` dispatches here; the stop on
SIGINT and SIGTERM is the engine's :func:`~mocap_stream.live.lifecycle.run_until_signal`.

The asyncio, network and engine modules are imported when a live command runs, so that the
offline commands start without them.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from mocap_stream.archive.format import Archive, default_archive_path, load_archive
from mocap_stream.cli.archive import without_cloud
from mocap_stream.cli.options import (
    JOINT_MAP_HELP,
    JOINT_MAP_URLS_HELP,
    UsageError,
    open_sources,
    plural,
    positive_number,
    say,
    viewer_options,
)
from mocap_stream.cli.recording import (
    RECORDING_COMMANDS,
    add_control_option,
    add_record_options,
    add_recording_commands,
    discard_if_empty,
    mark_sources,
    open_recorder,
    print_recorded,
    say_unheard,
)
from mocap_stream.errors import ArchiveError, SourceError
from mocap_stream.method.windows import MAX_GAP_S, WindowConfig

if TYPE_CHECKING:
    import signal

    from mocap_stream.live.engine import Engine, Reference
    from mocap_stream.live.frames import Source
    from mocap_stream.live.sinks import Sink
    from mocap_stream.recording.recorder import Recorder
    from mocap_stream.viewer.running import ViewerOptions

INPUT_FAILED = 1  # a source that cannot start: its file is missing, its port in use


def add_engine_options(parser: argparse.ArgumentParser, *, source_required: bool = True) -> None:
    """``--source``, ``--archive`` and the live configuration, shared by every live command."""
    parser.add_argument(
        "--source", action="append", required=source_required, default=[], metavar="URL",
        help="bvh:FILE[?speed=1&loop=0], osc://HOST:PORT[?format=native|vmc|osceleton], "
        "serial:DEVICE[?baud=115200&format=slip|text], lsl:NAME[?type=MoCap&source_id=ID], "
        "xdf:FILE[?stream=NAME&speed=1&loop=0], recording:FILE[?speed=1&loop=0&decode=0], "
        "camera:0[?width=1280&height=720&fps=30], video:FILE[?speed=1&loop=0]; repeat for more",
    )  # fmt: skip
    parser.add_argument(
        "--archive", type=Path, metavar="FILE",
        help="reference archive with live clouds (default: the shipped one)",
    )  # fmt: skip
    parser.add_argument("--joint-map", type=Path, metavar="MAP.json", help=JOINT_MAP_URLS_HELP)
    seconds = positive_number("seconds")
    parser.add_argument("--window-s", type=seconds, help="window length, seconds (archive's)")
    parser.add_argument("--hop-s", type=seconds, help="seconds between points (archive's)")
    parser.add_argument("--fs-hz", type=positive_number("Hz"), help="grid rate, Hz (archive's)")
    parser.add_argument(
        "--max-gap-s", type=seconds, default=MAX_GAP_S,
        help=f"a longer silence makes a stream stale, seconds (default {MAX_GAP_S:g})",
    )  # fmt: skip
    parser.add_argument(
        "--send", action="append", default=[], type=_send_url,
        metavar="osc://HOST:PORT[?format=mocap|wekinator&stream=ID&time=d|f|none]|lsl[:NAME]",
        help="send /mocap/features and /mocap/health there (or Wekinator's /wek/inputs), or "
        "publish them as one LSL stream per performer; repeat for more",
    )  # fmt: skip
    add_record_options(parser)
    add_control_option(parser)


def _is_lsl(url: str) -> bool:
    return url.lower() == "lsl" or url.lower().startswith("lsl:")


def _features_url(text: str) -> str:
    from mocap_stream.adapters.lsl.feed import parse_features_from

    try:
        parse_features_from(text)
    except SourceError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from exc
    return text


def _send_url(text: str) -> str:
    from mocap_stream.adapters.osc.sink import parse_send_url

    try:
        if _is_lsl(text):
            from mocap_stream.adapters.lsl.outlet import parse_lsl_send

            parse_lsl_send(text)
        else:
            parse_send_url(text)
    except SourceError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from exc
    return text


def engine_sinks(
    args: argparse.Namespace, engine: Engine, sources: Sequence[Source] = ()
) -> list[Sink]:
    """The ``--send`` sinks of a live command; call inside the running event loop. An LSL
    sink stamps the points of ``sources`` that are LSL streams with their own clock.

    Raises SourceError when a destination's host cannot be resolved, or pylsl is missing.
    """
    from mocap_stream.adapters.osc.sink import OscSink

    sinks: list[Sink] = []
    for url in args.send:
        if _is_lsl(url):
            from mocap_stream.adapters.lsl.outlet import features_sink

            sinks.append(features_sink(url, engine.config, sources))
        else:
            sinks.append(OscSink(url, summary=engine.summary))
    return sinks


def add_live_commands(commands: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    watch = commands.add_parser("watch", help="live points of every stream, printed as they come")
    add_engine_options(watch)
    watch.add_argument("--json", action="store_true", help="one JSON object per line")
    send = commands.add_parser(
        "send", help="play a BVH file or a recording out as a live sender would"
    )
    send.add_argument("file", type=Path, metavar="FILE", help="BVH file or recording")
    send.add_argument(
        "--to", required=True, type=_destination,
        metavar="osc://HOST:PORT|serial:DEVICE|lsl:NAME|rokoko://|mvn://",
        help="where to send: UDP, a serial line (?baud=115200&format=slip|text), or an LSL "
        "motion stream of that name",
    )  # fmt: skip
    send.add_argument(
        "--format", choices=("native", "vmc", "osceleton", "rokoko", "mvn", "axis", "axis-binary"),
        default="native",
        help="the messages: mocap-stream's own (default), VMC bones, OSCeleton joints, or a "
        "suit's stream (rokoko, mvn, axis, axis-binary: --to rokoko://HOST:PORT[?lz4=1], "
        "mvn://HOST:PORT, axis://HOST:PORT)",
    )  # fmt: skip
    send.add_argument(
        "--speed", type=_speed, default=1.0, metavar="S|max",
        help="pace relative to real time (default 1); max: as fast as possible, may overflow "
        "a receiver on this machine",
    )  # fmt: skip
    send.add_argument("--loop", action="store_true", help="start again at the end, until Ctrl-C")
    send.add_argument("--stream-id", help="a BVH file's stream id (default: its name without .bvh)")
    send.add_argument("--joint-map", type=Path, metavar="MAP.json", help=JOINT_MAP_HELP)
    serve = commands.add_parser(
        "serve", help="live points of every stream on the scatter viewer, in a browser"
    )
    add_engine_options(serve, source_required=False)
    serve.add_argument(
        "--features-from", type=_features_url, metavar="lsl[:NAME]",
        help="also draw the points of engines on other computers that publish them with --send "
        "lsl (lsl:NAME: only those of --send lsl:NAME); --source is then optional",
    )  # fmt: skip
    viewer_options(serve)
    serve.add_argument("--open", action="store_true", help="open the page in a browser")
    demo = commands.add_parser(
        "demo", help="the viewer with a demonstration performer (no mocap system needed)"
    )
    viewer_options(demo)
    demo.add_argument("--no-open", action="store_true", help="do not open a browser")
    demo.add_argument(
        "--source", action="append", default=[], metavar="URL",
        help="watch this source instead of the demonstration performer (camera:0); repeatable",
    )  # fmt: skip
    add_recording_commands(commands)


def _destination(text: str) -> str:
    """``send --to``, checked as a URL before anything is read or opened."""
    from mocap_stream.adapters.addresses import parse_osc_url
    from mocap_stream.adapters.suits.address import parse_suit_url
    from mocap_stream.adapters.suits.axis import parse_axis_url
    from mocap_stream.adapters.urls import OSC_FORMATS, parse_serial_url

    query = text.partition("?")[2]
    scheme = text.partition(":")[0].lower()
    try:
        if scheme in ("rokoko", "mvn"):  # which --format goes there is checked as it starts
            parse_suit_url(text, what="destination", extra=("lz4",) if scheme == "rokoko" else ())
        elif scheme == "axis":
            parse_axis_url(text, what="destination")
        elif _is_lsl(text):
            if not text.partition(":")[2]:
                raise SourceError(f"{text}: an LSL stream to send to is written lsl:NAME")
        elif text.lower().startswith("serial:"):
            parse_serial_url(text, what="destination")
            if "osc=" in query:
                raise SourceError(f"{text}: the OSC format of a send is --format's, not osc=")
        else:
            parse_osc_url(text, formats=OSC_FORMATS, what="destination")
            if "format=" in query:
                raise SourceError(f"{text}: the format of a send is --format's, not format=")
    except SourceError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from exc
    return text


def _speed(text: str) -> float | str:
    from mocap_stream.adapters.urls import parse_speed

    try:
        return parse_speed(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"{text!r}: {exc}") from exc


def run_live(args: argparse.Namespace) -> int:
    """Run the live command ``args.command`` (one of :data:`LIVE_COMMANDS`)."""
    return LIVE_COMMANDS[args.command](args)


def engine_reference(archive: Archive, args: argparse.Namespace) -> Reference:
    """The archive's clouds under its own configuration (its first, in a version-3 archive of
    several) with any of ``--window-s --hop-s --fs-hz --max-gap-s`` replaced
    (:func:`~mocap_stream.live.engine.archive_reference`); each category with no cloud point
    there is named once on stderr."""
    from mocap_stream.live.engine import archive_reference

    try:
        reference = archive_reference(
            archive, window_s=getattr(args, "window_s", None), hop_s=getattr(args, "hop_s", None),
            grid_hz=getattr(args, "fs_hz", None), max_gap_s=getattr(args, "max_gap_s", None),
        )  # fmt: skip
    except ArchiveError:
        raise  # an archive made under another configuration: an input that fails
    except ValueError as exc:  # a window of fewer than 4 samples, say: a usage error
        raise UsageError(str(exc)) from exc
    for category in archive.select(reference.config).categories_without_cloud():
        warning = without_cloud(category, reference.config)
        print(f"mocap-stream: warning: {warning}", file=sys.stderr)
    return reference


def run_watch(args: argparse.Namespace) -> int:
    """``watch``: 0 when the sources end, 128 + the signal when stopped, 1 when a source
    cannot start, 2 for a URL that breaks its rule."""
    import asyncio

    from mocap_stream.live.engine import Engine
    from mocap_stream.live.lifecycle import run_until_signal
    from mocap_stream.live.sinks import LineSink

    archive = load_archive(args.archive or default_archive_path())
    reference = engine_reference(archive, args)
    recorder = None

    async def serve(recording: list[Sink]) -> signal.Signals | None:
        sinks = engine_sinks(args, engine, sources)
        sinks += [LineSink(sys.stdout, as_json=args.json), *recording]
        return await run_until_signal(engine, sources, sinks)

    try:
        sources = open_sources(args.source, args.joint_map)
        marks = mark_sources(args, keyboard=True)
        recorder = open_recorder(args, sources, marks)
        taps = [] if recorder is None else [recorder.tap]
        engine = Engine(reference, taps=taps, announce=say)
        sources += [source for _, source in marks]
        stopped = asyncio.run(serve([] if recorder is None else [recorder]))
    except SourceError as exc:
        return _could_not_start(exc, recorder)
    return _stopped(engine, recorder, stopped, args.source)


def _could_not_start(exc: SourceError, recorder: Recorder | None) -> int:
    """A source that cannot start: one line, no empty recording left behind, exit 1."""
    discard_if_empty(recorder)
    print(f"mocap-stream: error: {exc}", file=sys.stderr)
    return INPUT_FAILED


def _stopped(
    engine: Engine, recorder: Recorder | None, stopped: signal.Signals | None, urls: list[str]
) -> int:
    """The summaries of a live run that ended, and its exit status (128 + the signal)."""
    print_summary(engine, urls)
    if recorder is not None:
        print_recorded(recorder)
    return 0 if stopped is None else 128 + stopped


def print_summary(engine: Engine, urls: Sequence[str] = ()) -> None:
    """One line per stream on stderr: what came in, what was dropped by reason, and why a
    stream that sent frames gave no point; or, when no one was heard, on which ``urls``."""
    summary = engine.summary()
    if not summary and urls:
        say_unheard(urls)
    for name, counts in summary.items():
        invalid = counts["invalid"]
        assert isinstance(invalid, dict)
        bad = ", ".join(f"{reason} {n}" for reason, n in sorted(invalid.items())) or "none"
        print(
            f"mocap-stream: {name}: {plural(counts['frames'], 'frame')}, "  # type: ignore[arg-type]
            f"{plural(counts['points'], 'point')}"  # type: ignore[arg-type]
            f"{_why_no_point(counts, engine.config)}; "
            f"late {counts['late']}, duplicate {counts['duplicate']}, "
            f"dropped {counts['dropped']}; invalid: {bad}",
            file=sys.stderr,
        )


def _why_no_point(counts: dict[str, object], config: WindowConfig) -> str:
    """``: shorter than one 3 s window`` for a stream that sent frames but gave no point."""
    if counts["points"] or not counts["frames"]:
        return ""
    span_s = counts["span_s"]
    assert isinstance(span_s, float)
    if span_s < config.window_s:
        return f": shorter than one {config.window_s:g} s window ({span_s:.2f} s of frames)"
    return (
        f": no {config.window_s:g} s window without a gap of more than {config.max_gap_s:g} s "
        f"({span_s:.2f} s of frames)"
    )


def run_send(args: argparse.Namespace) -> int:
    """``send``: play a BVH file or a recording out in ``--format`` to ``--to``, or a BVH file as
    an LSL motion stream."""
    import asyncio

    from mocap_stream.adapters.send import send_file
    from mocap_stream.adapters.urls import parse_serial_url

    if _is_lsl(args.to):
        return _send_lsl(args)
    serial = args.to.lower().startswith("serial:")
    if serial and parse_serial_url(args.to).format == "text" and args.format != "native":
        raise UsageError(f"{args.to}: text lines carry positions only; give --format native")
    summary = asyncio.run(
        send_file(
            args.file, args.to, format=args.format, speed=args.speed, loop=args.loop,
            stream=args.stream_id, joint_map=_send_joint_map(args),
        )
    )  # fmt: skip
    print(f"{args.file}: {plural(summary.n_frames, 'frame')} sent to {summary.to}")
    return 0


def _send_joint_map(args: argparse.Namespace) -> dict[str, str] | None:
    """``send --joint-map``, read; for a BVH file only (a recording holds role positions)."""
    from mocap_stream.adapters.send import is_recording
    from mocap_stream.method.skeleton import load_joint_map

    if args.joint_map is None:
        return None
    if is_recording(args.file):
        raise UsageError(f"{args.file}: a recording holds role positions; drop --joint-map")
    return load_joint_map(args.joint_map)


def _send_lsl(args: argparse.Namespace) -> int:
    import asyncio

    from mocap_stream.adapters.send import send_lsl

    if args.format != "native":
        raise UsageError(f"{args.to}: an LSL stream carries positions; --format does not apply")

    def waiting(line: str) -> None:
        print(f"mocap-stream: {line}", file=sys.stderr, flush=True)

    summary = asyncio.run(
        send_lsl(
            args.file, args.to, speed=args.speed, loop=args.loop, stream=args.stream_id,
            waiting=waiting, joint_map=_send_joint_map(args),
        )
    )  # fmt: skip
    print(f"{args.file}: {plural(summary.n_frames, 'frame')} sent to {summary.to}")
    return 0


def _viewer(args: argparse.Namespace, *, open_browser: bool) -> ViewerOptions:
    from mocap_stream.viewer.running import ViewerOptions

    return ViewerOptions(args.host, args.port, args.token, tuple(args.allow_origin), open_browser)


def run_serve(args: argparse.Namespace) -> int:
    """``serve``: the engine and the viewer on one port until stopped (128 + the signal); 1 when
    a source cannot start, 2 for a URL that breaks its rule. ``--send`` and ``--record`` work
    as on ``watch``; ``--features-from lsl`` draws other computers' engines too (then
    ``--source`` may be left out)."""
    import asyncio

    from mocap_stream.live.engine import Engine
    from mocap_stream.viewer.hub import ViewerHub
    from mocap_stream.viewer.marks import PAGE, PageMarks
    from mocap_stream.viewer.running import Feed, serve_engine
    from mocap_stream.viewer.scene import archive_scene

    if not args.source and args.features_from is None:
        raise UsageError(
            "serve needs --source URL, or --features-from lsl to draw other computers' engines"
        )
    archive = load_archive(args.archive or default_archive_path())
    reference = engine_reference(archive, args)
    scene = archive_scene(archive.select(reference.config))  # the clouds the engine runs
    page_marks = PageMarks()  # the page's marks take the control port's path
    hub = ViewerHub(scene, config=reference.config, marks=page_marks)
    recorder = None
    try:
        feeds: list[Feed] = []
        if args.features_from is not None:
            from mocap_stream.adapters.lsl.feed import LslFeatureFeed, parse_features_from

            prefix = parse_features_from(args.features_from)
            feeds.append(LslFeatureFeed(reference, prefix=prefix))
        sources = open_sources(args.source, args.joint_map)
        marks = [*mark_sources(args, keyboard=False), (PAGE, page_marks)]
        recorder = open_recorder(args, sources, marks)
        taps = [] if recorder is None else [recorder.tap]
        engine = Engine(reference, taps=taps, announce=say)
        sources += [source for _, source in marks]
        recording: list[Sink] = [] if recorder is None else [recorder]

        async def serving() -> signal.Signals | None:
            sinks = engine_sinks(args, engine, sources) + recording  # inside the loop
            options = _viewer(args, open_browser=args.open)
            return await serve_engine(engine, sources, hub, options, sinks=sinks, feeds=feeds)

        stopped = asyncio.run(serving())
    except SourceError as exc:
        return _could_not_start(exc, recorder)
    return _stopped(engine, recorder, stopped, args.source)


def run_demo(args: argparse.Namespace) -> int:
    """``demo``: ``serve`` with the shipped archive and the demonstration performer, sent over
    loopback OSC (or the ``--source`` URLs instead); opens a browser unless ``--no-open``; 2 when
    a source cannot start."""
    import asyncio

    from mocap_stream.adapters.files.demo import DemoPerformer
    from mocap_stream.live.engine import Engine
    from mocap_stream.viewer.hub import ViewerHub
    from mocap_stream.viewer.marks import PageMarks
    from mocap_stream.viewer.running import serve_engine
    from mocap_stream.viewer.scene import archive_scene

    archive = load_archive(default_archive_path())
    engine = Engine(engine_reference(archive, args))
    page_marks = PageMarks()
    hub = ViewerHub(archive_scene(archive), config=engine.config, marks=page_marks)
    options = _viewer(args, open_browser=not args.no_open)
    try:
        sources = open_sources(args.source) or [DemoPerformer()]
        sources.append(page_marks)
        stopped = asyncio.run(serve_engine(engine, sources, hub, options))
    except SourceError as exc:
        return _could_not_start(exc, None)
    print_summary(engine, args.source or ["demo"])
    return 0 if stopped is None else 128 + stopped


LIVE_COMMANDS = {
    "watch": run_watch, "send": run_send, "serve": run_serve, "demo": run_demo,
    **RECORDING_COMMANDS,
}  # fmt: skip
