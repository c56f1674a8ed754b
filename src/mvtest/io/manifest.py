"""The campaign manifest: one TOML file describing the rig, the channel maps and the runs.

The contract is docs/manifest.md. :func:`load_manifest` reads and checks everything that can be
checked without opening the raw files — keys, kinds, systems, planes, units, duplicate run ids,
that every file exists and every pattern matches — so that a bad manifest fails the whole
command before anything is written. Every error is a one-line :class:`ManifestError` naming the
manifest, and the run id, table row or key at fault.
"""

from __future__ import annotations

import csv
import hashlib
import io
import os
import re
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, fields
from pathlib import Path
from types import MappingProxyType
from typing import Any

from mvtest.errors import ManifestError, did_you_mean, token
from mvtest.io.calibrate import channel_factor
from mvtest.io.requirements import Requirements, parse_requirements
from mvtest.io.run import PLANES, RUN_KINDS, SYSTEMS, RunMeta
from mvtest.io.systems import (
    REQUIRED_CHANNELS,
    SEISMIC_BODY_KEYS,
    SEISMIC_CHECK_CHANNELS,
    SEISMIC_CHECK_RIG_KEYS,
    SEISMIC_INFO_KEYS,
    SEISMIC_RIG_KEYS,
)

#: Sensor names each system knows (docs/manifest.md).
SENSORS: dict[str, tuple[str, ...]] = {
    "seismic": ("a1", "a2", "a3", "a4", "tacho"),
    "kistler": ("fx12", "fx34", "fy14", "fy23", "fz1", "fz2", "fz3", "fz4", "tacho"),
}

DEFAULT_SPIN_TOLERANCE = 0.05

#: A run id: ASCII letters, digits and ``-_.+=@``, starting with a letter or digit, at most
#: 100 characters. Ids name the store's run files (``runs/<id>.h5``) and appear in every table
#: and message, so they are kept to characters that are the same on every filesystem, shell
#: and terminal (docs/manifest.md).
RUN_ID_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.+=@-]{0,99}")

#: Plausible ranges ``(low, high, unit)`` of the manifest's numbers, inclusive (docs/manifest.md).
#: Far wider than any reaction-wheel rig; what they catch is a slip of exponent or unit
#: (``Ms_kg = 1e308``, a sensitivity of 1e-310 that would store infinite samples). A key's sign
#: is checked separately (``positive`` ...); for a sensitivity the range bounds its magnitude.
PLAUSIBLE: dict[str, tuple[float, float, str]] = {
    "Ms_kg": (1e-3, 1e4, "kg"),
    "body_mass_kg": (1e-3, 1e4, "kg"),
    "Isxx_kg_m2": (1e-7, 1e4, "kg m^2"),
    "Isyy_kg_m2": (1e-7, 1e4, "kg m^2"),
    "Iszz_kg_m2": (1e-7, 1e4, "kg m^2"),
    "body_Ixx_kg_m2": (1e-7, 1e4, "kg m^2"),
    "body_Iyy_kg_m2": (1e-7, 1e4, "kg m^2"),
    "d1_m": (1e-4, 10.0, "m"),
    "d2_m": (1e-4, 10.0, "m"),
    "d3_m": (1e-4, 10.0, "m"),
    "body_cm_below_system_cm_m": (-10.0, 10.0, "m"),
    "a_m": (1e-4, 10.0, "m"),
    "b_m": (1e-4, 10.0, "m"),
    "az0_m": (-10.0, 10.0, "m"),
    "sensitivity": (1e-6, 1e6, ""),  # |sensitivity|, in its sensitivity_unit (_channel)
    "amplifier_N_per_V": (1e-6, 1e6, "N/V"),
    "speed_rpm": (0.0, 1e5, "rpm"),
    "speed_start_rpm": (0.0, 1e5, "rpm"),
    "speed_end_rpm": (0.0, 1e5, "rpm"),
    "added_mass_kg": (0.0, 1e3, "kg"),
    "added_mass_radius_m": (0.0, 10.0, "m"),
    "repeat": (1.0, 1e6, ""),
    "fs_hz": (1e-3, 1e8, "Hz"),
    "min_resolution_hz": (1e-6, 1e6, "Hz"),
    "spin_tolerance": (1e-6, 1.0, "(fraction of the nominal speed)"),
}

#: Largest manifest and run table read (bytes): a real one is a few hundred KiB at most.
MAX_MANIFEST_BYTES = 16 << 20
#: Deepest nesting of tables and arrays accepted: the contract needs 4 ([channels.x] a1 = {}).
MAX_DEPTH = 16

# ---- the dataclasses ------------------------------------------------------------------------


@dataclass(frozen=True)
class ChannelSpec:
    """One sensor of a system's channel map.

    Parameters
    ----------
    name : str
        Sensor name (``a1`` … ``a4``, ``fx12`` …, ``tacho``).
    source : str
        Channel name in the raw file (CSV column, TDMS ``group/channel`` or channel, UFF id1,
        .mat variable).
    quantity : str
        ``acceleration``, ``force`` or ``tacho``.
    axis : str
        ``x``, ``y``, ``z`` or ``""``.
    sensitivity : float
        In ``sensitivity_unit`` (1.0 when ``amplifier_N_per_V`` is used).
    sensitivity_unit : str
        One of :data:`mvtest.io.calibrate.SENSITIVITY_UNITS` or ``SI``.
    raw_unit : str
        Unit of the samples in the file, one of :data:`mvtest.io.calibrate.RAW_UNITS`.
    sign : int
        +1, or −1 for a sensor mounted reversed.
    amplifier_N_per_V : float or None
        Charge-amplifier range, N per V of output; force = volts × range.
    optional : bool
        If true the channel may be absent from a file.
    """

    name: str
    source: str
    quantity: str
    axis: str
    sensitivity: float
    sensitivity_unit: str
    raw_unit: str
    sign: int = 1
    amplifier_N_per_V: float | None = None
    optional: bool = False


