"""`mvtest init DIR`: scan a folder of DAQ files and draft a campaign manifest to edit.

The way a lab starts a campaign: the acquisition files exist (TDMS, UFF, MAT, CSV), the
manifest does not. :func:`scan_folder` reads each file through the ingest readers
(:func:`mvtest.io.readers.read_raw`) and lists its channels (name, unit, sample rate, length);
:func:`draft_campaign` writes ``campaign.toml`` and a run table ``runs.csv`` beside them:

* a run per file, its id the file's stem; ``kind``, ``speed_rpm``, ``plane``, ``repeat`` and
  ``configuration`` guessed from the file name (``1500rpm`` or a bare number token is the
  speed, ``xz``/``yz`` the plane, ``r2`` the repeat, ``noise``/``standstill`` the kind
  (``coastdown``/``runup``/``sweep``: a sweep, its two numbers ``speed_start_rpm`` and
  ``speed_end_rpm`` in the name's order, ``7000-0rpm``: 7000 → 0), the
  first other word the configuration), ``system`` from the channels (a1..a4: seismic; fx12,
  fy14, fz1 ...: kistler), ``fs_hz`` from the file;
* ``[channels.<system>]`` mapping every recognised sensor to the file's channel name, the
  quantity, axis and raw unit filled in, the calibration (``sensitivity``) left ``"TODO"``;
* ``[rig.<system>]`` with the keys the system needs, each ``"TODO"``.

Every value it could not know is the string ``"TODO"``: :func:`mvtest.io.manifest.load_manifest`
refuses a manifest that still holds one, naming it. An existing manifest or run table is never
overwritten without ``force``.
"""

from __future__ import annotations

import csv
import io
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mvtest.errors import ManifestError, MvtestError
from mvtest.io.manifest import RUN_KEYS

__all__ = ["TODO", "ChannelInfo", "FileInfo", "InitResult", "draft_campaign", "scan_folder"]

#: The placeholder of every value the draft cannot know.
TODO = "TODO"

#: File extensions the scan looks at (the readers' own, lower case).
DAQ_EXTENSIONS = (".tdms", ".uff", ".unv", ".mat", ".csv")

# sensor -> (quantity, axis) for the channel map (docs/manifest.md)
_SEISMIC = {
    "a1": ("acceleration", "y"),
    "a2": ("acceleration", "y"),
    "a3": ("acceleration", "z"),
    "a4": ("acceleration", "z"),
}
_KISTLER = {
    "fx12": ("force", "x"),
    "fx34": ("force", "x"),
    "fy14": ("force", "y"),
    "fy23": ("force", "y"),
    "fz1": ("force", "z"),
    "fz2": ("force", "z"),
    "fz3": ("force", "z"),
    "fz4": ("force", "z"),
}
_RIG_KEYS = {
    "seismic": ("Ms_kg", "Isxx_kg_m2", "d1_m", "d2_m"),
    "kistler": ("a_m", "b_m", "az0_m"),
}
# raw unit -> the usual calibration-sheet unit of that sensor
_SENSITIVITY_UNIT = {("acceleration", "V"): "mV/g", ("acceleration", "mV"): "mV/g"}
_SENSITIVITY_UNIT |= {("force", "pC"): "pC/N", ("force", "V"): "mV/N", ("force", "mV"): "mV/N"}
_ACCEL = re.compile(r"(?:a|acc|accel|accelerometer)[_ -]?([1-4])")
_TACHO = re.compile(r"tach|keyphas|once.?per.?rev|1prev|pulse")
_RPM = re.compile(r"(\d+(?:\.\d+)?)[_ -]?rpm", re.IGNORECASE)
_REPEAT = re.compile(r"(?:r|rep|repeat|run)(\d+)", re.IGNORECASE)
_NUMBER = re.compile(r"\d+(?:\.\d+)?")
_KIND_WORDS = {"noise": "noise", "background": "noise", "standstill": "standstill"}
_KIND_WORDS |= {"stand": "standstill", "tap": "standstill", "hammer": "standstill"}
#: words naming a sweep run (speed varying within the record)
_SWEEP_WORDS = {"sweep", "coastdown", "coast", "rundown", "runup", "rampup", "ramp", "spinup"}
_KIND_WORDS |= {w: "sweep" for w in _SWEEP_WORDS}
_SYSTEM_WORDS = {"kistler", "seismic", "dyn", "dynamometer"}


