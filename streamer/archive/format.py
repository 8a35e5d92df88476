"""The reference archive file: labelled clips' points and clouds in one versioned JSON file,
written and read back with every field checked.

The format is documented in docs/archive-format.md. Reads and writes archive files only; the
build that computes the clips is :mod:`mocap_stream.archive.build`'s.
"""

from __future__ import annotations

import json
import shlex
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, fields, replace
from importlib.resources import files
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
from mocap_stream.errors import ArchiveError
from mocap_stream.method.features import FeatureParams, is_finite_number, with_keys
from mocap_stream.method.jsonfile import read_json
from mocap_stream.method.windows import WindowConfig

FORMAT = "mocap-stream-archive"
VERSION = 2  # what build_archive writes for one live configuration
VERSION_CONFIGS = 3  # what it writes for several: a cloud per configuration
READABLE = (1, 2, 3)  # what load_archive reads; version 1 has no live reference clouds


def _is_count(value: object) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value >= 0


def _is_trim_range(value: object) -> bool:
    return value is None or (
        isinstance(value, list) and len(value) == 2 and all(_is_count(v) for v in value)
    )


def _is_numbers(value: object) -> bool:
    return isinstance(value, list) and all(is_finite_number(v) for v in value)


def _is_pairs(value: object) -> bool:
    return isinstance(value, list) and all(
        isinstance(pair, list) and len(pair) == 2 and _is_numbers(pair) for pair in value
    )


@dataclass(frozen=True)
class ArchiveClip:
    """One entry of an archive's ``clips`` (docs/archive-format.md).

    Attributes
    ----------
    id : str
        ``source`` without ``.bvh``; unique in the archive.
    category, source, sha256 : str
        The label, the path relative to the dataset folder, the SHA-256 of the file's bytes.
    license : str or None
    layout : str
        Skeleton layout that filled the roles.
    n_frames : int
        Frames in the file.
    fs_hz : float
        Rate of the whole-clip speed signal, Hz.
    lead_in_frames : int
        Reference-pose frames dropped from the start.
    trim_range : tuple of int or None
        0-based inclusive (n1, n2) speed indices kept, counted after the lead-in.
    n_samples : int
        Speed samples that entered the whole-clip spectrum.
    height : float
        Body height H over all frames, the file's length unit.
    q_I, q_C : float
        The whole-clip point.
    cloud_t_s : tuple of float, (n_points,), or None
        Each window's last grid time, seconds from the file's first frame; None in a version-1
        archive, empty for a clip shorter than one window.
    cloud : tuple of (q_I, q_C), (n_points,), or None
        The window points, under the archive's live configuration (the first of a version-3
        archive's, or the one :meth:`Archive.select` chose).
    clouds : tuple of (cloud_t_s, cloud), or None
        In a version-3 archive, the times and points under each of its configurations, in the
        order of :attr:`Archive.configs`; None otherwise.
    """

    id: str
    category: str
    source: str
    sha256: str
    license: str | None
    layout: str
    n_frames: int
    fs_hz: float
    lead_in_frames: int
    trim_range: tuple[int, int] | None
    n_samples: int
    height: float
    q_I: float  # noqa: N815 (the paper's symbols)
    q_C: float  # noqa: N815
    cloud_t_s: tuple[float, ...] | None
    cloud: tuple[tuple[float, float], ...] | None
    clouds: tuple[tuple[tuple[float, ...], tuple[tuple[float, float], ...]], ...] | None = None

    @property
    def cloud_points(self) -> np.ndarray:
        """The cloud as an array, shape (n_points, 2); (0, 2) without one."""
        return np.array(self.cloud or (), dtype=np.float64).reshape(-1, 2)

    def as_dict(self) -> dict[str, Any]:
        """The entry as the current version writes it."""
        record = asdict(self)
        for field in ("trim_range", "cloud_t_s"):
            record[field] = None if record[field] is None else list(record[field])
        record["cloud"] = None if self.cloud is None else [list(pair) for pair in self.cloud]
        del record["clouds"]
        if self.clouds is not None:  # version 3: every configuration's, in place of one
            del record["cloud_t_s"], record["cloud"]
            record["clouds"] = [
                {"cloud_t_s": list(t_s), "cloud": [list(pair) for pair in cloud]}
                for t_s, cloud in self.clouds
            ]
        return record