@dataclass(frozen=True)
class SeismicRig:
    """Seismic mass with its accelerometers (lengths m, masses kg, inertias kg·m²).

    ``Ms_kg, Isxx_kg_m2, d1_m, d2_m`` are what Eq. 28 needs; ``d3_m`` only the Eq. 27
    cross-check (required when the channel map has a3 or a4); the ``body_*`` keys (all three
    or none) the seismic-body variant; ``Isyy_kg_m2``, ``Iszz_kg_m2`` and ``body_Iyy_kg_m2``
    are kept for the record (mvtest.io.systems).
    """

    Ms_kg: float
    Isxx_kg_m2: float
    d1_m: float
    d2_m: float
    d3_m: float | None = None
    Isyy_kg_m2: float | None = None
    Iszz_kg_m2: float | None = None
    body_mass_kg: float | None = None
    body_Ixx_kg_m2: float | None = None
    body_Iyy_kg_m2: float | None = None
    body_cm_below_system_cm_m: float | None = None


@dataclass(frozen=True)
class KistlerRig:
    """Kistler dynamometer, Kistler's frame (z down): sensors at x = ±a, y = ±b (m).

    ``az0_m`` is the top-surface offset as Kistler prints it: the top (mounting) surface lies at
    z = az0 < 0 above the sensor (force) plane; 0 puts the reference in the sensor plane.
    """

    type: str
    a_m: float
    b_m: float
    az0_m: float


@dataclass(frozen=True)
class RunSpec:
    """One run as the manifest declares it.

    Parameters
    ----------
    meta : RunMeta
        The run's metadata.
    path : Path
        Absolute path of the raw file.
    fs_hz : float or None
        Expected sample rate, Hz (checked against the file; needed for CSV without time).
    """

    meta: RunMeta
    path: Path
    fs_hz: float | None = None


@dataclass(frozen=True)
class Campaign:
    """A loaded, checked manifest.

    Parameters
    ----------
    path : Path
        The manifest file (absolute).
    sha256 : str
        Hex SHA-256 of the manifest's bytes.
    name, description : str
        From ``[campaign]``.
    seismic, kistler : SeismicRig or KistlerRig or None
        The rig sections present.
    channels : Mapping[str, Mapping[str, ChannelSpec]]
        System → sensor name → spec, in the manifest's order.
    runs : tuple of RunSpec
        All runs of the three forms (blocks, then tables, then patterns), ids unique.
    min_resolution_hz : float or None
        Runs shorter than ``1 / min_resolution_hz`` s are errors.
    spin_tolerance : float
        Fraction of the nominal speed beyond which a spin peak is warned about.
    requirements : Requirements or None
        The ``[requirements]`` block (docs/requirements.md), checked; None when absent.
    """

    path: Path
    sha256: str
    name: str
    description: str
    seismic: SeismicRig | None
    kistler: KistlerRig | None
    channels: Mapping[str, Mapping[str, ChannelSpec]]
    runs: tuple[RunSpec, ...]
    min_resolution_hz: float | None = None
    spin_tolerance: float = DEFAULT_SPIN_TOLERANCE
    requirements: Requirements | None = None

    def rig_dict(self) -> dict[str, dict[str, float | str]]:
        """The rig sections as plain dicts, keys as in the TOML (absent optional keys left out).

        Returns
        -------
        dict
            ``{"seismic": {...}, "kistler": {...}}`` with only the systems present.
        """
        out: dict[str, dict[str, float | str]] = {}
        for system, rig in (("seismic", self.seismic), ("kistler", self.kistler)):
            if rig is not None:
                out[system] = {
                    f.name: getattr(rig, f.name)
                    for f in fields(rig)
                    if getattr(rig, f.name) is not None
                }
        return out

    def run(self, run_id: str) -> RunSpec:
        """The run of that id.

        Raises
        ------
        ManifestError
            If there is no such run (the message suggests the closest id).
        """
        for spec in self.runs:
            if spec.meta.run_id == run_id:
                return spec
        ids = [s.meta.run_id for s in self.runs]
        raise ManifestError(f"{self.path}: no run {token(run_id)}{_suggest(run_id, ids)}")


# ---- helpers --------------------------------------------------------------------------------


def _suggest(word: str, choices: Any) -> str:
    return did_you_mean(word, choices)  # the shared "did you mean" (mvtest.errors)


class _Ctx:
    """Error context (the manifest's name as the user gave it) and where reads may go.

    ``root`` is the campaign folder (the manifest's, symlinks resolved); ``roots`` it and the
    ``[campaign] data_roots``; with ``allow_outside`` any path is accepted.
    """

    def __init__(self, path: Path, root: Path, *, allow_outside: bool = False) -> None:
        self.name = str(path)
        self.root = root
        self.roots: list[Path] = [root]
        self.allow_outside = allow_outside
        self.dirs: dict[str, Path] = {}  # folder as named -> resolved, see _resolve

    def fail(self, where: str, what: str) -> ManifestError:
        return ManifestError(f"{self.name}: {where}: {what}" if where else f"{self.name}: {what}")

    def _resolve(self, rel: str) -> Path:
        """``(self.root / rel).resolve()``, each folder resolved once per manifest.

        ``resolve`` checks every component for a symlink (an lstat each): for 10,000 runs in
        one folder that was most of loading the manifest. A folder's real path is the same for
        all its files, so only the file itself is checked (one lstat): the same path.
        """
        head, name = os.path.split(rel)
        if name in ("", ".", ".."):
            return (self.root / rel).resolve()
        folder = self.dirs.get(head)
        if folder is None:
            folder = self.dirs[head] = (self.root / head).resolve()
        path = folder / name
        return path.resolve() if path.is_symlink() else path

    def file(self, where: str, rel: str, what: str = "file") -> Path:
        """The resolved path of a file the manifest names, checked to exist and to be inside.

        Raises
        ------
        ManifestError
            A name with control characters, a path that cannot be resolved, one that lies
            outside the campaign folder and the data roots (after resolving symlinks), or a
            file that does not exist.
        """
        shown = _shown(rel)
        if not rel or not rel.isprintable():
            raise _bad_name(self, where, what, shown)
        try:
            path = self._resolve(rel)  # an absolute rel replaces the root
        except (OSError, RuntimeError, ValueError):
            raise self.fail(where, f"{what} {shown} cannot be resolved (a symlink loop?)") from None
        if not self.allow_outside and not any(path.is_relative_to(r) for r in self.roots):
            inside = "the campaign folder" + (" and its data_roots" if len(self.roots) > 1 else "")
            raise self.fail(
                where,
                f"{what} {shown} is outside {inside} {self.root} (it resolves to "
                f"{_shown(str(path))}); list its folder in [campaign] data_roots or "
                "pass --allow-outside",
            )
        try:
            ok = path.is_file()
        except OSError:
            ok = False
        if not ok:
            raise self.fail(where, f"{what} {shown} does not exist")
        return path


