"""The in-memory objects that travel between the readers, the store and ``reduce``.

:class:`RawRecording` is what a reader returns: samples as found in the file, in the file's
units, with whatever timing the file carries. :class:`Run` is one calibrated, validated run:
SI samples (channels × samples), the sample rate, the channels' descriptions, the manifest's
metadata, provenance and the validation warnings — frozen, with derived quantities computed.
"""

from __future__ import annotations

import datetime as dt
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

#: Run kinds a manifest may declare.
RUN_KINDS = ("spin", "noise", "standstill", "sweep")
#: Measurement systems.
SYSTEMS = ("seismic", "kistler")
#: Lateral planes: the wheel is turned 90° about its axis to measure the other plane.
PLANES = ("xz", "yz")


@dataclass(frozen=True)
class RawRecording:
    """Samples as a reader found them in one acquisition file.

    Parameters
    ----------
    path : Path
        The source file.
    channels : Mapping[str, numpy.ndarray]
        Channel name (as in the file: CSV column, ``group/channel`` for TDMS, UFF id, .mat
        variable) → 1-D float samples, in the file's own units.
    fs_hz : float or None
        Sample rate the file declares (Hz), or ``None`` when only a time column is given.
    time_s : numpy.ndarray or None
        Time column (s) when the file has one; used to check uniform, monotonic sampling.
    units : Mapping[str, str]
        Channel name → unit string found in the file (may be empty).
    start_time : datetime.datetime or None
        Acquisition start, when the file records it.
    metadata : Mapping[str, Any]
        Anything else of the file's header worth keeping (JSON-serialisable values).
    """

    path: Path
    channels: Mapping[str, np.ndarray]
    fs_hz: float | None = None
    time_s: np.ndarray | None = None
    units: Mapping[str, str] = field(default_factory=dict)
    start_time: dt.datetime | None = None
    metadata: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class ChannelInfo:
    """One calibrated channel of a run.

    Parameters
    ----------
    name : str
        Sensor name in the manifest (``a1`` … ``a4``, ``fx12`` …, ``tacho``).
    quantity : str
        ``acceleration`` (m/s²), ``force`` (N), ``tacho`` (V or 1) …
    unit : str
        SI unit of the stored samples.
    axis : str
        Measuring axis in the rig frame (``x``, ``y``, ``z``) or ``""``.
    source : str
        Channel/column name in the raw file.
    sensitivity : float
        The sensitivity as given in the manifest, in ``sensitivity_unit``.
    sensitivity_unit : str
        e.g. ``mV/g``, ``pC/N``, ``N/V``, ``SI``.
    sign : int
        +1 or −1, applied during calibration (sensor mounted reversed).
    """

    name: str
    quantity: str
    unit: str
    axis: str = ""
    source: str = ""
    sensitivity: float = 1.0
    sensitivity_unit: str = "SI"
    sign: int = 1


@dataclass(frozen=True)
class RunMeta:
    """What the manifest says about a run.

    Parameters
    ----------
    run_id : str
        Unique id in the campaign (e.g. ``flex-yz-3400-r1``).
    kind : str
        One of :data:`RUN_KINDS`.
    system : str
        ``seismic`` (four accelerometers on a seismic mass) or ``kistler`` (dynamometer).
    speed_rpm : float
        Nominal spin speed, rpm (0 for noise and standstill runs; for a sweep, 0 — its speeds
        are ``speed_start_rpm`` → ``speed_end_rpm``).
    plane : str
        ``xz`` or ``yz`` (which lateral plane the accelerometers measure), or ``""``.
    configuration : str
        Free label, e.g. ``flexible`` or ``rigid``.
    added_mass_kg : float
        Point mass added on the flywheel (kg), 0 if none.
    added_mass_radius_m : float
        Radius of that point mass (m).
    repeat : int
        Repeat number of the same condition (1-based).
    source : str
        Path of the raw file, as written in the manifest (relative to the manifest).
    extra : Mapping[str, Any]
        Any further columns of the run table, kept verbatim.
    speed_start_rpm : float
        A ``sweep`` run's nominal speed at the start of the record, rpm (0 otherwise).
    speed_end_rpm : float
        A ``sweep`` run's nominal speed at the end of the record, rpm (0 otherwise); below
        ``speed_start_rpm`` for a coast-down, above it for a run-up.
    """

    run_id: str
    kind: str
    system: str
    speed_rpm: float = 0.0
    plane: str = ""
    configuration: str = ""
    added_mass_kg: float = 0.0
    added_mass_radius_m: float = 0.0
    repeat: int = 1
    source: str = ""
    extra: Mapping[str, Any] = field(default_factory=dict)
    speed_start_rpm: float = 0.0
    speed_end_rpm: float = 0.0

    @property
    def speed_hz(self) -> float:
        """Nominal spin frequency, Hz."""
        return self.speed_rpm / 60.0