_TEXT = (lambda v: isinstance(v, str), "a string")
_COUNT = (_is_count, "a whole number >= 0")
_NUMBER = (is_finite_number, "a finite number")
# Each clip entry's fields (docs/archive-format.md), with the check load_archive applies.
_CLIP_CHECKS: dict[str, tuple[Callable[[object], bool], str]] = {
    "id": _TEXT, "category": _TEXT, "source": _TEXT, "sha256": _TEXT,
    "license": (lambda v: v is None or isinstance(v, str), "a string or null"),
    "layout": _TEXT, "n_frames": _COUNT, "fs_hz": _NUMBER, "lead_in_frames": _COUNT,
    "trim_range": (_is_trim_range, "null or [n1, n2]"), "n_samples": _COUNT, "height": _NUMBER,
    "q_I": _NUMBER, "q_C": _NUMBER,
    "cloud_t_s": (_is_numbers, "a list of finite numbers"),
    "cloud": (_is_pairs, "a list of [q_I, q_C] pairs of finite numbers"),
}  # fmt: skip
CLIP_FIELDS = tuple(f.name for f in fields(ArchiveClip) if f.name != "clouds")
_CLOUD_FIELDS = ("cloud_t_s", "cloud")
_V1_NAMES = {"trim_range": "trim"}  # a version-1 entry's names for the fields renamed since
_FAILED = ("source", "error")  # the fields of each `failed` entry
# `built_from`: the segment files, as the build's command line named them, by its option
SEGMENT_OPTIONS = {"segments": "--segments", "segments_from_marks": "--segments-from-marks"}
OWN_ARCHIVE = "my-archive.json"  # the name the advice to build one's own archive gives
_BUILD_OPTIONS = {  # `archive build`'s option for each recorded WindowConfig field
    "k1": "--k1", "k2": "--k2", "sigma_s": "--sigma-s", "window_s": "--window-s",
    "hop_s": "--hop-s", "grid_hz": "--live-fs-hz", "height_s": "--height-s",
}  # fmt: skip
# The file's key for each field of FeatureParams (``params``) and WindowConfig (``live``), in the
# file's order: the file keeps the names it has always had. WindowConfig.max_gap_s changes no
# point, so the file does not record it (a loaded config has the default).
PARAMS_KEYS = {
    "k1": "k1", "k2": "k2", "sigma_s": "sigma_s", "trim": "trim", "resample_hz": "fs_hz",
}  # fmt: skip
LIVE_KEYS = {
    "window_s": "window_s", "hop_s": "hop_s", "grid_hz": "fs_hz", "sigma_s": "sigma_s",
    "k1": "k1", "k2": "k2", "height_s": "height_s",
}  # fmt: skip


def params_record(params: FeatureParams) -> dict[str, float | bool | None]:
    """The archive's ``params`` object (and ``archive eval --json``'s)."""
    return {key: getattr(params, name) for name, key in PARAMS_KEYS.items()}


def live_record(config: WindowConfig) -> dict[str, float]:
    """The archive's ``live`` object (and the viewer's ``hello`` ``config``)."""
    return {key: getattr(config, name) for name, key in LIVE_KEYS.items()}


def built_from_record(
    folder: bool, segments: Sequence[str] = (), segments_from_marks: Sequence[str] = ()
) -> dict[str, Any]:
    """The archive's ``built_from`` object: whether a folder of clips went in, and the files of
    ``--segments`` and ``--segments-from-marks`` as the command line named them."""
    return {
        "folder": folder, "segments": list(segments),
        "segments_from_marks": list(segments_from_marks),
    }  # fmt: skip


def _check_built_from(path: Path, written: object) -> None:
    """ArchiveError unless ``written`` is a ``built_from`` object."""
    keys = ["folder", *SEGMENT_OPTIONS]
    if not (
        isinstance(written, dict)
        and sorted(written) == sorted(keys)
        and isinstance(written["folder"], bool)
        and all(
            isinstance(written[k], list) and all(isinstance(f, str) for f in written[k])
            for k in SEGMENT_OPTIONS
        )
    ):
        raise ArchiveError(
            f"{path}: field 'built_from' must be an object of 'folder' (true or false), "
            f"'segments' and 'segments_from_marks' (lists of strings), got {_shown(written)}"
        )