def _bad_name(ctx: _Ctx, where: str, what: str, shown: str) -> ManifestError:
    """The error for an empty file name or one with control characters (NUL, newline ...)."""
    if shown in ("", "''"):
        return ctx.fail(where, f"{what} name is empty")
    return ctx.fail(where, f"{what} name {shown} has a control character")


def _shown(text: str) -> str:
    """A path for a message: as it is when short and printable, else an escaped token."""
    return text if text.isprintable() and 0 < len(text) <= 160 else token(text, 60)


def _depth(doc: Any) -> int:
    """How deeply tables and arrays nest in a parsed TOML document (iterative: no recursion)."""
    deepest = 0
    stack: list[tuple[Any, int]] = [(doc, 1)]
    while stack:
        node, d = stack.pop()
        deepest = max(deepest, d)
        if d > MAX_DEPTH:
            break
        children = node.values() if isinstance(node, dict) else node
        stack.extend((c, d + 1) for c in children if isinstance(c, dict | list))
    return deepest


def _check_keys(
    ctx: _Ctx,
    where: str,
    table: Mapping[str, Any],
    allowed: tuple[str, ...] | set[str],
    required: tuple[str, ...] = (),
) -> None:
    for key in table:
        if key not in allowed:
            raise ctx.fail(where, f"unknown key {token(key)}{_suggest(key, allowed)}")
    for key in required:
        if key not in table:
            raise ctx.fail(where, f"missing key {key!r}")


def _number(
    ctx: _Ctx,
    where: str,
    key: str,
    value: Any,
    *,
    positive: bool = False,
    nonnegative: bool = False,
) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        if isinstance(value, str):
            try:
                value = float(value)
            except ValueError:
                raise ctx.fail(where, f"{key} must be a number, got {token(value)}") from None
        else:
            raise ctx.fail(where, f"{key} must be a number, got {token(value)}")
    try:
        value = float(value)
    except OverflowError:  # a TOML integer of hundreds of digits
        raise ctx.fail(where, f"{key} must be a finite number, got {token(value)}") from None
    if value != value or value in (float("inf"), float("-inf")):
        raise ctx.fail(where, f"{key} must be finite, got {value}")
    if positive and not value > 0:
        raise ctx.fail(where, f"{key} must be > 0, got {value:g}")
    if nonnegative and value < 0:
        raise ctx.fail(where, f"{key} must be >= 0, got {value:g}")
    if key in PLAUSIBLE and key != "sensitivity":
        low, high, unit = PLAUSIBLE[key]
        if not low <= value <= high:
            unit = f" {unit}" if unit else ""
            raise ctx.fail(
                where,
                f"{key} = {value:g} is not plausible (expected {low:g} to {high:g}{unit}): "
                "a slip of exponent or unit?",
            )
    return value


def _text(ctx: _Ctx, where: str, key: str, value: Any) -> str:
    """A run's text field (a TOML string or number, a CSV cell), stripped and checked.

    No control characters: a NUL or a newline would split the messages and tables it appears
    in.
    """
    if isinstance(value, bool) or not isinstance(value, str | int | float):
        raise ctx.fail(where, f"{key} must be a string, got {token(value)}")
    text = str(value).strip()
    if not text.isprintable():
        raise ctx.fail(where, f"{key} {token(text)} has a control character")
    return text


def _string(ctx: _Ctx, where: str, key: str, value: Any) -> str:
    if not isinstance(value, str):
        raise ctx.fail(where, f"{key} must be a string, got {token(value)}")
    return value


# ---- sections -------------------------------------------------------------------------------

_SEISMIC_REQUIRED = SEISMIC_RIG_KEYS
_SEISMIC_OPTIONAL = SEISMIC_CHECK_RIG_KEYS + SEISMIC_INFO_KEYS + SEISMIC_BODY_KEYS
_KISTLER_KEYS = ("type", "a_m", "b_m", "az0_m")


def _seismic(ctx: _Ctx, table: Any) -> SeismicRig:
    where = "[rig.seismic]"
    if not isinstance(table, dict):
        raise ctx.fail(where, "must be a table")
    _check_keys(ctx, where, table, _SEISMIC_REQUIRED + _SEISMIC_OPTIONAL, _SEISMIC_REQUIRED)
    vals: dict[str, float] = {}
    for key, value in table.items():
        # Inertias, masses and the accelerometer spacing are all > 0; the body's c.m. offset
        # may be of either sign (it is a signed distance).
        vals[key] = _number(ctx, where, key, value, positive=key != "body_cm_below_system_cm_m")
    body = [k for k in SEISMIC_BODY_KEYS if k in vals]
    if body and len(body) < len(SEISMIC_BODY_KEYS):
        lack = [k for k in SEISMIC_BODY_KEYS if k not in vals]
        raise ctx.fail(
            where,
            f"the seismic body needs {', '.join(SEISMIC_BODY_KEYS)} together: "
            f"{', '.join(body)} given, {', '.join(lack)} missing",
        )
    return SeismicRig(**vals)


