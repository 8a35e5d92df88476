"""The package's layers, read from its imports: the math never reaches for the engine, the
adapters, the viewer or the command line, and only the engine and the transports touch asyncio,
sockets, threads or serial ports."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from conftest import REPO

FOLDERS = {"streamer": "mocap_stream", "adapters": "mocap_stream.adapters",
           "viewer": "mocap_stream.viewer"}  # fmt: skip
# The method and its records: pure, or reading files only.
MATH = {"errors", "bvh", "kinematics", "jsonfile", "skeleton", "skeleton_report", "speed",
        "spectrum", "features", "evaluate", "windows", "clips", "archive", "archive_build",
        "frames", "results", "ring", "comparison", "demo", "recording", "recording_reader",
        "recording_export"}  # fmt: skip
# The adapters' wire formats: pure decoders and encoders, as the math is.
PURE = {"osc_wire", "native_osc", "decoder", "tally", "humanoid", "vmc", "osceleton", "slip",
        "serial_text", "osc_out", "lsl_channels"}  # fmt: skip
UPPER = ("mocap_stream.engine", "mocap_stream.adapters", "mocap_stream.viewer",
         "mocap_stream.cli", "mocap_stream.archive_cli", "mocap_stream.cli_options",
         "mocap_stream.live_cli", "mocap_stream.sinks")  # fmt: skip
IO = ("asyncio", "socket", "selectors", "serial", "websockets", "threading", "pylsl", "pyxdf")
# Modules allowed to do I/O of their own: the engine, the sinks, the command line, transports.
IO_MODULES = {"mocap_stream.engine", "mocap_stream.sinks", "mocap_stream.cli",
              "mocap_stream.live_cli", "mocap_stream.recorder",
              "mocap_stream.recording_cli"}  # fmt: skip


def modules() -> dict[str, set[str]]:
    """Every package module's name and the absolute names it imports (at any depth)."""
    found = {}
    for folder, package in FOLDERS.items():
        for path in sorted((REPO / folder).glob("*.py")):
            name = package if path.stem == "__init__" else f"{package}.{path.stem}"
            found[name] = imports(path, package)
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


def test_the_layers_are_read() -> None:
    found = modules()
    assert "mocap_stream.windows" in found["mocap_stream.ring"]  # relative imports resolve
    assert "mocap_stream.engine" in found["mocap_stream.live_cli"]


@pytest.mark.parametrize("name", sorted(f"mocap_stream.{m}" for m in MATH))
def test_the_math_never_imports_the_layers_above_it(name: str) -> None:
    imported = modules().get(name)
    if imported is None:
        pytest.skip(f"{name} does not exist (yet)")
    above = sorted(i for i in imported if any(i == u or i.startswith(f"{u}.") for u in UPPER))
    assert above == [], f"{name} imports {above}"
    io = sorted(i for i in imported if i.split(".")[0] in IO)
    assert io == [], f"{name} imports {io}"


@pytest.mark.parametrize("name", sorted(f"mocap_stream.adapters.{m}" for m in PURE))
def test_the_wire_formats_are_pure(name: str) -> None:
    imported = modules()[name]
    io = sorted(i for i in imported if i.split(".")[0] in IO)
    assert io == [], f"{name} imports {io}"
    impure = sorted(
        i for i in imported
        if i.startswith("mocap_stream.adapters.") and i.split(".")[2] not in PURE
    )  # fmt: skip
    assert impure == [], f"{name} imports {impure}"
    upper = tuple(u for u in UPPER if u != "mocap_stream.adapters")
    above = sorted(i for i in imported if any(i == u or i.startswith(f"{u}.") for u in upper))
    assert above == [], f"{name} imports {above}"


def test_only_the_engine_and_the_transports_do_io() -> None:
    for name, imported in modules().items():
        io = sorted(i for i in imported if i.split(".")[0] in IO)
        transport = name.startswith(("mocap_stream.adapters.", "mocap_stream.viewer."))
        if io and not transport:
            assert name in IO_MODULES, f"{name} imports {io}"
