"""Reduce settings: one frozen object, hashed, so cached per-run results know what made them.

Only the settings that change a *per-run* result enter :meth:`ReduceSettings.run_hash`
(spectral parameters, orders, inertia variant, bands, peak picking). The campaign-level options
(detection criterion, comparison speed, harmonic-model bound) are cheap to recompute and enter
:meth:`ReduceSettings.full_hash` only. Execution options (jobs, scheduler, chunk size) change how
a result is computed, never what it is, so they are not settings at all.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from dataclasses import dataclass, field
from typing import Any

from mvtest.errors import ReduceError, did_you_mean
from mvtest.io import systems as _systems

#: Inertia variants for Eq. 28 (NOTES item 15): the whole suspended system as published, or the
#: seismic body alone (the physical interface load when the wheel sits on a soft suspension).
INERTIA_VARIANTS = _systems.INERTIA_VARIANTS
#: ... and ``auto``: ``body`` when the manifest gives the seismic body, else ``system``.
INERTIA_CHOICES = _systems.INERTIA_CHOICES

#: Minimum-detectable-force criteria (docs/reduced.md).
DETECT_METHODS = ("omega2-fit", "per-step")

#: Default named bands (Hz). "hf" is the paper's 100–700 Hz comparison band (Figs. 16–17).
DEFAULT_BANDS: tuple[tuple[str, float, float], ...] = (
    ("lf", 0.0, 100.0),
    ("hf", 100.0, 700.0),
)

#: Default harmonic orders: the 0.5× subharmonic, the fundamental and superharmonics.
DEFAULT_ORDERS: tuple[float, ...] = (0.5, 1.0, 2.0, 3.0, 4.0, 5.0)

#: Version of the per-run reduction algorithm; bump to invalidate every cached per-run result.
#: 4: the cache is one file per run (``spectra/<run_id>`` carries the rows).
#: 5: the spin from the raw channels by comb + joint fit (mvtest.dsp.spin), ``spin_sigma_hz``.
#:    and the record rms (rms_N/rms_Nm, noise.csv) accumulated in time, beside the PSD integral.
#: 6: a sweep's harmonics carry noise_amplitude and snr_db (its harmonic model, issue 12).
#: 7: a long record's noise floor from non-overlapping Kaiser segments (noise_welch_plan), the
#:    spin fit's Kaufman Jacobian (spin_hz moves at <= 3e-11 relative): cached results redone.
#: 8: the spin fit's last, tiny step taken without its evaluation (spin_hz <= 1.1e-13,
#:    spin_sigma_hz <= 3.2e-8 relative): a re-reduce gives the fresh bytes.
#: 9: a sweep run's cached rows stored by columns (``sweep_rows_*`` arrays; numbers
#:    unchanged): an older mvtest sees another version and redoes such a cache, never
#:    misreads it.
ALGORITHM_VERSION = 9


@dataclass(frozen=True)
class ReduceSettings:
    """What a reduction computes.

    Parameters
    ----------
    orders : tuple of float
        Harmonic orders (multiples of the measured spin frequency) to extract; 1.0 is always
        included.
    inertia : str
        ``"auto"`` (default: ``body`` when the campaign's rig gives the seismic body, else
        ``system``; :func:`mvtest.reduce.reduce_store` resolves it per campaign before
        hashing), ``"system"`` (Eq. 28 with whole-system mass and inertia, as published) or
        ``"body"`` (seismic body alone, NOTES item 15; needs the rig's ``body_*`` keys). On a
        soft suspension ``system`` reads the interface force high by about
        ``(Ms/Mb)(1 + e Mb l / Ib)`` (~25 % on the paper-like rig; docs/reduced.md).
    resolution_hz : float
        Target Welch frequency resolution, Hz; ``nperseg`` is the power of two nearest to
        ``fs_hz / resolution_hz``, capped at the record length.
    nperseg : int or None
        Welch segment length in samples; overrides ``resolution_hz`` when given.
    window : str
        Welch window name (scipy.signal.get_window).
    overlap : float
        Welch segment overlap as a fraction of ``nperseg`` in [0, 1).
    bands : tuple of (name, lo_hz, hi_hz)
        Named bands for band rms; ``hi_hz`` above Nyquist is clipped to it.
    search_fraction : float
        The spin peak is searched within ``± search_fraction`` of the nominal speed.
    noise_band_hz : float or None
        Half-width (Hz) of the band around each line where the local noise floor is taken for
        the line's SNR; ``None`` lets the dsp kernel choose.
    campbell_snr_db : float
        A spectral peak becomes a Campbell test point when the 5-bin smoothed PSD stands this
        far above its 129-bin running median (dB).
    campbell_max_peaks : int
        At most this many peaks per run and quantity (the strongest).
    detect_snr_db : float
        Minimum detectable force: the 1× line must stand this far (dB) above the local noise.
    detect_consecutive : int
        ... for this many consecutive speed steps (the first of them is reported).
    detect_method : str
        Which SNR the criterion reads (docs/reduced.md, "Minimum detectable force"):
        ``"omega2-fit"`` (default) — the sweep's 1× line fitted as one law ``C Ω²`` (coherent
        when tacho-referenced) against the pooled background noise, so no single step's noise
        fluctuation decides; ``"per-step"`` — each step's own measured line.
    detect_max_step_rpm : float
        A spin sweep whose median speed step is at most this (rpm) is a detection sweep
        (the paper's 10 rpm sweep); coarser ladders are used for critical speeds.
    compare_speed_rpm : float
        Speed of the flexible-vs-rigid comparison (Figs. 16–17).
    model_configurations : tuple of str
        Configurations the ``--model`` wheel describes: only their Campbell test points are
        matched to its modes (a rigid suspension's peaks are not the flexible model's modes).
    campbell_match_rel : float
        A test peak is matched to the nearest model mode only within this fraction of the
        mode's frequency (0.2, as the report's Table 1); else its model columns stay empty.
    model_speed_fraction : float
        The empirical harmonic model of order h uses speeds up to this fraction of the first
        experimental critical speed over max(h, 1) (no bound when none is found) ...
    model_tolerance : float
        ... and only the lowest speeds on which the amplitudes follow C Ω²: a speed is used
        while its F/Ω² stays within this relative tolerance (2 %: the resonant amplification
        1/(1 − r²) stays below it up to r ≈ 0.14) plus twice its line's noise amplitude of
        the Ω² law through the two slowest detected speeds.
    """

    orders: tuple[float, ...] = DEFAULT_ORDERS
    inertia: str = "auto"
    resolution_hz: float = 0.5
    nperseg: int | None = None
    window: str = "hann"
    overlap: float = 0.5
    bands: tuple[tuple[str, float, float], ...] = DEFAULT_BANDS
    search_fraction: float = 0.1
    noise_band_hz: float | None = None
    campbell_snr_db: float = 10.0
    campbell_max_peaks: int = 8
    detect_snr_db: float = 10.0
    detect_consecutive: int = 1
    detect_method: str = "omega2-fit"
    detect_max_step_rpm: float = 50.0
    compare_speed_rpm: float = 2400.0
    model_configurations: tuple[str, ...] = ("flexible",)
    campbell_match_rel: float = 0.2
    model_speed_fraction: float = 0.25
    model_tolerance: float = 0.02
    _per_run_fields: tuple[str, ...] = field(
        default=(
            "orders",
            "inertia",
            "resolution_hz",
            "nperseg",
            "window",
            "overlap",
            "bands",
            "search_fraction",
            "noise_band_hz",
            "campbell_snr_db",
            "campbell_max_peaks",
        ),
        repr=False,
        compare=False,
    )

    def __post_init__(self) -> None:
        orders = tuple(sorted({float(o) for o in self.orders} | {1.0}))
        if any(not (o > 0 and math.isfinite(o)) for o in orders):
            raise ReduceError(f"reduce settings: harmonic orders must be > 0, got {self.orders}")
        object.__setattr__(self, "orders", orders)
        if self.inertia not in INERTIA_CHOICES:
            raise ReduceError(
                f"reduce settings: inertia must be one of {', '.join(INERTIA_CHOICES)}, "
                f"got {self.inertia!r}{did_you_mean(self.inertia, INERTIA_CHOICES)}"
            )
        if not 0.0 <= self.overlap < 1.0:
            raise ReduceError(f"reduce settings: overlap must be in [0, 1), got {self.overlap}")
        if not math.isfinite(self.detect_snr_db):
            raise ReduceError(
                f"reduce settings: detect_snr_db must be a finite number (dB), "
                f"got {self.detect_snr_db}"
            )
        if not (self.compare_speed_rpm > 0 and math.isfinite(self.compare_speed_rpm)):
            raise ReduceError(
                "reduce settings: compare_speed_rpm must be a finite speed > 0 (rpm), "
                f"got {self.compare_speed_rpm}"
            )
        if not (self.resolution_hz > 0 and math.isfinite(self.resolution_hz)):
            raise ReduceError(
                f"reduce settings: resolution_hz must be > 0, got {self.resolution_hz}"
            )
        if self.nperseg is not None and self.nperseg < 8:
            raise ReduceError(f"reduce settings: nperseg must be >= 8, got {self.nperseg}")
        if self.detect_consecutive < 1:
            raise ReduceError(
                f"reduce settings: detect_consecutive must be >= 1, got {self.detect_consecutive}"
            )
        if self.detect_method not in DETECT_METHODS:
            raise ReduceError(
                f"reduce settings: detect_method must be one of {', '.join(DETECT_METHODS)}, "
                f"got {self.detect_method!r}{did_you_mean(self.detect_method, DETECT_METHODS)}"
            )
        object.__setattr__(
            self, "model_configurations", tuple(str(c) for c in self.model_configurations)
        )
        if not self.campbell_match_rel > 0:
            raise ReduceError(
                f"reduce settings: campbell_match_rel must be > 0, got {self.campbell_match_rel}"
            )
        names = [b[0] for b in self.bands]
        if "all" in names:
            raise ReduceError("reduce settings: band name 'all' is reserved (the whole band)")
        if len(set(names)) != len(names):
            raise ReduceError(f"reduce settings: band names must be unique, got {names}")
        for name, lo, hi in self.bands:
            if not (0.0 <= lo < hi):
                raise ReduceError(
                    f"reduce settings: band {name} must have 0 <= lo < hi, got {lo}:{hi}"
                )
        object.__setattr__(
            self, "bands", tuple((str(n), float(lo), float(hi)) for n, lo, hi in self.bands)
        )

    # -- hashing ---------------------------------------------------------------------------
    def as_dict(self) -> dict[str, Any]:
        """All settings as JSON-friendly values."""
        out = {}
        for f in dataclasses.fields(self):
            if f.name.startswith("_"):
                continue
            v = getattr(self, f.name)
            out[f.name] = (
                [list(b) for b in v]
                if f.name == "bands"
                else (list(v) if isinstance(v, tuple) else v)
            )
        return out

    def run_dict(self) -> dict[str, Any]:
        """The settings that change a per-run result (plus the algorithm version)."""
        full = self.as_dict()
        out = {k: full[k] for k in self._per_run_fields}
        out["algorithm_version"] = ALGORITHM_VERSION
        return out

    def run_hash(self) -> str:
        """Hash of :meth:`run_dict` (16 hex digits): part of every per-run cache key."""
        return _hash(self.run_dict())

    def full_hash(self) -> str:
        """Hash of every setting (16 hex digits)."""
        d = self.as_dict()
        d["algorithm_version"] = ALGORITHM_VERSION
        return _hash(d)


def _hash(obj: Any) -> str:
    blob = json.dumps(obj, sort_keys=True, separators=(",", ":")).encode()
    return hashlib.sha256(blob).hexdigest()[:16]


def parse_orders(text: str) -> tuple[float, ...]:
    """Parse ``"0.5,1,2,3"`` into orders.

    Raises
    ------
    ReduceError
        If an item is not a positive number.
    """
    out = []
    for item in text.split(","):
        item = item.strip()
        if not item:
            continue
        try:
            value = float(item)
        except ValueError:
            raise ReduceError(
                f"--orders: {item!r} is not a number (expected e.g. 0.5,1,2,3)"
            ) from None
        if not value > 0:
            raise ReduceError(f"--orders: orders must be > 0, got {item}")
        out.append(value)
    if not out:
        raise ReduceError("--orders: no orders given (expected e.g. 0.5,1,2,3)")
    return tuple(out)


def parse_band(text: str) -> tuple[str, float, float]:
    """Parse ``"name:lo:hi"`` (Hz) into a band.

    Raises
    ------
    ReduceError
        If the text is not ``name:lo:hi`` with numbers ``0 <= lo < hi``.
    """
    parts = text.split(":")
    if len(parts) != 3 or not parts[0]:
        raise ReduceError(f"--band: {text!r} is not name:lo:hi (e.g. hf:100:700)")
    try:
        lo, hi = float(parts[1]), float(parts[2])
    except ValueError:
        raise ReduceError(f"--band: {text!r} has a non-numeric limit (e.g. hf:100:700)") from None
    if not 0.0 <= lo < hi:
        raise ReduceError(f"--band: {text!r} needs 0 <= lo < hi")
    return parts[0], lo, hi