def _kistler(ctx: _Ctx, table: Any) -> KistlerRig:
    where = "[rig.kistler]"
    if not isinstance(table, dict):
        raise ctx.fail(where, "must be a table")
    _check_keys(ctx, where, table, _KISTLER_KEYS, _KISTLER_KEYS)
    return KistlerRig(
        type=_string(ctx, where, "type", table["type"]),
        a_m=_number(ctx, where, "a_m", table["a_m"], positive=True),
        b_m=_number(ctx, where, "b_m", table["b_m"], positive=True),
        az0_m=_az0(ctx, where, table["az0_m"]),
    )


def _az0(ctx: _Ctx, where: str, value: Any) -> float:
    az0 = _number(ctx, where, "az0_m", value)
    if az0 > 0:
        # Kistler's z points down into the table: the top surface, above the force plane, has a
        # negative z. A positive value is the common slip (a distance "below the top").
        raise ctx.fail(
            where,
            f"az0_m = {az0:g} puts the top surface below the force plane; Kistler datasheets "
            f"print az0 negative (z down): did you mean az0_m = {-az0:g}?",
        )
    return az0


_CHANNEL_KEYS = (
    "source",
    "quantity",
    "axis",
    "sensitivity",
    "sensitivity_unit",
    "raw_unit",
    "sign",
    "amplifier_N_per_V",
    "optional",
)


def _channel(ctx: _Ctx, system: str, name: str, table: Any) -> ChannelSpec:
    where = f"channel {system}.{name}"
    if not isinstance(table, dict):
        raise ctx.fail(where, "must be an inline table { source = ..., ... }")
    _check_keys(ctx, where, table, _CHANNEL_KEYS, ("quantity", "raw_unit"))
    amp = table.get("amplifier_N_per_V")
    if amp is not None:
        if "sensitivity" in table or "sensitivity_unit" in table:
            raise ctx.fail(
                where, "give either amplifier_N_per_V or sensitivity/sensitivity_unit, not both"
            )
        amp = _number(ctx, where, "amplifier_N_per_V", amp, positive=True)
        sensitivity, sens_unit = 1.0, "SI"
    else:
        sens_unit = _string(ctx, where, "sensitivity_unit", table.get("sensitivity_unit", "SI"))
        if "sensitivity" not in table and sens_unit != "SI":
            raise ctx.fail(where, "missing key 'sensitivity'")
        sensitivity = _number(ctx, where, "sensitivity", table.get("sensitivity", 1.0))
        if sensitivity == 0:
            raise ctx.fail(where, "sensitivity must not be 0")
        low, high, _ = PLAUSIBLE["sensitivity"]
        if not low <= abs(sensitivity) <= high:
            unit = _shown(sens_unit)
            raise ctx.fail(
                where,
                f"sensitivity = {sensitivity:g} {unit} is not plausible (its magnitude should "
                f"be {low:g} to {high:g} {unit}): a slip of exponent or unit?",
            )
    sign = table.get("sign", 1)
    if sign not in (1, -1) or isinstance(sign, bool):
        raise ctx.fail(where, f"sign must be 1 or -1, got {token(sign)}")
    optional = table.get("optional", False)
    if not isinstance(optional, bool):
        raise ctx.fail(where, f"optional must be true or false, got {token(optional)}")
    axis = _string(ctx, where, "axis", table.get("axis", ""))
    if axis not in ("", "x", "y", "z"):
        raise ctx.fail(where, f"axis must be x, y or z, got {token(axis)}")
    spec = ChannelSpec(
        name=name,
        source=_string(ctx, where, "source", table.get("source", name)),
        quantity=_string(ctx, where, "quantity", table["quantity"]),
        axis=axis,
        sensitivity=sensitivity,
        sensitivity_unit=sens_unit,
        raw_unit=_string(ctx, where, "raw_unit", table["raw_unit"]),
        sign=int(sign),
        amplifier_N_per_V=amp,
        optional=optional,
    )
    # Unit algebra checked now, so that a bad unit fails the manifest, not each run.
    channel_factor(spec, where=f"{ctx.name}: {where}")
    return spec


def _channels(ctx: _Ctx, table: Any) -> dict[str, Mapping[str, ChannelSpec]]:
    if not isinstance(table, dict):
        raise ctx.fail("[channels]", "must be a table of systems")
    out: dict[str, Mapping[str, ChannelSpec]] = {}
    for system, chans in table.items():
        if system not in SYSTEMS:
            raise ctx.fail(
                "[channels]",
                f"unknown system {token(system)}{_suggest(system, SYSTEMS)} "
                f"(known: {', '.join(SYSTEMS)})",
            )
        if not isinstance(chans, dict) or not chans:
            raise ctx.fail(f"[channels.{system}]", "must be a non-empty table of sensors")
        specs: dict[str, ChannelSpec] = {}
        for name, entry in chans.items():
            if name not in SENSORS[system]:
                raise ctx.fail(
                    f"[channels.{system}]",
                    f"unknown sensor {token(name)}{_suggest(name, SENSORS[system])} "
                    f"(known: {', '.join(SENSORS[system])})",
                )
            specs[name] = _channel(ctx, system, name, entry)
        sources = [s.source for s in specs.values()]
        for src in sources:
            if sources.count(src) > 1:
                raise ctx.fail(
                    f"[channels.{system}]", f"source {token(src)} is used by more than one sensor"
                )
        out[system] = MappingProxyType(specs)
    return out


