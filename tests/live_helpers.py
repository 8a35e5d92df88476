"""Shared by the protocol tests: an engine run around a real source, a clip's frames as sent, and
the comparison of live points with the pure rule's."""

from __future__ import annotations

import asyncio
from collections.abc import Awaitable, Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from mocap_stream.adapters.files.bvh import load_replay
from mocap_stream.adapters.osc.udp import OscUdpSource
from mocap_stream.live.engine import Engine, Reference
from mocap_stream.live.frames import Event, Frame, Source
from mocap_stream.live.results import Result, StreamStatus
from mocap_stream.live.sinks import Sink
from mocap_stream.method.bvh import parse_bvh, read_bvh
from mocap_stream.method.kinematics import forward_kinematics
from mocap_stream.method.skeleton import PELVIS, RoleMap, map_roles
from mocap_stream.method.windows import WindowConfig, WindowPoints, stream_window_points

from conftest import TIMEOUT_S
from synthetic import bvh_text

CONFIG = WindowConfig()  # the shipped archive's live configuration
REFERENCE = Reference(np.array([[0.0, 0.0], [3.0, 4.0]]), np.array(["calm", "wild"]), CONFIG)


class ListSink(Sink):
    def __init__(self) -> None:
        self.items: list[Result | StreamStatus] = []

    def put(self, item: Result | StreamStatus) -> None:
        self.items.append(item)

    async def close(self) -> None:
        pass

    def results(self, stream: str | None = None) -> list[Result]:
        return [i for i in self.items if isinstance(i, Result) and stream in (None, i.stream)]


async def until(condition: Callable[[], bool], *, what: str = "the condition") -> None:
    """Wait (polling every 5 ms) for ``condition``; fail after TIMEOUT_S."""

    async def poll() -> None:
        while not condition():
            await asyncio.sleep(0.005)

    try:
        await asyncio.wait_for(poll(), TIMEOUT_S)
    except TimeoutError:
        raise AssertionError(f"timed out waiting for {what}") from None


async def receive_while(
    sending: Awaitable[object], source: Source, *, at_least: int
) -> list[Event]:
    """Everything the source yields while ``sending`` (a sender, a task or future) runs, and
    after it until ``at_least`` events have come (:func:`until`: on a busy machine the last
    datagrams may still wait in the socket when the sender is done); then the source is
    closed."""
    events: list[Event] = []

    async def read() -> None:
        async for event in source.events():
            events.append(event)

    reader = asyncio.create_task(read())
    await sending
    try:
        await until(lambda: len(events) >= at_least, what=f"{at_least} events")
    except AssertionError as exc:
        others = [e for e in events if not isinstance(e, Frame)]
        raise AssertionError(
            f"{exc}: {len(events)} came, the frames' others {others[:5]}"
        ) from None
    await source.close()
    await reader
    return events


def bound(source: OscUdpSource) -> bool:
    """Whether a UDP source has its port (the engine starts it)."""
    try:
        return source.port > 0
    except RuntimeError:
        return False


def total_frames(engine: Engine) -> int:
    """Frames the engine took, over all streams."""
    return sum(int(s["frames"]) for s in engine.summary().values())  # type: ignore[call-overload]


async def engine_run(
    source: Source,
    feed: Callable[[], Awaitable[None]],
    done: Callable[[Engine], bool],
    *,
    started: Callable[[], bool] = lambda: True,
) -> tuple[ListSink, Engine]:
    """Run a real Engine on ``source``; ``feed()`` once the source is ``started()``, then close
    the source once ``done(engine)``; returns the sink and the engine."""
    sink, engine = ListSink(), Engine(REFERENCE)
    running = asyncio.create_task(engine.run([source], [sink]))
    await until(lambda: started() or running.done(), what="the source to start")
    await feed()
    await until(lambda: done(engine) or running.done(), what="every frame to arrive")
    await source.close()
    await running
    return sink, engine


@dataclass(frozen=True)
class ClipFrames:
    """A shared clip's frames as a sender plays them (after the lead-in).

    Attributes
    ----------
    times_s : ndarray, (n_frames,)
    positions : ndarray, (n_frames, n_roles, 3)
    pelvis_rotation : ndarray, (n_frames, 3, 3)
    roles : RoleMap
        The file's joint of each role.
    bvh_path : Path
    lead_in_frames : int
    """

    times_s: np.ndarray
    positions: np.ndarray
    pelvis_rotation: np.ndarray
    roles: RoleMap
    bvh_path: Path
    lead_in_frames: int

    @property
    def joint_names(self) -> tuple[str, ...]:
        return self.roles.names


