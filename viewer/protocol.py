"""The viewer's wire messages (docs/viewer-protocol.md): pure builders and the control parser.

Every message is a JSON object with ``type`` and ``"v": 1``. The server sends ``hello``,
``point``, ``stream``, ``spectrum``, ``mark`` and ``mark_refused``; a page sends only the small
controls :func:`parse_control` accepts. Nothing here touches a socket: dicts and text in, dicts out.

Shapes: speed ``(n_window - 1,)`` body heights per second; psd ``(n_bins,)`` (body heights /
s)^2 per Hz at freqs_hz ``(n_bins,)``.
"""

from __future__ import annotations

import json
import math
import unicodedata
from dataclasses import dataclass
from typing import Any

import numpy as np
from mocap_stream.adapters.osc.marks import MAX_LABEL_CHARS
from mocap_stream.archive.format import live_record
from mocap_stream.live.frames import Mark, mark_dict
from mocap_stream.live.results import Result, StreamStatus
from mocap_stream.method.windows import WindowConfig

VERSION = 1
MAX_CONTROL_BYTES = 4096  # a control is a few dozen bytes; the socket refuses larger frames
MAX_STREAM_ID_CHARS = 200
DISPLAY_CUTOFF_HZ = 15.0  # human movement has next to no power above; the page plots below it
MAX_DISPLAY_POINTS = 512  # per curve of a spectrum message
MAX_HELLO_MARKS = 200  # the newest marks a page that connects is given