# ---- runs -----------------------------------------------------------------------------------

#: The keys of a run, in a [[runs]] block or as run-table columns (in this order).
RUN_KEYS = (
    "id",
    "file",
    "kind",
    "system",
    "speed_rpm",
    "plane",
    "configuration",
    "added_mass_kg",
    "added_mass_radius_m",
    "repeat",
    "fs_hz",
    "speed_start_rpm",
    "speed_end_rpm",
)
#: The run keys only a ``sweep`` run carries (its nominal speeds at the record's start and end).
SWEEP_KEYS = ("speed_start_rpm", "speed_end_rpm")
_RUN_REQUIRED = ("id", "file", "kind", "system")


def _run_from_fields(
    ctx: _Ctx, where: str, values: Mapping[str, Any], extra: Mapping[str, Any], root: Path
) -> RunSpec:
    """Build one RunSpec from already key-checked values (TOML types or CSV strings)."""
    for key in _RUN_REQUIRED:
        if key not in values or values[key] in ("", None):
            raise ctx.fail(where, f"missing key {key!r}")
    run_id = _text(ctx, where, "id", values["id"])
    if not RUN_ID_PATTERN.fullmatch(run_id):
        raise ctx.fail(
            where,
            f"bad run id {token(run_id)}: use 1 to 100 of the characters A-Z a-z 0-9 - _ . + "
            "= @, starting with a letter or digit (ids name the store's files)",
        )
    where = f"{where} (run {run_id})" if run_id not in where else where
    kind = _text(ctx, where, "kind", values["kind"])
    if kind not in RUN_KINDS:
        raise ctx.fail(
            where,
            f"unknown kind {token(kind)}{_suggest(kind, RUN_KINDS)} "
            f"(known: {', '.join(RUN_KINDS)})",
        )
    system = _text(ctx, where, "system", values["system"])
    if system not in SYSTEMS:
        raise ctx.fail(
            where,
            f"unknown system {token(system)}{_suggest(system, SYSTEMS)} "
            f"(known: {', '.join(SYSTEMS)})",
        )
    plane = _text(ctx, where, "plane", values.get("plane", "") or "")
    if plane not in (*PLANES, ""):
        raise ctx.fail(
            where,
            f"unknown plane {token(plane)}{_suggest(plane, PLANES)} (known: {', '.join(PLANES)})",
        )
    # A Kistler run measures all six components and needs no plane ("" when absent; a given
    # xz/yz only picks its lead pair). A seismic run's plane names its loads; reduce needs it.

    def num(key: str, default: float, **kw: bool) -> float:
        v = values.get(key, "")
        return default if v in ("", None) else _number(ctx, where, key, v, **kw)

    speed = num("speed_rpm", 0.0, nonnegative=True)
    if kind == "spin" and speed <= 0:
        raise ctx.fail(where, "a spin run needs speed_rpm > 0")
    start_rpm, end_rpm = _sweep_speeds(ctx, where, kind, speed, values, num)
    repeat_f = num("repeat", 1.0, positive=True)
    if repeat_f != int(repeat_f):
        raise ctx.fail(where, f"repeat must be a whole number, got {repeat_f:g}")
    fs = values.get("fs_hz", "")
    fs_hz = None if fs in ("", None) else _number(ctx, where, "fs_hz", fs, positive=True)
    file_rel = _text(ctx, where, "file", values["file"])
    path = ctx.file(where, file_rel)
    meta = RunMeta(
        run_id=run_id,
        kind=kind,
        system=system,
        speed_rpm=speed,
        plane=plane,
        configuration=_text(ctx, where, "configuration", values.get("configuration", "") or ""),
        added_mass_kg=num("added_mass_kg", 0.0, nonnegative=True),
        added_mass_radius_m=num("added_mass_radius_m", 0.0, nonnegative=True),
        repeat=int(repeat_f),
        source=file_rel,
        extra=MappingProxyType(dict(extra)),
        speed_start_rpm=start_rpm,
        speed_end_rpm=end_rpm,
    )
    return RunSpec(meta=meta, path=path, fs_hz=fs_hz)


def _sweep_speeds(
    ctx: _Ctx,
    where: str,
    kind: str,
    speed: float,
    values: Mapping[str, Any],
    num: Any,
) -> tuple[float, float]:
    """A sweep's (speed_start_rpm, speed_end_rpm), checked; (0, 0) for the other kinds.

    A sweep's speed varies within the record, so its one nominal ``speed_rpm`` must be absent
    (or 0); the other kinds must not carry sweep speeds (a typo of kind would go unnoticed).
    """
    given = [k for k in SWEEP_KEYS if values.get(k, "") not in ("", None)]
    if kind != "sweep":
        if given:
            raise ctx.fail(
                where, f"{given[0]} is only for a sweep run (this run's kind is {kind!r})"
            )
        return 0.0, 0.0
    missing = [k for k in SWEEP_KEYS if k not in given]
    if missing:
        raise ctx.fail(
            where, f"a sweep run needs {missing[0]} (speed_start_rpm and speed_end_rpm, rpm)"
        )
    if speed != 0:
        raise ctx.fail(
            where,
            f"a sweep run has no single speed_rpm (got {speed:g}): give speed_start_rpm and "
            "speed_end_rpm only",
        )
    start = num("speed_start_rpm", 0.0, nonnegative=True)
    end = num("speed_end_rpm", 0.0, nonnegative=True)
    if start == end:
        raise ctx.fail(
            where,
            f"a sweep run needs speed_start_rpm != speed_end_rpm (both {start:g}): a constant "
            "speed is a spin run",
        )
    return start, end


def _run_label(run_id: Any) -> str:
    """`` (run <id>)`` for a message, only for a valid id (a bad one is quoted by its error)."""
    if isinstance(run_id, str) and RUN_ID_PATTERN.fullmatch(run_id.strip()):
        return f" (run {run_id.strip()})"
    return ""