T = TypeVar("T")


def _read_record(
    path: Path, field: str, cls: Callable[..., T], keys: Mapping[str, str], written: object
) -> T:
    """The object ``field`` of the file, checked by ``cls``; errors name the file's keys."""
    if not isinstance(written, dict):
        raise ArchiveError(f"{path}: field {field!r} must be an object")
    # no defaults here: a point is only comparable under the parameters it was computed with
    missing = [key for key in keys.values() if key not in written]
    if missing:
        raise ArchiveError(f"{path}: field {field!r} lacks {missing}")
    unknown = [key for key in written if key not in keys.values()]
    if unknown:
        raise ArchiveError(f"{path}: field {field!r} is invalid: unknown key(s) {unknown}")
    try:
        return cls(**{name: written[key] for name, key in keys.items()})
    except ValueError as exc:
        raise ArchiveError(
            f"{path}: field {field!r} is invalid: {with_keys(str(exc), keys)}"
        ) from exc


def default_archive_path() -> Path:
    """The archive shipped with the package (built from the shared reference clips)."""
    return Path(str(files("mocap_stream") / "data" / "reference_archive.json"))


def write_archive(archive: dict[str, Any], path: Path) -> None:
    """Write ``archive`` as JSON, one field of each clip per line (a cloud on one line); floats
    round-trip exactly."""

    def line(key: str, value: object, pad: str) -> str:
        return f"{pad}{json.dumps(key)}: {json.dumps(value, allow_nan=False)}"

    def entry(record: dict[str, Any]) -> str:
        return "  {\n" + ",\n".join(line(k, v, "   ") for k, v in record.items()) + "\n  }"

    parts = [
        f" {json.dumps(key)}: [\n" + ",\n".join(map(entry, value)) + "\n ]"
        if key in ("clips", "failed") and value
        else line(key, value, " ")
        for key, value in archive.items()
    ]
    path.write_text("{\n" + ",\n".join(parts) + "\n}\n", encoding="utf-8")