def _finite_or_none(value: Any) -> Any:
    """JSON has no NaN or infinity: such a number goes out as null."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, np.generic):
        return _finite_or_none(value.item())
    return value


def hello_message(
    *,
    config: WindowConfig | None,
    archive: dict[str, Any],
    streams: list[dict[str, str]],
    takes_marks: bool = False,
    marks: list[Mark] | tuple[Mark, ...] = (),
) -> dict[str, Any]:
    """The first message on every connection.

    Parameters
    ----------
    config : WindowConfig or None
        The engine's (None when nothing live runs): ``config`` is the archive's ``live`` object
        of it, ``max_gap_s`` its max_gap_s.
    archive : dict
        The scene of :func:`mocap_stream.viewer.scene.archive_scene`.
    streams : list of dict
        ``{"stream", "state", "reason"}`` of each stream the server knows.
    takes_marks : bool
        Whether a ``mark`` control goes into a live engine (``serve``), so the page offers it.
    marks : sequence of Mark
        The run's marks so far, oldest first (at most :data:`MAX_HELLO_MARKS` are sent).
    """
    return {
        "type": "hello",
        "v": VERSION,
        "config": None if config is None else live_record(config),
        "max_gap_s": None if config is None else config.max_gap_s,
        "archive": archive,
        "streams": streams,
        "takes_marks": takes_marks,
        "marks": [mark_dict(m) for m in marks[-MAX_HELLO_MARKS:]],
    }


def point_message(result: Result) -> dict[str, Any]:
    """Every field of ``result`` but its arrays."""
    fields = {k: _finite_or_none(v) for k, v in result.as_dict().items()}
    return {"type": "point", "v": VERSION, **fields}


def stream_message(status: StreamStatus) -> dict[str, Any]:
    return {
        "type": "stream",
        "v": VERSION,
        "stream": status.stream,
        "state": status.state,
        "reason": status.reason,
    }


def mark_message(mark: Mark) -> dict[str, Any]:
    """A stamped mark, from any route, as ``watch --json`` prints it."""
    return {"type": "mark", "v": VERSION, **mark_dict(mark)}


def mark_refused_message(label: str, reason: str) -> dict[str, Any]:
    """To the page whose ``mark`` was not taken: its label (shortened) and why."""
    shown = label[:MAX_LABEL_CHARS]
    return {"type": "mark_refused", "v": VERSION, "label": shown, "reason": reason}


def label_problem(label: str) -> str | None:
    """Why ``label`` cannot be a mark's, or None: 1 to :data:`MAX_LABEL_CHARS` characters
    (after the spaces at its ends are dropped), none of them a control character (a line
    break, a tab: a label is one line in a recording and on a terminal)."""
    if not label:
        return "a label cannot be empty"
    if len(label) > MAX_LABEL_CHARS:
        return f"a label has at most {MAX_LABEL_CHARS} characters; this one has {len(label)}"
    bad = next((c for c in label if unicodedata.category(c).startswith("C")), None)
    if bad is not None:
        return f"a label is one line of text: character U+{ord(bad):04X} is not allowed"
    return None


def max_decimate(values: np.ndarray, n_max: int) -> np.ndarray:
    """Indices that keep the largest value of each of at most ``n_max`` consecutive blocks.

    ``values`` (n,); returns sorted indices (<= n_max,). Peaks survive, so a spectral line stays
    at its height and frequency.
    """
    n = values.size
    if n <= n_max:
        return np.arange(n)
    size = -(-n // n_max)
    padded = np.full(size * -(-n // size), -np.inf)
    padded[:n] = values
    blocks = padded.reshape(-1, size)
    return np.arange(blocks.shape[0]) * size + np.argmax(blocks, axis=1)


def min_max_decimate(values: np.ndarray, n_max: int) -> np.ndarray:
    """Indices that keep the smallest and the largest value of consecutive blocks, in time
    order, at most ``n_max`` of them: the envelope of a series survives."""
    n = values.size
    if n <= n_max:
        return np.arange(n)
    size = -(-2 * n // n_max)
    n_blocks = -(-n // size)
    padded_max = np.full(size * n_blocks, -np.inf)
    padded_min = np.full(size * n_blocks, np.inf)
    padded_max[:n] = padded_min[:n] = values
    offsets = np.arange(n_blocks) * size
    both = np.stack(
        [
            offsets + np.argmin(padded_min.reshape(n_blocks, size), axis=1),
            offsets + np.argmax(padded_max.reshape(n_blocks, size), axis=1),
        ],
        axis=1,
    )
    return np.unique(both)


def _rounded(values: np.ndarray) -> list[float]:
    """Four significant digits: the page draws pixels, not decimals."""
    return [float(f"{v:.4g}") for v in values.tolist()]


def spectrum_message(
    result: Result,
    *,
    dt_s: float,
    freqs_hz: np.ndarray,
    k1: float,
    cutoff_hz: float = DISPLAY_CUTOFF_HZ,
    n_max: int = MAX_DISPLAY_POINTS,
) -> dict[str, Any]:
    """The window's speed and PSD of ``result``, decimated for display.

    The speed keeps each block's minimum and maximum (<= ``n_max`` samples, times from the
    window's start); the PSD keeps the bins at or below ``cutoff_hz``, then each block's
    maximum (<= ``n_max`` bins, each at its own frequency).
    """
    speed = np.asarray(result.speed, dtype=np.float64)
    keep_t = min_max_decimate(speed, n_max)
    psd = np.asarray(result.psd, dtype=np.float64)
    below = np.flatnonzero(freqs_hz[: psd.size] <= cutoff_hz)
    keep_f = below[max_decimate(psd[below], n_max)]
    return {
        "type": "spectrum",
        "v": VERSION,
        "stream": result.stream,
        "t_s": result.t_s,
        "speed_t_s": _rounded(keep_t * dt_s),
        "speed": _rounded(speed[keep_t]),
        "freqs_hz": _rounded(freqs_hz[keep_f]),
        "psd": _rounded(psd[keep_f]),
        "k1": k1,
        "cutoff_hz": cutoff_hz,
    }


@dataclass(frozen=True)
class Control:
    """A page's request: ``kind`` is ``"select"`` (``stream`` or None to clear), ``"pause"``,
    ``"resume"`` or ``"mark"`` (``label``, unchecked (:func:`label_problem`), of ``stream`` or
    of every performer)."""

    kind: str
    stream: str | None = None
    label: str = ""


def parse_control(message: str | bytes) -> Control | None:
    """The control in ``message``, or None when it is anything else (the caller counts it)."""
    if isinstance(message, bytes) or len(message) > MAX_CONTROL_BYTES:
        return None
    try:
        data = json.loads(message)
    except ValueError:
        return None
    if not isinstance(data, dict):
        return None
    kind = data.get("type")
    if kind in ("pause", "resume") and set(data) <= {"type", "v"}:
        return Control(kind)
    if kind == "select" and set(data) <= {"type", "v", "stream"}:
        stream = data.get("stream")
        if stream is None or (isinstance(stream, str) and len(stream) <= MAX_STREAM_ID_CHARS):
            return Control("select", stream)
    if kind == "mark" and set(data) <= {"type", "v", "label", "stream"}:
        label, stream = data.get("label"), data.get("stream")
        named = stream is None or (
            isinstance(stream, str) and 0 < len(stream) <= MAX_STREAM_ID_CHARS
        )
        if isinstance(label, str) and named:
            return Control("mark", stream, label.strip())
    return None


def encode(message: dict[str, Any]) -> str:
    """Compact JSON text of ``message`` (no NaN: builders send null instead)."""
    return json.dumps(message, separators=(",", ":"), allow_nan=False)