def _run_blocks(ctx: _Ctx, blocks: Any, root: Path) -> list[tuple[str, RunSpec]]:
    if not isinstance(blocks, list):
        raise ctx.fail("[[runs]]", "must be an array of tables ([[runs]])")
    out = []
    for i, block in enumerate(blocks, start=1):
        where = f"[[runs]] #{i}" + (_run_label(block.get("id")) if isinstance(block, dict) else "")
        if not isinstance(block, dict):
            raise ctx.fail(where, "must be a table")
        _check_keys(ctx, where, block, RUN_KEYS, _RUN_REQUIRED)
        out.append((where, _run_from_fields(ctx, where, block, {}, root)))
    return out


def _read_run_table(ctx: _Ctx, where: str, path: Path) -> list[list[str]]:
    """The rows of a run table (UTF-8 CSV, a BOM allowed), read with bounded memory."""
    try:
        with path.open("rb") as fh:
            data = fh.read(MAX_MANIFEST_BYTES + 1)
    except OSError as exc:
        raise ctx.fail(where, f"cannot be read ({exc.strerror})") from None
    if len(data) > MAX_MANIFEST_BYTES:
        raise ctx.fail(where, f"is larger than {MAX_MANIFEST_BYTES >> 20} MiB: not a run table")
    if b"\0" in data:
        raise ctx.fail(where, "is not text (it holds NUL bytes)")
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ctx.fail(where, f"is not UTF-8 text (byte {exc.start + 1} is not)") from None
    try:
        return list(csv.reader(io.StringIO(text, newline="")))
    except csv.Error:  # a field over the csv module's limit (128 KiB), say
        raise ctx.fail(where, "is not a readable CSV table") from None


def _run_tables(ctx: _Ctx, tables: Any, root: Path) -> list[tuple[str, RunSpec]]:
    if not isinstance(tables, list):
        raise ctx.fail("[[run_tables]]", "must be an array of tables ([[run_tables]])")
    out = []
    for i, table in enumerate(tables, start=1):
        where = f"[[run_tables]] #{i}"
        if not isinstance(table, dict):
            raise ctx.fail(where, "must be a table")
        _check_keys(ctx, where, table, ("file",), ("file",))
        rel = _string(ctx, where, "file", table["file"])
        path = ctx.file(where, rel, "run table")
        rows = _read_run_table(ctx, f"run table {_shown(rel)}", path)
        rel = _shown(rel)
        rows = [
            r for r in rows if r and any(c.strip() for c in r) and not r[0].lstrip().startswith("#")
        ]
        if not rows:
            raise ctx.fail(f"run table {rel}", "is empty (no header row)")
        header = [h.strip() for h in rows[0]]
        for key in _RUN_REQUIRED:
            if key not in header:
                raise ctx.fail(f"run table {rel}", f"missing column {key!r}{_suggest(key, header)}")
        # the split of the columns, once per table rather than per row
        known_cols = [(i, k) for i, k in enumerate(header) if k in RUN_KEYS]
        extra_cols = [(i, k) for i, k in enumerate(header) if k not in RUN_KEYS]
        for j, row in enumerate(rows[1:], start=2):
            rwhere = f"run table {rel} row {j}"
            if len(row) != len(header):
                raise ctx.fail(rwhere, f"has {len(row)} fields, the header has {len(header)}")
            cells = [c.strip() for c in row]
            known = {k: cells[i] for i, k in known_cols}
            # Further columns are the lab's own notes: kept verbatim (RunMeta.extra).
            extra = {k: cells[i] for i, k in extra_cols}
            rwhere += _run_label(known.get("id"))
            out.append((rwhere, _run_from_fields(ctx, rwhere, known, extra, root)))
    return out


_FIELD = re.compile(r"\{([A-Za-z_][A-Za-z0-9_]*)\}")


def _glob_to_regex(pattern: str) -> re.Pattern[str]:
    """Regex for a glob with ``{field}`` placeholders; each field a named group."""
    out: list[str] = []
    pos = 0
    seen: set[str] = set()
    for m in _FIELD.finditer(pattern):
        out.append(_glob_literal(pattern[pos : m.start()]))
        name = m.group(1)
        # A repeated field must match the same text both times.
        out.append(f"(?P={name})" if name in seen else f"(?P<{name}>[^/]+?)")
        seen.add(name)
        pos = m.end()
    out.append(_glob_literal(pattern[pos:]))
    return re.compile("".join(out))


def _glob_literal(text: str) -> str:
    parts = []
    i = 0
    while i < len(text):
        if text.startswith("**/", i):
            parts.append("(?:.*/)?")
            i += 3
        elif text.startswith("**", i):
            parts.append(".*")
            i += 2
        elif text[i] == "*":
            parts.append("[^/]*")
            i += 1
        elif text[i] == "?":
            parts.append("[^/]")
            i += 1
        else:
            parts.append(re.escape(text[i]))
            i += 1
    return "".join(parts)