@dataclass(frozen=True)
class Archive:
    """A loaded archive.

    Attributes
    ----------
    path : Path
    version : int
        1 (whole-clip points only), 2 (with live reference clouds) or 3 (clouds under several
        live configurations).
    params : FeatureParams
        The feature parameters every whole-clip point was computed with.
    live : WindowConfig or None
        The live configuration of the clips' ``cloud``: the only one of a version-2 archive,
        the first of a version-3 one (or the one :meth:`select` chose); None in version 1.
    clips : tuple of ArchiveClip
    data : dict
        The whole file.
    configs : tuple of WindowConfig
        Every live configuration the archive has clouds for, in its order.
    """

    path: Path
    version: int
    params: FeatureParams
    live: WindowConfig | None
    clips: tuple[ArchiveClip, ...]
    data: dict[str, Any]
    configs: tuple[WindowConfig, ...] = ()

    def select(self, config: WindowConfig) -> Archive:
        """This archive with ``config``'s clouds as every clip's ``cloud`` (and as ``live``).

        Raises
        ------
        ArchiveError
            As :meth:`live_reference`, when the archive has no clouds under ``config``.
        """
        if config == self.live:
            return self
        if config not in self.configs:
            self.live_reference(config)  # raises, naming what the archive has
        k = self.configs.index(config)
        clips = tuple(
            replace(clip, cloud_t_s=clip.clouds[k][0], cloud=clip.clouds[k][1])
            for clip in self.clips
            if clip.clouds is not None
        )
        return replace(self, live=config, clips=clips)

    def config_for(self, **changes: float) -> WindowConfig:
        """The live configuration with ``changes`` (WindowConfig fields, such as ``window_s``)
        replaced: of the archive's configurations, the first whose fields equal the given ones
        (so ``height_s``, which no live command gives, is that configuration's own), else
        :attr:`live` (the default configuration for a version-1 archive) with them replaced, and
        with a height span of 3/4 of the window where the live one is not below the new window
        (a build refuses such a pair; 3/4 is the shipped 2 s window's 1.5 s).

        Raises
        ------
        ValueError
            For a configuration that breaks a rule of WindowConfig.
        """
        for config in self.configs:
            changed = replace(config, **changes)
            if changed == config:  # max_gap_s, which changes no point, is the changes' own
                return changed
        config = replace(self.live or WindowConfig(), **changes)
        if "height_s" not in changes and config.height_s >= config.window_s:
            config = replace(config, height_s=0.75 * config.window_s)
        return config

    def categories_without_cloud(self) -> list[str]:
        """Categories none of whose clips has a point in :attr:`live`'s clouds, sorted: live
        points are never placed in them."""
        with_points = {clip.category for clip in self.clips if clip.cloud}
        return sorted(set(self.labels.tolist()) - with_points)

    @property
    def points(self) -> np.ndarray:
        """(q_I, q_C) of every clip, shape (n_clips, 2)."""
        return np.array([[c.q_I, c.q_C] for c in self.clips], dtype=np.float64).reshape(-1, 2)

    @property
    def labels(self) -> np.ndarray:
        """Category of every clip, shape (n_clips,)."""
        return np.array([c.category for c in self.clips])

    def live_reference(self, config: WindowConfig) -> tuple[np.ndarray, np.ndarray]:
        """Every clip's cloud points, for a live engine that runs ``config``.

        Returns
        -------
        points : ndarray, (n_points, 2)
            (q_I, q_C) of every window of every clip, clip by clip in archive order.
        labels : ndarray of str, (n_points,)
            Each point's category.

        Raises
        ------
        ArchiveError
            For a version-1 archive, one whose clouds were made under another configuration, or
            one without any cloud point; the message gives the command that rebuilds it.
        """
        if self.live is None:
            raise ArchiveError(
                f"{self.path}: a version-{self.version} archive has no live reference clouds; "
                f"{self.rebuild_advice(config)}"
            )
        if config in self.configs and config != self.live:
            return self.select(config).live_reference(config)
        if self.live != config and len(self.configs) > 1:
            known = "; ".join(describe_config(c) for c in self.configs)
            raise ArchiveError(
                f"{self.path}: it has live reference clouds under {len(self.configs)} "
                f"configurations ({known}), none of them {describe_config(config)}; give "
                f"--window-s of one of them, or {self.rebuild_advice(config)}"
            )
        if self.live != config:
            ours, theirs = live_record(self.live), live_record(config)
            differ = [name for name in ours if ours[name] != theirs[name]]
            raise ArchiveError(
                f"{self.path}: its live reference clouds were made with "
                f"{', '.join(f'{n}={ours[n]!r}' for n in differ)}, but the live configuration "
                f"is {', '.join(f'{n}={theirs[n]!r}' for n in differ)}; points compare only "
                f"under one configuration, so {self.rebuild_advice(config)}"
            )
        clouds = [clip.cloud_points for clip in self.clips]
        labels = np.repeat(self.labels, [cloud.shape[0] for cloud in clouds])
        if labels.size == 0:
            raise ArchiveError(
                f"{self.path}: no clip is as long as one {config.window_s!r} s window, so there "
                "is no live reference point; choose a shorter window_s"
            )
        return np.concatenate(clouds), labels

    def rebuild_advice(self, config: WindowConfig) -> str:
        """``rebuild it: COMMAND`` for an archive of the user's, replaced with ``--force``; for
        the shipped one, which is part of the installed package and never written into, how to
        build one's own from the same clips and use it with ``--archive``."""
        if self.path.resolve() != default_archive_path().resolve():
            return f"rebuild it: {self.rebuild_command(config, self.path, force=True)}"
        return (
            "build an archive of your own (the shipped one belongs to the installed package): "
            f"{self.rebuild_command(config, Path(OWN_ARCHIVE))}, then add --archive "
            f"{OWN_ARCHIVE} to this command"
        )

    def rebuild_command(self, config: WindowConfig, out: Path, *, force: bool = False) -> str:
        """The ``mocap-stream archive build`` line that makes this archive again, into ``out``
        (``--force``: over an existing file), with clouds under ``config`` (the whole-clip
        parameters kept, except k1, k2, sigma_s, which build shares between the two); DIR and
        NOTICE.txt stand for the dataset folder and the notice file. An archive of several
        window lengths that ``config`` differs from in ``window_s`` and ``height_s`` only keeps
        them, ``config`` after them, so that the rebuild loses none."""
        defaults = WindowConfig()
        configs = [config]
        if len(self.configs) > 1 and all(
            replace(c, window_s=config.window_s, height_s=config.height_s) == config
            and c.window_s != config.window_s
            for c in self.configs
        ):
            configs = [*self.configs, config]
        options = []
        for name, option in _BUILD_OPTIONS.items():
            values = list(dict.fromkeys(getattr(c, name) for c in configs))
            if name == "window_s" or (name == "height_s" and len(values) > 1):
                values = [getattr(c, name) for c in configs]  # one per window, in order
            if values != [getattr(defaults, name)]:
                options.append(f"{option} {','.join(map(repr, values))}")
        if not self.params.trim:
            options.append("--no-trim")
        if self.params.resample_hz is not None:
            options.append(f"--resample-hz {self.params.resample_hz!r}")
        notice = " --notice NOTICE.txt" if self.data["attribution"] else ""
        inputs, said = self._build_inputs()
        if notice:
            said.append("NOTICE.txt: their attribution")
        return (
            f"mocap-stream archive build {inputs} --out {out}{' --force' if force else ''}"
            f"{notice} {' '.join(options)}".rstrip()
            + (f" ({', '.join(said)})" if said else "")
        )

    def _build_inputs(self) -> tuple[str, list[str]]:
        """The inputs of the build that made this archive, as ``archive build`` arguments, and
        what their placeholders stand for. Of an archive from before ``built_from`` was
        recorded, its entries tell: a folder's clips, segments (of files it does not name)."""
        built = self.data.get("built_from")
        clips = self.data["clips"]
        folder = built["folder"] if built else any("segment" not in c for c in clips)
        inputs = ["DIR"] if folder else []
        said = [f"DIR: the folder of the {self.data['dataset']!r} clips"] if folder else []
        if built is None and any("segment" in clip for clip in clips):
            inputs.append("SEGMENTS")
            said.append(
                "SEGMENTS: the --segments FILE.tsv and --segments-from-marks REC.mrec it was "
                "built from, which this archive does not record"
            )
        elif built is not None and (built["segments"] or built["segments_from_marks"]):
            inputs += [
                f"{option} {shlex.quote(name)}"
                for key, option in SEGMENT_OPTIONS.items()
                for name in built[key]
            ]
            said.append("the segment files' paths as given to its build")
        return " ".join(inputs), said