def clip_frames(path: Path) -> ClipFrames:
    replay = load_replay(path)
    n = replay.positions.shape[0]
    times = (np.arange(n) + replay.lead_in_frames) * replay.dt_s
    return ClipFrames(
        times, replay.positions, replay.pelvis_rotation, replay.roles, path,
        replay.lead_in_frames,
    )  # fmt: skip


def global_poses(clip: ClipFrames, joints: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """Global positions (n_frames, n, 3) and rotations (n_frames, n, 3, 3) of some of the file's
    joints, frames as sent."""
    bvh = read_bvh(clip.bvh_path)
    index = [bvh.joint_names.index(name) for name in joints]
    positions, rotations = forward_kinematics(bvh, rotations_of=index)
    start = clip.lead_in_frames
    return positions[start:, index], rotations[start:]


def assert_points_close(
    results: list[Result], expected: WindowPoints, *, atol_q: float, t_offset_s: float = 0.0
) -> None:
    """Every expected point came, at its time, with q within ``atol_q``."""
    assert len(results) == expected.t_s.size > 0, (len(results), expected.t_s.size)
    got_t = np.array([r.t_s for r in results]) - t_offset_s
    np.testing.assert_allclose(got_t, expected.t_s, rtol=0, atol=1e-5)
    got = np.array([[r.q_I, r.q_C] for r in results])
    np.testing.assert_allclose(got, expected.q, rtol=0, atol=atol_q)


def float32_tolerance(clip: ClipFrames) -> float:
    """The q tolerance of float32 positions (tests/live/test_live.py derives it): rounding moves a
    coordinate by at most 2^-24 |p|_max; a speed sample's relative error is then at most about
    2 x 2^-24 |p|_max / median per-joint step, and q, a logarithm of sums of squares, doubles it."""
    steps = np.linalg.norm(np.diff(clip.positions[:, 3:19], axis=0), axis=-1)
    return 4 * 2.0**-24 * float(np.abs(clip.positions).max()) / float(np.median(steps))


def file_points(clip: ClipFrames, **changes: np.ndarray | None) -> WindowPoints:
    """The pure rule's points of the clip's frames as sent (``positions`` and
    ``pelvis_rotation`` may be replaced, e.g. for a reduced skeleton)."""
    positions = changes.get("positions", clip.positions)
    rotation = changes["pelvis_rotation"] if "pelvis_rotation" in changes else clip.pelvis_rotation
    assert positions is not None
    return stream_window_points(clip.times_s, positions, CONFIG, pelvis_rotation=rotation)


def float32_pose_tolerance(clip: ClipFrames, position_steps: int, quaternion_steps: int) -> float:
    """The q tolerance of a wire that sends positions and the pelvis quaternion as float32 (the
    suits'): :func:`float32_tolerance` assumes each coordinate off by up to 2^-24 of the largest
    one, P; positions off by ``position_steps`` times that count as many times. A quaternion off
    by ``quaternion_steps`` x 2^-24 per component is off by up to twice that in norm, which turns
    the pelvis frame by up to 4 x ``quaternion_steps`` x 2^-24 rad and so moves a joint by that
    times its distance from the pelvis (at most R, the clip's largest): 4 ``quaternion_steps``
    R / P times the rounding of a coordinate."""
    reach = float(np.linalg.norm(clip.positions - clip.positions[:, :1], axis=-1).max())
    largest = float(np.abs(clip.positions).max())
    return (position_steps + 4 * quaternion_steps * reach / largest) * float32_tolerance(clip)


def role_clip(seed: int = 0, n_frames: int = 480) -> tuple[np.ndarray, np.ndarray]:
    """Role positions (n, 19, 3) and pelvis rotations (n, 3, 3) of a self-made 60 Hz clip."""
    bvh = parse_bvh(bvh_text(n_frames=n_frames, seed=seed, freq_hz=1.0 + seed))
    roles = map_roles(bvh.joint_names)
    positions, rotations = forward_kinematics(bvh, rotations_of=[roles.indices[PELVIS]])
    return positions[:, roles.indices], rotations[:, 0]