@dataclass(frozen=True)
class ChannelInfo:
    """One channel of a DAQ file: its name in the file, unit and sample count."""

    name: str
    unit: str
    n_samples: int


@dataclass(frozen=True)
class FileInfo:
    """What the scan found in one file (``error``: why it could not be read)."""

    path: str  # relative to the scanned folder, POSIX
    format: str = ""
    fs_hz: float | None = None
    duration_s: float | None = None
    channels: tuple[ChannelInfo, ...] = ()
    error: str = ""

    def to_dict(self) -> dict[str, Any]:
        """The ``--json`` form."""
        return {
            "path": self.path,
            "format": self.format,
            "fs_hz": self.fs_hz,
            "duration_s": self.duration_s,
            "channels": [
                {"name": c.name, "unit": c.unit, "n_samples": c.n_samples} for c in self.channels
            ],
            "error": self.error,
        }


@dataclass
class InitResult:
    """What :func:`draft_campaign` found and wrote."""

    folder: Path
    manifest: Path
    run_table: Path
    files: list[FileInfo] = field(default_factory=list)
    runs: list[dict[str, Any]] = field(default_factory=list)
    channels: dict[str, dict[str, dict[str, Any]]] = field(default_factory=dict)
    todo: list[str] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        """The ``mvtest init --json`` object."""
        return {
            "folder": str(self.folder),
            "manifest": str(self.manifest),
            "run_table": str(self.run_table),
            "files": [f.to_dict() for f in self.files],
            "runs": self.runs,
            "channels": self.channels,
            "todo": self.todo,
        }


def _file_info(folder: Path, path: Path) -> FileInfo:
    import numpy as np

    from mvtest.io.readers import read_raw

    rel = path.relative_to(folder).as_posix()
    try:
        raw = read_raw(path)
    except MvtestError as exc:
        return FileInfo(rel, error=str(exc))
    aliases = {v: k for k, v in dict(raw.metadata.get("aliases", {})).items()}
    channels = []
    n = 0
    for name, samples in raw.channels.items():
        shown = name
        alias = aliases.get(name)
        if alias is not None and "/" in name and alias == name.rsplit("/", 1)[1]:
            shown = alias  # TDMS "group/channel": the channel's own name reads it too
        n = int(np.asarray(samples).size)
        channels.append(ChannelInfo(shown, str(raw.units.get(name, "")), n))
    fs = raw.fs_hz
    if fs is None and raw.time_s is not None and np.asarray(raw.time_s).size > 1:
        dt = float(np.median(np.diff(np.asarray(raw.time_s, dtype=float))))
        fs = 1.0 / dt if dt > 0 else None
    if fs is not None:
        fs = float(round(fs, 6))
    duration = n / fs if fs else None
    return FileInfo(rel, str(raw.metadata.get("format", "")), fs, duration, tuple(channels))


def scan_folder(folder: str | Path) -> list[FileInfo]:
    """Every DAQ file under ``folder`` (recursively, sorted), read with the ingest readers.

    A file no reader accepts is listed with its ``error``; files of other types (a manifest,
    a PDF) are not listed.

    Raises
    ------
    ManifestError
        ``folder`` is not a directory.
    """
    root = Path(folder)
    if not root.is_dir():
        raise ManifestError(f"{root}: not a directory (mvtest init scans a folder of DAQ files)")
    paths = sorted(
        p
        for p in root.rglob("*")
        if p.is_file() and p.suffix.lower() in DAQ_EXTENSIONS and p.name != "runs.csv"
    )
    return [_file_info(root, p) for p in paths]


def _sensor(name: str) -> tuple[str, str] | None:
    """``(system, sensor)`` a channel name denotes, or None."""
    word = name.rsplit("/", 1)[-1].lower()
    flat = re.sub(r"[^a-z0-9]", "", word)
    if flat in _KISTLER:
        return "kistler", flat
    m = _ACCEL.fullmatch(word) or _ACCEL.fullmatch(flat)
    if m:
        return "seismic", f"a{m.group(1)}"
    if _TACHO.search(word):
        return "seismic", "tacho"
    return None