def without_cloud_reason(live: WindowConfig) -> str:
    """Why a category of :meth:`Archive.categories_without_cloud` has no cloud point under
    ``live``, as the live commands and the viewer's legend say it."""
    return f"every clip of it is shorter than one {live.window_s:g} s window"


def describe_config(config: WindowConfig) -> str:
    """A configuration's fields, as ``archive build`` and ``archive eval`` say them."""
    return (
        f"window_s={config.window_s:g} hop_s={config.hop_s:g} fs_hz={config.grid_hz:g} "
        f"height_s={config.height_s:g}"
    )


def _shown(value: object) -> str:
    text = repr(value)
    return text if len(text) <= 60 else f"{text[:57]}..."


def _clip(path: Path, i: int, record: object, version: int, n_configs: int = 1) -> ArchiveClip:
    """Entry ``i`` of ``clips``, checked; errors name the file, the entry and the field."""
    names = {
        field: _V1_NAMES.get(field, field) if version == 1 else field
        for field in CLIP_FIELDS
        if version == 2 or field not in _CLOUD_FIELDS
    }
    if not isinstance(record, dict):
        raise ArchiveError(f"{path}: clips[{i}] must be an object")
    missing = [name for name in names.values() if name not in record]
    if missing:
        raise ArchiveError(f"{path}: clips[{i}] lacks field(s) {missing}")
    for field, name in names.items():
        check, kind = _CLIP_CHECKS[field]
        if not check(record[name]):
            raise ArchiveError(
                f"{path}: clips[{i}].{name} must be {kind}, got {_shown(record[name])}"
            )
    values = {field: record[name] for field, name in names.items()}
    for field in ("fs_hz", "height", "q_I", "q_C"):
        values[field] = float(values[field])
    trim_range = values["trim_range"]
    values["trim_range"] = None if trim_range is None else tuple(trim_range)
    if version == 1:
        return ArchiveClip(**values, cloud_t_s=None, cloud=None)
    if version == 2:
        values["cloud_t_s"], values["cloud"] = _cloud(path, f"clips[{i}]", record)
        return ArchiveClip(**values)
    clouds = record.get("clouds")
    if not isinstance(clouds, list) or len(clouds) != n_configs:
        raise ArchiveError(
            f"{path}: clips[{i}].clouds must be a list of {n_configs} clouds, one per "
            f"configuration of 'live', got {_shown(clouds)}"
        )
    read = tuple(_cloud(path, f"clips[{i}].clouds[{k}]", c) for k, c in enumerate(clouds))
    return ArchiveClip(**values, cloud_t_s=read[0][0], cloud=read[0][1], clouds=read)