def _run_patterns(ctx: _Ctx, patterns: Any, root: Path) -> list[tuple[str, RunSpec]]:
    if not isinstance(patterns, list):
        raise ctx.fail("[[run_patterns]]", "must be an array of tables ([[run_patterns]])")
    out = []
    allowed = ("glob", *[k for k in RUN_KEYS if k != "file"])
    for i, pat in enumerate(patterns, start=1):
        where = f"[[run_patterns]] #{i}"
        if not isinstance(pat, dict):
            raise ctx.fail(where, "must be a table")
        _check_keys(ctx, where, pat, allowed, ("glob",))
        glob = _string(ctx, where, "glob", pat["glob"])
        if not glob.strip():
            raise ctx.fail(where, "glob is empty")
        if not glob.isprintable() or len(glob) > 1000:
            raise ctx.fail(where, f"glob {token(glob)} has a control character or is too long")
        where = f"{where} (glob {token(glob, 80)})"
        if Path(glob).is_absolute():
            raise ctx.fail(
                where,
                "glob must be relative to the manifest's folder (an absolute pattern is not "
                "matched; put the files under a [campaign] data_roots folder and use ../)",
            )
        id_template = pat.get("id")
        fields_in_glob = set(_FIELD.findall(glob))
        if id_template is not None:
            id_template = _string(ctx, where, "id", id_template)
            for name in _FIELD.findall(id_template):
                if name not in fields_in_glob:
                    raise ctx.fail(where, f"id template uses {{{name}}}, which the glob lacks")
        for name in fields_in_glob:
            if name in pat:
                raise ctx.fail(where, f"{name!r} is both a glob field and a default")
            if name in ("file", "fs_hz") or name == "id":
                raise ctx.fail(where, f"{{{name}}} cannot be a glob field")
        regex = _glob_to_regex(glob)
        try:
            candidates = sorted(root.glob(_FIELD.sub("*", glob)))
        except (ValueError, NotImplementedError, OSError) as exc:  # '**' inside a name ...
            raise ctx.fail(where, f"is not a valid glob ({type(exc).__name__})") from None
        matched = 0
        for cand in candidates:
            try:
                if not cand.is_file():
                    continue
            except OSError:
                continue
            rel = cand.relative_to(root).as_posix()  # lexical: '../data/x.csv' stays so
            m = regex.fullmatch(rel)
            if m is None:
                continue
            matched += 1
            found = m.groupdict()
            values: dict[str, Any] = {k: v for k, v in pat.items() if k not in ("glob", "id")}
            extra: dict[str, Any] = {}
            for name, text in found.items():
                if name in RUN_KEYS:
                    values[name] = text
                else:
                    extra[name] = text  # a field that is not a run key: the lab's own label
            values["file"] = rel
            if id_template is not None:
                values["id"] = _FIELD.sub(lambda g, f=found: f[g.group(1)], id_template)
            else:
                values["id"] = cand.stem
            out.append(
                (
                    f"{where} file {rel}",
                    _run_from_fields(ctx, f"{where} file {rel}", values, extra, root),
                )
            )
        if matched == 0:
            raise ctx.fail(where, "matches no file")
    return out


# ---- what reduce will need (mvtest.io.systems) ----------------------------------------------


def _check_system_needs(
    ctx: _Ctx,
    where: str,
    spec: RunSpec,
    chans: Mapping[str, ChannelSpec],
    seismic: SeismicRig | None,
) -> None:
    """Refuse a run whose reduction would fail for want of a channel, a rig key or a plane."""
    system = spec.meta.system
    for name in REQUIRED_CHANNELS[system]:
        if name not in chans:
            raise ctx.fail(
                where,
                f"[channels.{system}] has no {name}, which every {system} run needs "
                f"(required: {', '.join(REQUIRED_CHANNELS[system])})",
            )
        if chans[name].optional:
            raise ctx.fail(
                f"channel {system}.{name}",
                f"cannot be optional: every {system} run needs it for its loads",
            )
    if system != "seismic":
        return
    if spec.meta.plane not in PLANES:
        raise ctx.fail(
            where,
            "a seismic run needs plane = xz or yz (the rig measures one plane; Eq. 28 names "
            "its loads by it)",
        )
    assert seismic is not None  # checked by the caller
    axial = [n for n in SEISMIC_CHECK_CHANNELS if n in chans]
    if axial and seismic.d3_m is None:
        raise ctx.fail(
            "[rig.seismic]",
            f"missing key 'd3_m' (the channel map has {', '.join(axial)}: the Eq. 27 "
            "cross-check needs the axial accelerometers' half-spacing)",
        )


# ---- entry point ----------------------------------------------------------------------------

_TOP_KEYS = (
    "campaign",
    "rig",
    "channels",
    "runs",
    "run_tables",
    "run_patterns",
    "requirements",
)
#: tables that name another kind of mvtest file (top-level table -> what it is, and its command)
_OTHER_FILES = (
    (("flywheel", "suspension"), "a wheel model config", "`mvtest model ...` or `--model`"),
    (("daq", "drive", "mdf_sweep"), "a rig description", "`mvtest simulate --rig`"),
)


def _first_todo(doc: Any, where: str = "") -> str:
    """Where the first ``"TODO"`` placeholder of ``mvtest init`` is (``""``: none)."""
    if isinstance(doc, dict):
        for k, v in doc.items():
            inner = f"{where}.{k}" if where else str(k)
            found = _first_todo(v, inner)
            if found:
                return found
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            found = _first_todo(v, f"{where}[{i}]")
            if found:
                return found
    elif doc == "TODO":
        return where
    return ""


def _not_swapped(path: Path, doc: dict[str, Any]) -> None:
    """A wheel config or rig description given where a manifest is expected: say so.

    Also a draft of ``mvtest init`` that still holds a ``"TODO"``.

    Raises
    ------
    ManifestError
        ``doc`` has no ``[campaign]`` but the tables of another mvtest file, or a ``"TODO"``.
    """
    if "campaign" in doc:
        todo = _first_todo(doc)
        if todo:
            raise ManifestError(
                f'{path}: {todo} is still "TODO" (a draft of `mvtest init`: fill in every '
                "TODO, e.g. from the rig drawing and the calibration sheets)"
            )
        return
    for tables, what, where in _OTHER_FILES:
        found = [t for t in tables if isinstance(doc.get(t), dict)]
        if found:
            raise ManifestError(
                f"{path} looks like {what} ({', '.join(f'[{t}]' for t in found)}), not a "
                f"campaign manifest: pass the campaign manifest (docs/manifest.md); {what} "
                f"goes to {where}"
            )