def _guess_run(info: FileInfo) -> dict[str, Any]:
    """The run-table row of one file, from its name and channels."""
    stem = Path(info.path).stem
    words = [w for w in re.split(r"[-_ .]+", stem) if w]
    lower = [w.lower() for w in words]
    sensors = [s for c in info.channels if (s := _sensor(c.name)) is not None]
    systems = {s for s, _ in sensors if _ != "tacho"}
    system = systems.pop() if len(systems) == 1 else TODO
    kind = next((_KIND_WORDS[w] for w in lower if w in _KIND_WORDS), "")
    m = _RPM.search(stem)
    speed: Any = TODO
    used: set[str] = set()
    if m:
        speed = float(m.group(1))
        used.update(w for w in lower if m.group(1) in w and "rpm" in w)
    else:
        numbers = [w for w in lower if _NUMBER.fullmatch(w)]
        if len(numbers) == 1:
            speed = float(numbers[0])
            used.add(numbers[0])
    sweep_speeds: list[Any] = ["", ""]
    if kind == "sweep":
        # a sweep's two speeds, in the order of the name ("coastdown-7000-0rpm": 7000 -> 0)
        tokens = [t for w in lower for t in re.findall(r"\d+(?:\.\d+)?", w) if "r" + t != w]
        sweep_speeds = [float(t) for t in tokens] if len(tokens) == 2 else [TODO, TODO]
        speed = ""
        used.update(w for w in lower if re.search(r"\d", w))
    if kind in ("noise", "standstill") and speed == TODO:
        speed = 0.0
    if not kind:
        # a wheel at 0 rpm is a background (noise) record; any other speed a spin run
        kind = TODO if speed == TODO else "noise" if speed == 0 else "spin"
    plane = next((w for w in lower if w in ("xz", "yz")), "" if system == "kistler" else TODO)
    repeat = 1
    for w in lower:
        rm = _REPEAT.fullmatch(w)
        if rm:
            repeat = int(rm.group(1))
            used.add(w)
    skip = set(_KIND_WORDS) | {"xz", "yz", "rpm", "spin"} | used
    rest = [w for w in lower if w not in skip and not _NUMBER.fullmatch(w)]
    configuration = next((w for w in rest if w not in _SYSTEM_WORDS), "default")
    return {
        "id": stem,
        "file": info.path,
        "kind": kind,
        "system": system,
        "speed_rpm": speed,
        "plane": plane,
        "configuration": configuration,
        "added_mass_kg": 0.0,
        "added_mass_radius_m": 0.0,
        "repeat": repeat,
        "fs_hz": info.fs_hz if info.fs_hz is not None else TODO,
        "speed_start_rpm": sweep_speeds[0],
        "speed_end_rpm": sweep_speeds[1],
    }


def _channel_map(files: list[FileInfo]) -> dict[str, dict[str, dict[str, Any]]]:
    """Per system, sensor -> channel entry: the most common file name of it, unit, TODOs."""
    seen: dict[tuple[str, str], dict[tuple[str, str], int]] = {}
    for f in files:
        for c in f.channels:
            s = _sensor(c.name)
            if s is not None:
                counts = seen.setdefault(s, {})
                counts[(c.name, c.unit)] = counts.get((c.name, c.unit), 0) + 1
    out: dict[str, dict[str, dict[str, Any]]] = {}
    for system, sensors in (("seismic", [*_SEISMIC, "tacho"]), ("kistler", list(_KISTLER))):
        for sensor in sensors:
            counts = seen.get((system, sensor))
            if not counts:
                continue
            (name, unit), _ = max(counts.items(), key=lambda kv: (kv[1], kv[0]))
            raw_unit = unit or TODO
            if sensor == "tacho":
                entry = {"source": name, "quantity": "tacho", "sensitivity": 1.0}
                entry |= {"sensitivity_unit": "V/V", "raw_unit": raw_unit, "optional": True}
            else:
                quantity, axis = (_SEISMIC | _KISTLER)[sensor]
                entry = {"source": name, "quantity": quantity, "axis": axis}
                entry |= {
                    "sensitivity": TODO,
                    "sensitivity_unit": _SENSITIVITY_UNIT.get((quantity, unit), TODO),
                    "raw_unit": raw_unit,
                }
            out.setdefault(system, {})[sensor] = entry
    return out


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int | float):
        return repr(float(v)) if isinstance(v, float) else str(v)
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + " }"
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    text = str(v).replace("\\", "\\\\").replace('"', '\\"')
    return f'"{text}"'


