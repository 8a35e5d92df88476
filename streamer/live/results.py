"""What the engine hands its sinks: a point per stream and hop, stream status changes, and marks.

The sinks that take them are :mod:`mocap_stream.live.sinks`'s. Pure data here.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass(frozen=True, eq=False)
class Result:
    """One live point.

    Attributes
    ----------
    stream : str
    t_s : float
        The window's last grid time, seconds on the sender's clock.
    q_I, q_C : float
        Intensity and complexity of the window.
    nearest_category : str
        Category of the nearest reference-cloud point in the (q_I, q_C) plane.
    distance : float
        Distance to that point in the (q_I, q_C) plane.
    window_s : float
    fill : float
        Fraction of the window's grid samples covered by received frames, 0 to 1.
    input_hz : float
        Measured frame rate of the stream, Hz (frames per second of sender time).
    latency_ms : float
        From the arrival of the newest frame to this result, milliseconds.
    late, duplicate, dropped : int
        Frames of this stream dropped so far: older than the newest, repeated, or lost because
        the engine's queue was full.
    invalid : int
        Unusable inputs counted for this stream so far (all reasons).
    stale : bool
        Always False on a result (a stale stream gives no points); kept so a result reads whole.
    speed : ndarray, (n_window - 1,)
        The window's whole-body speed, body heights per second (for the viewer's Fig. 1 view).
    psd : ndarray, (n_bins,)
        Its one-sided PSD, (body heights / s)^2 per Hz, at ``freqs_hz`` of the configuration.
    """

    stream: str
    t_s: float
    q_I: float  # noqa: N815 (the paper's symbols)
    q_C: float  # noqa: N815
    nearest_category: str
    distance: float
    window_s: float
    fill: float
    input_hz: float
    latency_ms: float
    late: int
    duplicate: int
    invalid: int
    dropped: int
    stale: bool
    speed: np.ndarray = field(repr=False)
    psd: np.ndarray = field(repr=False)

    def as_dict(self) -> dict[str, Any]:
        """The JSON record of ``watch --json`` and the viewer's ``point`` message (no arrays)."""
        return {
            name: getattr(self, name)
            for name in self.__dataclass_fields__
            if name not in ("speed", "psd")
        }


class State(enum.StrEnum):
    """What a stream is doing, as the sinks are told; the value is the word printed and sent."""

    NEW = "new"  # its first frame came (again, after a reset)
    LIVE = "live"  # a full window of frames: it gives points
    STALE = "stale"  # a gap or a silence: no points until a full window again
    RESET = "reset"  # the sender restarted; "new" follows
    # not a performer's state: a source whose frames the system dropped before they were read
    BUSY = "busy"


@dataclass(frozen=True)
class StreamStatus:
    """A stream appeared, went stale, came back, or restarted; or (``BUSY``, named after the
    source) the system dropped a source's frames before they were read.

    Attributes
    ----------
    stream : str
    state : State
    reason : str
        Why, in words (``"no frame for 0.61 s"``, ``"skeleton changed"``).
    """

    stream: str
    state: State
    reason: str
