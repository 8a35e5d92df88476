"""Options and helpers the commands share: the feature parameters, the live window
configuration, numbers and ports, job counts, the usage error, the sources of ``--source`` URLs,
and the loop over clips that reports a failing file and goes on.

Argument parsing and stderr only; the features come from :mod:`mocap_stream.method.clips`.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable, Iterator, Sequence
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING
from urllib.parse import quote

from mocap_stream.errors import MocapError, SourceError
from mocap_stream.method.clips import ClipFailure, ClipFeatures, bvh_features, try_clip
from mocap_stream.method.features import MAX_SIGMA_S, FeatureParams
from mocap_stream.method.skeleton import load_joint_map
from mocap_stream.method.spectrum import K1, K2
from mocap_stream.method.speed import MAX_RATE_HZ, SIGMA_S, TRIM_RATIO
from mocap_stream.method.windows import WindowConfig

if TYPE_CHECKING:
    from mocap_stream.live.frames import Source

JOINT_MAP_HELP = "JSON file of role -> joint name, for skeletons no layout knows"
JOINT_MAP_URLS_HELP = f"{JOINT_MAP_HELP}; for the bvh: sources (others: ?joint_map=FILE)"


class UsageError(MocapError):
    """A command line whose values break a rule argparse cannot check on one value alone (a
    source URL, two options together): exit 2, as argparse's own usage errors."""


def plural(n: int, word: str) -> str:
    """``1 stream``, ``2 streams``, ``0 streams``."""
    return f"{n} {word}" if n == 1 else f"{n} {word}s"


def warn(message: str) -> None:
    """A warning as one line on stderr."""
    print(f"mocap-stream: warning: {message}", file=sys.stderr)


def say(line: str) -> None:
    """A notice as one line on stderr, at once (a source listening: the sender may start)."""
    print(f"mocap-stream: {line}", file=sys.stderr, flush=True)


def param_type(name: str) -> Callable[[str], float]:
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