def render_manifest(doc: dict[str, Any], header: str = "") -> str:
    """A campaign manifest's TOML text (the layout :func:`draft_campaign` writes).

    ``doc`` holds ``campaign`` (table), ``rig`` and ``channels`` (system -> table; a
    channel's entry an inline table) and ``run_tables`` (list of tables).
    """
    lines = [f"# {ln}".rstrip() for ln in header.splitlines()]
    lines += ["", "[campaign]"]
    lines += [f"{k} = {_toml_value(v)}" for k, v in doc["campaign"].items()]
    for system, table in doc.get("rig", {}).items():
        lines += ["", f"[rig.{system}]"]
        lines += [f"{k} = {_toml_value(v)}" for k, v in table.items()]
    for system, table in doc.get("channels", {}).items():
        lines += ["", f"[channels.{system}]"]
        lines += [f"{k} = {_toml_value(v)}" for k, v in table.items()]
    for rt in doc.get("run_tables", []):
        lines += ["", "[[run_tables]]"]
        lines += [f"{k} = {_toml_value(v)}" for k, v in rt.items()]
    return "\n".join(lines).lstrip("\n") + "\n"


#: the run-table columns: the manifest's own run keys, in its order
RUN_COLUMNS = RUN_KEYS


def _runs_csv(runs: list[dict[str, Any]]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(RUN_COLUMNS)
    for r in runs:
        w.writerow([f"{r[c]:g}" if isinstance(r[c], float) else r[c] for c in RUN_COLUMNS])
    return buf.getvalue()


_HEADER = """Campaign manifest drafted by `mvtest init` (schema: docs/manifest.md).
Edit before `mvtest ingest`: every "TODO" is a value mvtest could not know (the rig's masses
and distances, each sensor's calibration); runs.csv holds one run per file with kind,
speed_rpm, plane, repeat and configuration guessed from the file name: check them."""


def draft_campaign(
    folder: str | Path,
    *,
    name: str | None = None,
    force: bool = False,
    files: list[FileInfo] | None = None,
) -> InitResult:
    """Scan ``folder`` and write ``campaign.toml`` and ``runs.csv`` in it.

    Parameters
    ----------
    folder : path-like
        The campaign folder: the DAQ files anywhere below it.
    name : str, optional
        ``[campaign] name`` (default: the folder's name).
    force : bool
        Overwrite an existing ``campaign.toml`` / ``runs.csv``.
    files : list of FileInfo, optional
        A scan already made (:func:`scan_folder`).

    Returns
    -------
    InitResult
        The files found, the runs and channel map drafted, the TODOs left, the paths written.

    Raises
    ------
    ManifestError
        ``folder`` is not a directory, holds no readable DAQ file, or already has a
        manifest or run table (without ``force``).
    """
    root = Path(folder)
    manifest, table = root / "campaign.toml", root / "runs.csv"
    for path in (manifest, table):
        if path.exists() and not force:
            raise ManifestError(
                f"{path} exists: mvtest init never overwrites a manifest or run table "
                "(pass --force to draft it again)"
            )
    found = scan_folder(root) if files is None else files
    readable = [f for f in found if not f.error]
    if not readable:
        raise ManifestError(
            f"{root}: no readable DAQ file ({', '.join(DAQ_EXTENSIONS)}) found"
            + (f"; {len(found)} unreadable, e.g. {found[0].error}" if found else "")
        )
    runs = [_guess_run(f) for f in readable]
    channels = _channel_map(readable)
    systems = sorted({r["system"] for r in runs if r["system"] != TODO} | set(channels))
    rig: dict[str, dict[str, Any]] = {}
    for system in systems:
        keys = list(_RIG_KEYS[system])
        if system == "seismic" and {"a3", "a4"} & set(channels.get("seismic", {})):
            keys.append("d3_m")
        rig[system] = ({"type": "9253B12"} if system == "kistler" else {}) | {k: TODO for k in keys}
    doc = {
        "campaign": {
            "name": name or root.resolve().name,
            "description": f"drafted by mvtest init from {len(readable)} files",
        },
        "rig": rig,
        "channels": channels,
        "run_tables": [{"file": "runs.csv"}],
    }
    todo = [f"[rig.{s}] {k}" for s, t in rig.items() for k, v in t.items() if v == TODO]
    todo += [
        f"[channels.{s}] {sensor}.{k}"
        for s, t in channels.items()
        for sensor, e in t.items()
        for k, v in e.items()
        if v == TODO
    ]
    todo += [f"runs.csv {r['id']}: {c}" for r in runs for c in RUN_COLUMNS if r[c] == TODO]
    manifest.write_text(render_manifest(doc, _HEADER), encoding="utf-8")
    table.write_text(_runs_csv(runs), encoding="utf-8")
    return InitResult(root, manifest, table, found, runs, channels, todo)
