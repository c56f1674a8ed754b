"""Calibration: raw file units → SI, per the manifest's channel map.

The unit algebra (docs/manifest.md) for one channel, with a sensitivity ``S`` in ``num/den``::

    x_num = x_raw · (raw_unit → num)          # e.g. V → mV: × 1000
    x_den = x_num / S                         # e.g. mV ÷ (mV/g) → g
    x_SI  = x_den · (den → SI) · sign         # e.g. g → m/s²: × 9.80665

and for a charge amplifier given as ``amplifier_N_per_V`` (its range), ``F = V · range``.
Each step is a multiplication, so the whole channel is scaled by one factor computed once
(:func:`channel_factor`) — the samples are touched a single time.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING

import numpy as np

from mvtest.errors import ManifestError, ValidationError, did_you_mean
from mvtest.io.run import ChannelInfo, RawRecording
from mvtest.units import STANDARD_GRAVITY

if TYPE_CHECKING:  # pragma: no cover - typing only, avoids an import cycle
    from mvtest.io.manifest import ChannelSpec

#: Dimensions and their SI unit.
SI_UNIT = {"voltage": "V", "charge": "C", "acceleration": "m/s^2", "force": "N"}

#: Raw units understood: unit → (dimension, factor to the dimension's SI unit).
RAW_UNITS: dict[str, tuple[str, float]] = {
    "V": ("voltage", 1.0),
    "mV": ("voltage", 1e-3),
    "uV": ("voltage", 1e-6),
    "pC": ("charge", 1e-12),
    "nC": ("charge", 1e-9),
    "g": ("acceleration", STANDARD_GRAVITY),
    "m/s^2": ("acceleration", 1.0),
    "N": ("force", 1.0),
}

#: Sensitivity units understood: unit → (numerator unit, denominator unit), both in RAW_UNITS.
SENSITIVITY_UNITS: dict[str, tuple[str, str]] = {
    "mV/g": ("mV", "g"),
    "V/g": ("V", "g"),
    "mV/(m/s^2)": ("mV", "m/s^2"),
    "V/(m/s^2)": ("V", "m/s^2"),
    "pC/N": ("pC", "N"),
    "mV/N": ("mV", "N"),
    "V/N": ("V", "N"),
    "pC/(m/s^2)": ("pC", "m/s^2"),
    "pC/g": ("pC", "g"),
    "V/V": ("V", "V"),
}

#: Quantities a channel may measure → the dimension of its calibrated samples.
QUANTITY_DIMENSION = {"acceleration": "acceleration", "force": "force", "tacho": "voltage"}

#: Spellings of units that acquisition software writes, mapped to ours. Symbols are matched
#: case-sensitively (``MV`` is a megavolt, not ``mV``); only spelled-out words ignore case.
_FILE_UNIT_ALIASES = {
    "v": "V",
    "mv": "mV",
    "uv": "uV",
    "µV": "uV",
    "μV": "uV",
    "pc": "pC",
    "nc": "nC",
    "m/s2": "m/s^2",
    "m/s²": "m/s^2",
    "m/s/s": "m/s^2",
    "m s^-2": "m/s^2",
    "n": "N",
}
_FILE_UNIT_WORDS = {"volt": "V", "volts": "V", "newton": "N", "newtons": "N"}


def normalise_file_unit(unit: str) -> str | None:
    """Map a unit string found in a raw file to a key of :data:`RAW_UNITS`.

    Returns ``""`` for an empty string (the file says nothing) and ``None`` for a unit we do not
    know.
    """
    u = unit.strip()
    if not u:
        return ""
    if u in RAW_UNITS:
        return u
    return _FILE_UNIT_ALIASES.get(u) or _FILE_UNIT_WORDS.get(u.lower())


def channel_factor(spec: ChannelSpec, *, where: str) -> tuple[float, str]:
    """The factor taking raw samples to SI, and the SI unit, for one channel.

    Parameters
    ----------
    spec : ChannelSpec
        The channel's manifest entry.
    where : str
        Context for error messages (``"campaign.toml: channel seismic.a1"``).

    Returns
    -------
    factor : float
        ``x_SI = factor · x_raw`` (the sign included).
    unit : str
        SI unit of the result (``m/s^2``, ``N`` or ``V``).

    Raises
    ------
    ManifestError
        Unknown raw or sensitivity unit, or units that do not fit together or with the quantity.
    """
    if spec.raw_unit not in RAW_UNITS:
        raise ManifestError(
            f"{where}: unknown raw_unit {spec.raw_unit!r} (known: {', '.join(RAW_UNITS)})"
            f"{did_you_mean(spec.raw_unit, RAW_UNITS)}"
        )
    if spec.quantity not in QUANTITY_DIMENSION:
        raise ManifestError(
            f"{where}: unknown quantity {spec.quantity!r} (known: {', '.join(QUANTITY_DIMENSION)})"
            f"{did_you_mean(spec.quantity, QUANTITY_DIMENSION)}"
        )
    raw_dim, raw_to_si = RAW_UNITS[spec.raw_unit]
    want_dim = QUANTITY_DIMENSION[spec.quantity]
    if spec.amplifier_N_per_V is not None:
        if spec.quantity != "force" or raw_dim != "voltage":
            raise ManifestError(
                f"{where}: amplifier_N_per_V needs quantity 'force' and a voltage raw_unit, "
                f"got {spec.quantity!r} in {spec.raw_unit!r}"
            )
        # raw → V, then the amplifier's range (N per V of output).
        return raw_to_si * spec.amplifier_N_per_V * spec.sign, "N"
    if spec.sensitivity_unit == "SI":
        if raw_dim != want_dim:
            raise ManifestError(
                f"{where}: sensitivity_unit 'SI' means the raw samples are already "
                f"{spec.quantity}, but raw_unit is {spec.raw_unit!r}"
            )
        return raw_to_si / spec.sensitivity * spec.sign, SI_UNIT[want_dim]
    if spec.sensitivity_unit not in SENSITIVITY_UNITS:
        raise ManifestError(
            f"{where}: unknown sensitivity_unit {spec.sensitivity_unit!r} "
            f"(known: {', '.join([*SENSITIVITY_UNITS, 'SI'])})"
            f"{did_you_mean(spec.sensitivity_unit, [*SENSITIVITY_UNITS, 'SI'])}"
        )
    num, den = SENSITIVITY_UNITS[spec.sensitivity_unit]
    num_dim, num_to_si = RAW_UNITS[num]
    den_dim, den_to_si = RAW_UNITS[den]
    if raw_dim != num_dim:
        raise ManifestError(
            f"{where}: raw_unit {spec.raw_unit!r} does not match the numerator of "
            f"sensitivity_unit {spec.sensitivity_unit!r}"
        )
    if den_dim != want_dim:
        raise ManifestError(
            f"{where}: sensitivity_unit {spec.sensitivity_unit!r} gives {den_dim}, "
            f"but the quantity is {spec.quantity!r}"
        )
    if spec.sensitivity == 0:
        raise ManifestError(f"{where}: sensitivity must not be 0")
    factor = raw_to_si / num_to_si / spec.sensitivity * den_to_si * spec.sign
    return factor, SI_UNIT[den_dim]


def find_source(raw: RawRecording, source: str) -> str | None:
    """The key of ``raw.channels`` holding ``source`` (exact name, else a reader's alias)."""
    if source in raw.channels:
        return source
    aliases = raw.metadata.get("aliases", {})
    key = aliases.get(source)
    return key if key in raw.channels else None


#: Samples per piece when two rows of a block are swapped (a small buffer, not a whole row).
_SWAP_CHUNK = 1 << 16


def _block_rows(raw: RawRecording, keys: list[str]) -> tuple[np.ndarray, list[int]] | None:
    """``(block, rows)`` if every ``keys`` channel is a whole row of one float64 block.

    The block: a writeable, C-contiguous, float64 2-D array (the TDMS reader's); ``rows`` the
    row of each key. Anything else (separate arrays, a column used twice, read-only pandas
    columns): None.
    """
    if len(set(keys)) != len(keys):
        return None
    first = raw.channels[keys[0]]
    base = first.base if isinstance(first, np.ndarray) else None
    if not (
        isinstance(base, np.ndarray)
        and base.ndim == 2
        and base.dtype == np.float64
        and base.flags.c_contiguous
        and base.flags.writeable
        and base.shape[1] > 0
    ):
        return None
    rows = []
    for key in keys:
        x = raw.channels[key]
        if not (
            isinstance(x, np.ndarray)
            and x.base is base
            and x.dtype == np.float64
            and x.shape == (base.shape[1],)
            and x.strides == (8,)
        ):
            return None
        row, rem = divmod(x.ctypes.data - base.ctypes.data, base.strides[0])
        if rem or not 0 <= row < base.shape[0]:
            return None
        rows.append(row)
    return base, rows


def _gather_rows(block: np.ndarray, rows: list[int]) -> np.ndarray:
    """Move rows ``rows`` of ``block`` to its first rows, in that order (swaps, in place).

    Returns the view ``block[:len(rows)]``. Swapping moves each sample's bits unchanged; the
    rows left behind are the unused ones.
    """
    at = list(range(block.shape[0]))  # position -> the original row held there
    pos = list(range(block.shape[0]))  # original row -> its position
    buf = np.empty(min(_SWAP_CHUNK, block.shape[1]))
    for j, r in enumerate(rows):
        p = pos[r]
        if p == j:
            continue
        for a in range(0, block.shape[1], buf.size):
            m = min(buf.size, block.shape[1] - a)
            buf[:m] = block[j, a : a + m]
            block[j, a : a + m] = block[p, a : a + m]
            block[p, a : a + m] = buf[:m]
        other = at[j]
        at[j], at[p] = r, other
        pos[r], pos[other] = j, p
    return block[: len(rows)]


def calibrate(
    raw: RawRecording,
    specs: Mapping[str, ChannelSpec],
    *,
    run_id: str,
    manifest: str,
    release: bool = False,
) -> tuple[np.ndarray, tuple[ChannelInfo, ...]]:
    """Scale the raw channels named in a channel map to SI.

    Parameters
    ----------
    raw : RawRecording
        What the reader found.
    specs : Mapping[str, ChannelSpec]
        The system's channel map (sensor name → spec), in the order the rows should have.
    run_id : str
        For error messages.
    manifest : str
        The manifest's path, for error messages.
    release : bool
        Hand the raw samples over: ``raw.channels`` (a mutable mapping) is emptied, each
        channel dropped as soon as its row is scaled, so the raw and the calibrated record are
        never both whole in memory (peak: the calibrated array plus one raw channel). When the
        channels the map uses are rows of one writeable float64 block (the TDMS reader reads
        them so), they are moved to its first rows in the map's order and scaled in place, and
        ``data`` is a view of those rows: no second record at all.

    Returns
    -------
    data : numpy.ndarray
        ``(n_channels, n_samples)`` float64, SI units (m/s², N, V). Optional channels absent
        from the file are left out.
    channels : tuple of ChannelInfo
        One per row of ``data``.

    Raises
    ------
    ValidationError
        A non-optional channel is missing, the channels differ in length, or the file declares
        a unit that is unknown or differs from the manifest's ``raw_unit``.
    """
    where = f"run {run_id} in {manifest} ({raw.path.name})"
    rows: list[tuple[str, float]] = []  # (key in raw.channels, factor) per row of data
    infos: list[ChannelInfo] = []
    for name, spec in specs.items():
        key = find_source(raw, spec.source)
        if key is None:
            if spec.optional:
                continue
            raise ValidationError(
                f"{where}: channel {name} (source {spec.source!r}) is not in the file; "
                f"it has {', '.join(raw.channels) or 'no channels'}"
            )
        file_unit = raw.units.get(key, "")
        norm = normalise_file_unit(file_unit)
        if norm is None:
            raise ValidationError(
                f"{where}: channel {name}: unknown unit {file_unit!r} in the file "
                f"(known: {', '.join(RAW_UNITS)})"
            )
        if norm and norm != spec.raw_unit:
            raise ValidationError(
                f"{where}: channel {name}: the file says {file_unit!r} but the manifest's "
                f"raw_unit is {spec.raw_unit!r}"
            )
        factor, unit = channel_factor(spec, where=f"{manifest}: channel {name}")
        rows.append((key, factor))
        infos.append(
            ChannelInfo(
                name=name,
                quantity=spec.quantity,
                unit=unit,
                axis=spec.axis,
                source=spec.source,
                sensitivity=(
                    spec.amplifier_N_per_V
                    if spec.amplifier_N_per_V is not None
                    else spec.sensitivity
                ),
                sensitivity_unit="N/V"
                if spec.amplifier_N_per_V is not None
                else spec.sensitivity_unit,
                sign=spec.sign,
            )
        )
    lengths = {
        info.name: len(raw.channels[key]) for info, (key, _) in zip(infos, rows, strict=True)
    }
    if len(set(lengths.values())) > 1:
        desc = ", ".join(f"{k} {v}" for k, v in lengths.items())
        raise ValidationError(f"{where}: channels differ in length (samples: {desc})")
    n = next(iter(lengths.values()), 0)
    found = _block_rows(raw, [key for key, _ in rows]) if release and rows else None
    if found is not None:
        # The reader's own block (the TDMS reader's rows), handed over: put in the map's order
        # and scaled where it lies. The same multiplication as below (float64 × factor), so
        # the same bits.
        raw.channels.clear()  # type: ignore[attr-defined]
        data = _gather_rows(*found)
        for (_key, factor), x in zip(rows, data, strict=True):
            np.multiply(x, factor, out=x)
        return data, tuple(infos)
    last_use = {key: i for i, (key, _) in enumerate(rows)}
    if release:  # the channels the map does not use go at once
        for key in [k for k in raw.channels if k not in last_use]:
            del raw.channels[key]  # type: ignore[attr-defined]
    data = np.empty((len(rows), n), dtype=np.float64)
    for i, (key, factor) in enumerate(rows):
        # dtype: float32 samples × a Python float would otherwise be computed in float32.
        np.multiply(raw.channels[key], factor, out=data[i], dtype=np.float64)
        if release and last_use[key] == i:
            del raw.channels[key]  # type: ignore[attr-defined]
    return data, tuple(infos)