def positive_number(unit: str) -> Callable[[str], float]:
    """An argparse type for a finite number > 0 of ``unit`` (seconds, Hz)."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            value = math.nan
        if not (math.isfinite(value) and value > 0):
            raise argparse.ArgumentTypeError(f"{text!r} must be a number of {unit} > 0")
        return value

    return parse


def port_number(text: str) -> int:
    """An argparse type for a TCP or UDP port: a whole number from 0 to 65535."""
    if not (text.isascii() and text.isdigit() and int(text) <= 65535):
        raise argparse.ArgumentTypeError(f"{text!r} must be a whole number from 0 to 65535")
    return int(text)


def feature_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--k1", type=param_type("k1"), default=K1,
        help=f"q_I frequency weight, >= 0 (default {K1:g})",
    )  # fmt: skip
    parser.add_argument(
        "--k2", type=param_type("k2"), default=K2,
        help=f"q_C frequency weight, >= 0 (default {K2:g})",
    )  # fmt: skip
    parser.add_argument(
        "--sigma-s", type=param_type("sigma_s"), default=SIGMA_S,
        help=f"Gaussian jitter filter, seconds, 0 to {MAX_SIGMA_S:g} (default {SIGMA_S:g})",
    )  # fmt: skip
    parser.add_argument(
        "--no-trim", action="store_true",
        help=f"keep the whole speed signal (default: from the first to the last sample above "
        f"{TRIM_RATIO:g} x its mean)",
    )  # fmt: skip
    parser.add_argument(
        "--resample-hz", type=param_type("resample_hz"), default=None, metavar="HZ",
        help=f"resample to this rate, Hz, up to {MAX_RATE_HZ:g} (default: the file's own)",
    )  # fmt: skip
    parser.add_argument(
        "--fs-hz", dest="resample_hz", type=param_type("resample_hz"), action=_OldResampleHz,
        help=argparse.SUPPRESS,
    )  # fmt: skip


class _OldResampleHz(argparse.Action):
    """``--fs-hz``, the old name of ``--resample-hz``, accepted for one release; said once."""

    def __call__(
        self,
        parser: argparse.ArgumentParser,
        namespace: argparse.Namespace,
        values: object,
        option_string: str | None = None,
    ) -> None:
        if not getattr(namespace, "_warned_old_resample_hz", False):
            warn("--fs-hz is the old name of --resample-hz and goes in the next release; "
                 "use --resample-hz")  # fmt: skip
            namespace._warned_old_resample_hz = True
        setattr(namespace, self.dest, values)


def feature_params(args: argparse.Namespace) -> FeatureParams:
    return FeatureParams(
        k1=args.k1, k2=args.k2, sigma_s=args.sigma_s, trim=not args.no_trim,
        resample_hz=args.resample_hz,
    )  # fmt: skip


def live_options(parser: argparse.ArgumentParser) -> None:
    defaults = WindowConfig()
    group = parser.add_argument_group(
        "live reference clouds",
        "the window configuration of the clips' clouds, which live points are compared with "
        "(k1, k2 and sigma-s as above; --resample-hz resamples the whole clips only)",
    )
    group.add_argument(
        "--window-s", type=_window_lengths, default=(defaults.window_s,),
        metavar="S[,S...]",
        help=f"window length, seconds (default {defaults.window_s:g}); several, comma-separated "
        "(3,4,6; each above its --height-s), store a cloud per length, the first the live "
        "commands' default",
    )  # fmt: skip
    for option, name, unit, help_ in (
        ("--hop-s", "hop_s", "seconds", "seconds between two windows' ends"),
        ("--live-fs-hz", "grid_hz", "Hz", "the windows' common grid rate, Hz"),
    ):
        value = getattr(defaults, name)
        group.add_argument(
            option, type=positive_number(unit), default=value, help=f"{help_} (default {value:g})"
        )
    group.add_argument(
        "--height-s", type=_lengths, default=(defaults.height_s,),
        metavar="S[,S...]",
        help="seconds the body height is measured over, below the window (default "
        f"{defaults.height_s:g}); one for every --window-s length, or one per length in its "
        "order (--window-s 3,2 --height-s 2,1.5)",
    )  # fmt: skip


def _lengths(text: str) -> tuple[float, ...]:
    """One length, or several comma-separated, each a number of seconds > 0."""
    return tuple(positive_number("seconds")(part) for part in text.split(","))


def _window_lengths(text: str) -> tuple[float, ...]:
    """``--window-s``: :func:`_lengths`, each once."""
    lengths = _lengths(text)
    if len(set(lengths)) != len(lengths):
        raise argparse.ArgumentTypeError(f"{text!r}: a window length is given twice")
    return lengths


def live_config(args: argparse.Namespace) -> WindowConfig | tuple[WindowConfig, ...]:
    """The window configuration of ``live_options``, or one per ``--window-s`` length (each
    with its own ``--height-s``, or all with the one given); UsageError for values that do not
    fit together (a window of fewer than 4 samples, a height measured over a whole window or
    more, a count of heights that is neither one nor the windows')."""
    heights = args.height_s
    if len(heights) not in (1, len(args.window_s)):
        raise UsageError(
            f"--height-s gives {len(heights)} heights for {len(args.window_s)} --window-s "
            "lengths: give one for them all, or one per length in their order"
        )
    if len(heights) == 1:
        heights *= len(args.window_s)
    configs = []
    for window_s, height_s in zip(args.window_s, heights, strict=True):
        if height_s >= window_s:
            raise UsageError(
                f"--height-s {height_s:g} must be below --window-s {window_s:g}: a "
                "stream's first window is scored only once its height is measured"
            )
        try:
            configs.append(
                WindowConfig(
                    window_s=window_s,
                    hop_s=args.hop_s,
                    grid_hz=args.live_fs_hz,
                    sigma_s=args.sigma_s,
                    k1=args.k1,
                    k2=args.k2,
                    height_s=height_s,
                )  # fmt: skip
            )
        except ValueError as exc:
            raise UsageError(str(exc)) from exc
    return configs[0] if len(configs) == 1 else tuple(configs)


def open_sources(urls: Sequence[str], joint_map: Path | None = None) -> list[Source]:
    """The sources the URLs name, not yet started; a URL that breaks its rule is a UsageError
    (a source that then cannot start, a file missing or a port in use, is an input failing).
    ``joint_map`` (``--joint-map``) is given to each ``bvh:`` URL without a joint map of its own."""
    from mocap_stream.adapters import open_source

    try:
        return [open_source(with_joint_map(url, joint_map)) for url in urls]
    except SourceError as exc:
        raise UsageError(str(exc)) from exc


def with_joint_map(url: str, joint_map: Path | None) -> str:
    """``url`` with ``joint_map=FILE`` added, for a ``bvh:`` URL that has none."""
    if joint_map is None or not url.lower().startswith("bvh:"):
        return url
    query = url.partition("?")[2]
    if any(item.partition("=")[0] == "joint_map" for item in query.split("&")):
        return url
    return f"{url}{'&' if query else '?'}joint_map={quote(str(joint_map), safe='/')}"


def job_count(text: str) -> int:
    if not (text.isascii() and text.isdigit() and 1 <= int(text) <= 256):
        raise argparse.ArgumentTypeError(f"{text!r} must be a whole number from 1 to 256")
    return int(text)


def each_clip(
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


def viewer_options(parser: argparse.ArgumentParser) -> None:
    """The options of each command serving the page: --host, --port, --token, --allow-origin."""
    parser.add_argument("--host", default="127.0.0.1", help="address to serve on (127.0.0.1)")
    parser.add_argument(
        "--port", type=port_number, default=8765, help="port of the page and socket (8765)"
    )
    parser.add_argument("--token", help="require ?token=TOKEN on every path (page, files, socket)")
    parser.add_argument(
        "--allow-origin", action="append", default=[], metavar="ORIGIN",
        help="another page origin (http://name:port) that may open the socket; repeatable",
    )  # fmt: skip