def _cloud(
    path: Path, where: str, record: object
) -> tuple[tuple[float, ...], tuple[tuple[float, float], ...]]:
    """A cloud's ``cloud_t_s`` and ``cloud``, checked."""
    if not isinstance(record, dict) or any(name not in record for name in _CLOUD_FIELDS):
        raise ArchiveError(f"{path}: {where} lacks field(s) {list(_CLOUD_FIELDS)}")
    for name in _CLOUD_FIELDS:
        check, kind = _CLIP_CHECKS[name]
        if not check(record[name]):
            raise ArchiveError(f"{path}: {where}.{name} must be {kind}, got {_shown(record[name])}")
    t_s, cloud = record["cloud_t_s"], record["cloud"]
    if len(cloud) != len(t_s):
        raise ArchiveError(
            f"{path}: {where}.cloud has {len(cloud)} points but cloud_t_s has {len(t_s)} times"
        )
    return tuple(float(t) for t in t_s), tuple((float(q_i), float(q_c)) for q_i, q_c in cloud)


def load_archive(path: str | Path | None = None) -> Archive:
    """Read and check an archive file of any readable version (by default the shipped one,
    :func:`default_archive_path`); errors name the file and the field."""
    path = default_archive_path() if path is None else Path(path)
    data = read_json(path, "archive", ArchiveError)
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise ArchiveError(f"{path}: field 'format' must be {FORMAT!r}")
    version = data.get("version")
    if version not in READABLE or isinstance(version, bool):
        raise ArchiveError(
            f"{path}: field 'version' is {version!r}; this reader reads "
            f"{' and '.join(map(str, READABLE))}"
        )
    params = _read_record(path, "params", FeatureParams, PARAMS_KEYS, data.get("params"))
    configs: tuple[WindowConfig, ...] = ()
    if version == 2:
        configs = (_read_record(path, "live", WindowConfig, LIVE_KEYS, data.get("live")),)
    elif version == 3:
        written_configs = data.get("live")
        if not isinstance(written_configs, list) or not written_configs:
            raise ArchiveError(f"{path}: field 'live' must be a non-empty list of configurations")
        configs = tuple(
            _read_record(path, f"live[{k}]", WindowConfig, LIVE_KEYS, c)
            for k, c in enumerate(written_configs)
        )
        if len(set(configs)) != len(configs):
            raise ArchiveError(f"{path}: field 'live' repeats a configuration")
    live = configs[0] if configs else None
    for field in ("dataset", "attribution"):
        if not isinstance(data.get(field), str):
            raise ArchiveError(f"{path}: field {field!r} must be a string")
    if "built_from" in data:  # archives before it was recorded lack it
        _check_built_from(path, data["built_from"])
    failed = data.get("failed")
    if not isinstance(failed, list):
        raise ArchiveError(f"{path}: field 'failed' must be a list")
    for i, entry in enumerate(failed):
        if not (isinstance(entry, dict) and all(isinstance(entry.get(k), str) for k in _FAILED)):
            raise ArchiveError(f"{path}: failed[{i}] must be an object with string {_FAILED}")
    records = data.get("clips")
    if not isinstance(records, list) or not records:
        raise ArchiveError(f"{path}: field 'clips' must be a non-empty list")
    clips = tuple(_clip(path, i, record, version, len(configs)) for i, record in enumerate(records))
    first_index: dict[str, int] = {}  # of each clip id
    for i, clip in enumerate(clips):
        if clip.id in first_index:
            raise ArchiveError(
                f"{path}: clips[{i}].id {clip.id!r} repeats clips[{first_index[clip.id]}]"
            )
        first_index[clip.id] = i
    return Archive(path, version, params, live, clips, data, configs)
