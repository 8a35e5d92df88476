"""The package's rooms, read from its imports (docs/architecture.md "Rooms and rules").

Every module belongs to one room, and a room imports only rooms below it (or itself): no arrow
runs up, so no cycle. The pure modules import no I/O: no asyncio, sockets, threads, serial
ports or LSL. Every module of the tree is named here, and every module named here exists, so a
new module or a move cannot slip past the rules.
"""

from __future__ import annotations

import ast
import functools
from pathlib import Path

import pytest

from conftest import REPO

FOLDERS = {"streamer": "mocap_stream", "adapters": "mocap_stream.adapters",
           "viewer": "mocap_stream.viewer"}  # fmt: skip
# Rooms from the floor up; a module may import its own room and the rooms before it.
ROOMS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("errors", ("mocap_stream.errors",)),
    ("method", ("mocap_stream.method",)),
    ("archive", ("mocap_stream.archive",)),
    ("live", ("mocap_stream.live",)),
    ("recording", ("mocap_stream.recording",)),
    ("adapters base", ("mocap_stream.adapters.addresses", "mocap_stream.adapters.decoder",
                       "mocap_stream.adapters.retry", "mocap_stream.adapters.tally")),
    ("adapters osc and serial", ("mocap_stream.adapters.osc", "mocap_stream.adapters.serial",
                                 "mocap_stream.adapters.suits")),
    ("adapters files", ("mocap_stream.adapters.files", "mocap_stream.adapters.camera")),
    ("adapters lsl", ("mocap_stream.adapters.lsl",)),
    ("adapters urls and send", ("mocap_stream.adapters.urls", "mocap_stream.adapters.send",
                                "mocap_stream.adapters")),
    ("viewer", ("mocap_stream.viewer",)),
    ("api", ("mocap_stream",)),  # the package's face (__init__) for notebooks and hosts
    ("cli", ("mocap_stream.cli", "mocap_stream.__main__")),
)  # fmt: skip
# Pure: bytes, text, arrays or records in, values out; files at most.
PURE = {
    "mocap_stream.errors",
    *(f"mocap_stream.method.{m}" for m in ("bvh", "clips", "features", "jsonfile", "kinematics",
      "skeleton", "skeleton_report", "spectrum", "speed", "windows")),
    *(f"mocap_stream.archive.{m}" for m in ("comparison", "comparison_plot",
      "comparison_report", "evaluate", "format", "palette", "tuning")),
    *(f"mocap_stream.live.{m}" for m in ("frames", "results", "ring")),
    *(f"mocap_stream.recording.{m}" for m in ("format", "reader", "export", "report",
      "report_plot")),
    *(f"mocap_stream.adapters.{m}" for m in ("addresses", "decoder", "tally", "osc.wire",
      "osc.native", "osc.marks", "osc.vmc", "osc.humanoid", "osc.osceleton", "osc.out",
      "serial.slip", "serial.text", "lsl.channels", "files.demo_motion", "suits", "suits.address",
      "suits.rokoko", "suits.mvn", "suits.axis", "camera.landmarks")),
    *(f"mocap_stream.viewer.{m}" for m in ("checks", "protocol", "regions", "scene")),
}  # fmt: skip
IO = ("asyncio", "socket", "selectors", "serial", "websockets", "threading", "pylsl", "pyxdf",
      "signal", "subprocess", "multiprocessing", "concurrent")  # fmt: skip


@functools.cache
def modules() -> dict[str, set[str]]:
    """Every package module's name and the absolute names it imports (at any depth); read once."""
    found = {}
    for folder, package in FOLDERS.items():
        for path in sorted((REPO / folder).rglob("*.py")):
            parts = path.relative_to(REPO / folder).with_suffix("").parts
            name = ".".join((package, *parts))
            name = name.removesuffix(".__init__")
            found[name] = imports(path, name if path.stem == "__init__" else name.rsplit(".", 1)[0])
    return found


def imports(path: Path, package: str) -> set[str]:
    """Absolute names of what ``path`` (a module of ``package``) imports, and from where."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom):
            parent = package.rsplit(".", node.level - 1)[0] if node.level else ""
            base = ".".join(part for part in (parent, node.module) if part)
            names |= {base} | {f"{base}.{alias.name}" for alias in node.names}
    return names


def room_of(name: str) -> int | None:
    """The floor of the room that holds ``name``: the longest matching prefix wins."""
    best: tuple[int, int] | None = None
    for floor, (_, prefixes) in enumerate(ROOMS):
        for prefix in prefixes:
            if name == prefix or name.startswith(f"{prefix}."):
                if best is None or len(prefix) > best[0]:
                    best = (len(prefix), floor)
    return None if best is None else best[1]


def test_the_layers_are_read() -> None:
    found = modules()
    assert "mocap_stream.method.windows" in found["mocap_stream.live.ring"]
    assert "mocap_stream.live.engine" in found["mocap_stream.cli.live"]
    assert "mocap_stream.adapters.osc.wire" in found["mocap_stream.adapters.osc.native"]


def test_every_module_is_in_a_room_and_every_pure_module_exists() -> None:
    found = modules()
    homeless = sorted(name for name in found if room_of(name) is None)
    assert homeless == [], f"modules in no room of ROOMS: {homeless}"
    missing = sorted(PURE - set(found))
    assert missing == [], f"PURE names modules that do not exist: {missing}"
    for _, prefixes in ROOMS:
        for prefix in prefixes:
            assert any(n == prefix or n.startswith(f"{prefix}.") for n in found), prefix


@pytest.mark.parametrize("name", sorted(modules()))
def test_no_module_imports_a_room_above_its_own(name: str) -> None:
    floor = room_of(name)
    assert floor is not None
    above = sorted(
        i for i in modules()[name]
        if i.startswith("mocap_stream") and (room_of(i) or 0) > floor
    )  # fmt: skip
    assert above == [], f"{name} ({ROOMS[floor][0]}) imports {above}"


@pytest.mark.parametrize("name", sorted(PURE))
def test_the_pure_modules_import_no_io(name: str) -> None:
    imported = modules()[name]
    io = sorted(i for i in imported if i.split(".")[0] in IO)
    assert io == [], f"{name} imports {io}"
    packages = {n.rsplit(".", 1)[0] for n in modules()}  # `from package import module` names both
    impure = sorted(i for i in imported if i in modules() and i not in PURE | packages)
    assert impure == [], f"{name} imports the I/O modules {impure}"


def test_the_engine_reads_no_clock_and_writes_no_stream_of_its_own() -> None:
    imported = modules()["mocap_stream.live.engine"]
    assert not {"sys", "os", "signal"} & imported, imported