_CAMPAIGN_KEYS = ("name", "description", "min_resolution_hz", "spin_tolerance", "data_roots")


def _data_roots(ctx: _Ctx, value: Any) -> list[Path]:
    """``[campaign] data_roots``: folders outside the campaign's that runs may read from."""
    where = "[campaign]"
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise ctx.fail(where, f"data_roots must be an array of folder paths, got {token(value)}")
    out = []
    for text in value:
        shown = _shown(text)
        if not text.strip() or not text.isprintable():
            raise _bad_name(ctx, where, "data_roots folder", shown)
        try:
            folder = (ctx.root / text).resolve()
            ok = folder.is_dir()
        except (OSError, RuntimeError, ValueError):
            ok = False
        if not ok:
            raise ctx.fail(where, f"data_roots folder {shown} does not exist")
        out.append(folder)
    return out


def load_manifest(path: str | Path, *, allow_outside: bool = False) -> Campaign:
    """Read and check a campaign manifest (docs/manifest.md).

    Parameters
    ----------
    path : str or Path
        The TOML file. Paths inside it are relative to its folder.
    allow_outside : bool
        Accept run files and run tables anywhere. By default every file the manifest names
        must lie, after resolving symlinks, in the manifest's folder or a ``[campaign]
        data_roots`` folder (``mvtest ingest --allow-outside`` sets this).

    Returns
    -------
    Campaign
        Everything the manifest says, checked; runs in the order blocks, tables, patterns.

    Raises
    ------
    ManifestError
        One line naming the manifest and the run, row or key at fault.
    """
    path = Path(path)
    try:
        with path.open("rb") as fh:
            data = fh.read(MAX_MANIFEST_BYTES + 1)
        root = path.resolve().parent
    except FileNotFoundError:
        raise ManifestError(f"{path}: manifest does not exist") from None
    except OSError as exc:
        raise ManifestError(f"{path}: cannot read manifest: {exc.strerror}") from None
    if len(data) > MAX_MANIFEST_BYTES:
        raise ManifestError(
            f"{path}: larger than {MAX_MANIFEST_BYTES >> 20} MiB: not a campaign manifest"
        )
    ctx = _Ctx(path, root, allow_outside=allow_outside)
    try:
        # utf-8-sig: an editor's byte-order mark must not make line 1 unreadable
        doc = tomllib.loads(data.decode("utf-8-sig"))
    except UnicodeDecodeError:
        raise ManifestError(f"{path}: manifest is not UTF-8 text") from None
    except tomllib.TOMLDecodeError as exc:
        raise ManifestError(f"{path}: not valid TOML: {exc}") from None
    except RecursionError:  # tomllib parses nested arrays and inline tables recursively
        raise ManifestError(
            f"{path}: arrays or tables nested too deeply (at most {MAX_DEPTH} levels)"
        ) from None
    if _depth(doc) > MAX_DEPTH:
        raise ManifestError(
            f"{path}: arrays or tables nested too deeply (at most {MAX_DEPTH} levels)"
        )

    _not_swapped(path, doc)
    _check_keys(ctx, "", doc, _TOP_KEYS, ("campaign",))
    camp = doc["campaign"]
    if not isinstance(camp, dict):
        raise ctx.fail("[campaign]", "must be a table")
    _check_keys(ctx, "[campaign]", camp, _CAMPAIGN_KEYS, ("name",))
    ctx.roots += _data_roots(ctx, camp.get("data_roots", []))
    min_res = camp.get("min_resolution_hz")
    if min_res is not None:
        min_res = _number(ctx, "[campaign]", "min_resolution_hz", min_res, positive=True)
    tol = _number(
        ctx,
        "[campaign]",
        "spin_tolerance",
        camp.get("spin_tolerance", DEFAULT_SPIN_TOLERANCE),
        positive=True,
    )

    rig = doc.get("rig", {})
    if not isinstance(rig, dict):
        raise ctx.fail("[rig]", "must be a table")
    _check_keys(ctx, "[rig]", rig, SYSTEMS)
    seismic = _seismic(ctx, rig["seismic"]) if "seismic" in rig else None
    kistler = _kistler(ctx, rig["kistler"]) if "kistler" in rig else None
    channels = _channels(ctx, doc.get("channels", {}))

    found = (
        _run_blocks(ctx, doc.get("runs", []), root)
        + _run_tables(ctx, doc.get("run_tables", []), root)
        + _run_patterns(ctx, doc.get("run_patterns", []), root)
    )
    if not found:
        raise ctx.fail("", "declares no runs ([[runs]], [[run_tables]] or [[run_patterns]])")
    first_seen: dict[str, str] = {}
    rigs = {"seismic": seismic, "kistler": kistler}
    for where, spec in found:
        rid = spec.meta.run_id
        if rid in first_seen:
            raise ctx.fail(where, f"duplicate run id {rid!r} (first declared in {first_seen[rid]})")
        first_seen[rid] = where
        system = spec.meta.system
        if system not in channels:
            raise ctx.fail(where, f"system {system!r} has no channel map [channels.{system}]")
        if rigs[system] is None:
            raise ctx.fail(where, f"system {system!r} is used but there is no [rig.{system}]")
        _check_system_needs(ctx, where, spec, channels[system], seismic)
    requirements = None
    if "requirements" in doc:
        requirements = parse_requirements(doc["requirements"], str(path), error=ManifestError)

    return Campaign(
        path=path.resolve(),
        sha256=hashlib.sha256(data).hexdigest(),
        name=_string(ctx, "[campaign]", "name", camp["name"]),
        description=_string(ctx, "[campaign]", "description", camp.get("description", "")),
        seismic=seismic,
        kistler=kistler,
        channels=MappingProxyType(channels),
        runs=tuple(spec for _, spec in found),
        min_resolution_hz=min_res,
        spin_tolerance=tol,
        requirements=requirements,
    )