@dataclass(frozen=True)
class Run:
    """One calibrated, validated run: SI samples with everything needed to reduce them.

    Parameters
    ----------
    meta : RunMeta
        Manifest metadata.
    data : numpy.ndarray
        ``(n_channels, n_samples)`` float64 samples in SI units; made read-only.
    fs_hz : float
        Sample rate, Hz.
    channels : tuple of ChannelInfo
        One per row of ``data``, same order.
    provenance : Mapping[str, Any]
        ``source_path``, ``source_sha256``, ``manifest_sha256``, ``mvtest_version``,
        ``ingested_at`` (ISO 8601 UTC) …
    warnings : tuple of str
        Validation warnings kept with the run.
    start_time : datetime.datetime or None
        Acquisition start, if known.
    """

    meta: RunMeta
    data: np.ndarray
    fs_hz: float
    channels: tuple[ChannelInfo, ...]
    provenance: Mapping[str, Any] = field(default_factory=dict)
    warnings: tuple[str, ...] = ()
    start_time: dt.datetime | None = None

    def __post_init__(self) -> None:
        data = np.asarray(self.data, dtype=np.float64)
        if data.ndim != 2:
            raise ValueError(f"run {self.meta.run_id}: data must be 2-D (channels × samples)")
        if data.shape[0] != len(self.channels):
            raise ValueError(
                f"run {self.meta.run_id}: {data.shape[0]} data rows but "
                f"{len(self.channels)} channel descriptions"
            )
        if not self.fs_hz > 0:
            raise ValueError(f"run {self.meta.run_id}: sample rate must be > 0, got {self.fs_hz}")
        if data.flags.writeable:
            data = data.copy() if data is self.data else data
            data.flags.writeable = False
        object.__setattr__(self, "data", data)
        object.__setattr__(self, "provenance", MappingProxyType(dict(self.provenance)))
        object.__setattr__(self, "warnings", tuple(self.warnings))

    # -- derived, never stored ------------------------------------------------------------
    @property
    def run_id(self) -> str:
        """The run's id."""
        return self.meta.run_id

    @property
    def n_samples(self) -> int:
        """Samples per channel."""
        return int(self.data.shape[1])

    @property
    def duration_s(self) -> float:
        """Record length, s (``n_samples / fs_hz``)."""
        return self.n_samples / self.fs_hz

    @property
    def channel_names(self) -> tuple[str, ...]:
        """Channel names in row order."""
        return tuple(c.name for c in self.channels)

    def channel(self, name: str) -> np.ndarray:
        """Samples of one channel (read-only view), SI units.

        Raises
        ------
        KeyError
            If the run has no channel of that name (the message lists those it has).
        """
        try:
            idx = self.channel_names.index(name)
        except ValueError:
            raise KeyError(
                f"run {self.run_id} has no channel {name!r}; it has {', '.join(self.channel_names)}"
            ) from None
        return self.data[idx]

    def has_channel(self, name: str) -> bool:
        """Whether the run has a channel of that name."""
        return name in self.channel_names
