"""Reduce one run: loads → spectra, band rms, spin and harmonics, spectral peaks.

:func:`reduce_run` reads a run from the store — whole (``chunk_samples=None``) or chunk by chunk
with bounded memory — and returns a :class:`RunResult`: plain rows for the tidy tables plus the
spectra arrays. It only composes :mod:`mvtest.dsp` kernels; the per-run table rows are the
contract of docs/reduced.md.

It is a pure function of (run samples and metadata, rig, settings), so runs can be reduced in any
order, in other processes or on a Dask cluster, and cached under the run's fingerprint and the
settings hash.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from mvtest.dsp import _numeric as dsp_num
from mvtest.dsp import harmonics as dsp_harm
from mvtest.dsp import loads as dsp_loads
from mvtest.dsp import spectra as dsp_spec
from mvtest.dsp import spin as dsp_spin
from mvtest.dsp import streaming as dsp_stream
from mvtest.dsp._common import density_unit
from mvtest.errors import MvtestError, ReduceError
from mvtest.reduce.loads import (
    PLANE_OF,
    TACHO,
    LoadRecipe,
    make_recipe,
)
from mvtest.reduce.settings import ReduceSettings

#: Quantities whose spectral peaks become Campbell test points: the lateral loads and the axial
#: force (a seismic run has its plane's force and moment; a Kistler run all five, so its
#: standstill run shows both planes' modes and the axial one, Table 1).
_PEAK_QUANTITIES = ("Fx", "Fy", "Fz", "Mx", "My")


@dataclass
class RunResult:
    """Everything reduce keeps of one run.

    Attributes
    ----------
    run_id : str
    fingerprint : str
        The store's fingerprint of the run when it was reduced.
    row : dict
        The run's ``runs.csv`` row.
    harmonics : list of dict
        ``harmonics.csv`` rows (spin runs only).
    band_rms : list of dict
        ``band_rms.csv`` rows.
    peaks : list of dict
        Spectral peaks (``run_id, quantity, frequency_hz, amplitude, snr_db``): Campbell points.
    spectra : dict of numpy.ndarray
        ``frequency_hz``, ``psd_<Q>``, ``amplitude_<Q>``, ``cumrms_<Q>``.
    spectra_attrs : dict
        ``window, nperseg, noverlap, enbw_hz, fs_hz, units`` … (docs/reduced.md).
    record_rms : dict of float
        Quantity → the record's rms (mean removed, time domain, whole record), in its unit.
    sweep : dict
        A sweep run's order analysis rows (:func:`mvtest.reduce.sweeps.reduce_sweep`); empty
        for other kinds.
    """

    run_id: str
    fingerprint: str
    row: dict[str, Any]
    harmonics: list[dict[str, Any]] = field(default_factory=list)
    band_rms: list[dict[str, Any]] = field(default_factory=list)
    peaks: list[dict[str, Any]] = field(default_factory=list)
    spectra: dict[str, np.ndarray] = field(default_factory=dict)
    spectra_attrs: dict[str, Any] = field(default_factory=dict)
    record_rms: dict[str, float] = field(default_factory=dict)
    sweep: dict[str, Any] = field(default_factory=dict)

    def tables(self) -> dict[str, Any]:
        """The rows as one JSON-able dict (what the cache stores beside the arrays)."""
        out = {
            "row": self.row,
            "harmonics": self.harmonics,
            "band_rms": self.band_rms,
            "peaks": self.peaks,
            "record_rms": self.record_rms,
        }
        if self.sweep:
            out["sweep"] = self.sweep
        return out

    @classmethod
    def from_cache(
        cls,
        run_id: str,
        fingerprint: str,
        tables: Mapping[str, Any],
        spectra: dict[str, np.ndarray] | None = None,
        spectra_attrs: dict[str, Any] | None = None,
    ) -> RunResult:
        """Rebuild a result from what :meth:`tables` and the spectra key stored."""
        return cls(
            run_id,
            fingerprint,
            dict(tables["row"]),
            list(tables["harmonics"]),
            list(tables["band_rms"]),
            list(tables["peaks"]),
            spectra or {},
            spectra_attrs or {},
            dict(tables.get("record_rms", {})),
            dict(tables.get("sweep", {})),
        )


def choose_nperseg(fs_hz: float, n_samples: int, settings: ReduceSettings) -> int:
    """Welch segment length: ``settings.nperseg`` or the power of two nearest ``fs/resolution``.

    Capped at the record length (a record shorter than one segment is one segment).
    """
    if settings.nperseg is not None:
        n = int(settings.nperseg)
    else:
        n = 1 << max(3, round(math.log2(fs_hz / settings.resolution_hz)))
    return int(min(n, n_samples))


# ---------------------------------------------------------------------------------------------
# accumulation: the same object serves the in-memory path (one "chunk") and the streaming path
# ---------------------------------------------------------------------------------------------
class _RecordRms:
    """The rms about the mean of each row of a record fed block by block (Chan et al. merge).

    Each block's mean and centred sum of squares are computed two-pass within the block and
    merged with the running ones by the pairwise update
    ``M2 += M2_b + δ² n n_b / (n + n_b)``, ``δ = mean_b − mean``. Nothing is ever a raw sum of
    squares, so a large offset does not cancel digits (a one-pass ``Σx² − n x̄²`` loses
    ``log10(x̄² / σ²)`` of them), and one block (the in-memory path) is the exact two-pass
    ``sqrt(mean((x − x̄)²))``; any chunking gives the same value to rounding.
    """

    def __init__(self, n_rows: int):
        self.n = 0
        self.mean = np.zeros(n_rows)
        self.m2 = np.zeros(n_rows)

    def update(self, values: np.ndarray) -> None:
        """Add a block ``(n_rows, m)``."""
        x = np.asarray(values, dtype=float)
        nb = x.shape[1]
        if nb == 0:
            return
        mean_b = x.mean(axis=1)
        d = x - mean_b[:, None]  # once (the same floats as twice)
        m2_b = np.einsum("ij,ij->i", d, d)
        n = self.n + nb
        delta = mean_b - self.mean
        self.mean = self.mean + delta * (nb / n)
        self.m2 = self.m2 + m2_b + delta * delta * (self.n * nb / n)
        self.n = n

    def result(self) -> np.ndarray:
        """The rms about the mean of each row (population: divided by the sample count)."""
        if self.n == 0:
            return np.full(self.mean.shape, np.nan)
        return np.sqrt(np.maximum(self.m2, 0.0) / self.n)


class _Accumulator:
    """Welch spectra, record rms and moment-consistency sums of each unit group, by block.

    With ``mix`` (the loads' linear map, :func:`_linear_map`: streaming only) one Welch of the
    channels gives every quantity's spectrum (an acceleration's is its channel's, bit for bit;
    a load's is the combination of the channels' transforms, equal to rounding) and
    :meth:`update` is given the channels too.
    """

    def __init__(
        self,
        recipe: LoadRecipe,
        fs_hz: float,
        nperseg: int,
        s: ReduceSettings,
        mix: np.ndarray | None = None,
    ):
        self.recipe = recipe
        units = recipe.units()
        # One Welch accumulator per unit (a Spectrum carries one unit): forces, moments, accels.
        self.groups: dict[str, list[int]] = {}
        for i, q in enumerate(recipe.quantities):
            self.groups.setdefault(units[q], []).append(i)
        # a group of consecutive rows is passed as a slice (a view, not a copy of the block)
        self._take = {
            u: slice(r[0], r[-1] + 1) if r == list(range(r[0], r[-1] + 1)) else r
            for u, r in self.groups.items()
        }
        # the groups are updated in turn: one scratch workspace serves all their Welch blocks
        self.workspace = dsp_spec.WelchWorkspace()

        def welch(unit: str, m=None) -> dsp_spec.StreamingWelch:
            return dsp_spec.StreamingWelch(
                fs_hz,
                nperseg=nperseg,
                unit=unit,
                window=s.window,
                overlap=s.overlap,
                workspace=self.workspace,
                mix=m,
            )

        self.mixed = None if mix is None else welch("", mix)
        self.welch = {} if mix is not None else {u: welch(u) for u in self.groups}
        self._mixed_psd: dsp_spec.Spectrum | None = None
        self.consistency = dsp_loads.StreamingMomentConsistency()
        self.record = _RecordRms(len(recipe.quantities))

    def update(
        self, values: np.ndarray, m_axial: np.ndarray | None, channels: np.ndarray | None = None
    ) -> None:
        if self.mixed is not None:
            self.mixed.update(channels)
        else:
            for u, take in self._take.items():
                self.welch[u].update(values[take])
        self.record.update(values)
        if m_axial is not None:
            self.consistency.update(values[1], m_axial)

    def _psd(self, unit: str) -> dsp_spec.Spectrum:
        """The 2-D PSD of the unit group ``unit``."""
        if self.mixed is None:
            return self.welch[unit].result("psd")
        if self._mixed_psd is None:
            self._mixed_psd = self.mixed.result("psd")
        p = self._mixed_psd
        return dsp_spec.Spectrum(
            p.frequency_hz,
            p.values[self.groups[unit]],
            p.kind,
            density_unit(unit),
            p.window,
            p.nperseg,
            p.noverlap,
            p.fs_hz,
            p.enbw_hz,
            unit,
            p.n_segments,
            p.detrend,
        )

    def spectra(self) -> dict[str, dsp_spec.Spectrum]:
        """Quantity → PSD Spectrum (1-D values)."""
        out = {}
        for u, rows in self.groups.items():
            spec = self._psd(u)
            for j, i in enumerate(rows):
                out[self.recipe.quantities[i]] = _row(spec, j)
        return out

    def group_spectra(self) -> list[tuple[dsp_spec.Spectrum, list[str]]]:
        """Each unit group's 2-D PSD and its quantities (the rows), in :meth:`spectra` order."""
        return [
            (self._psd(u), [self.recipe.quantities[i] for i in rows])
            for u, rows in self.groups.items()
        ]

    def record_rms(self) -> dict[str, float]:
        """Quantity → the record's rms about its mean (time domain)."""
        return {
            q: float(v) for q, v in zip(self.recipe.quantities, self.record.result(), strict=True)
        }


def _row(spec: dsp_spec.Spectrum, j: int) -> dsp_spec.Spectrum:
    return dsp_spec.Spectrum(
        spec.frequency_hz,
        spec.values[j],
        spec.kind,
        spec.unit,
        spec.window,
        spec.nperseg,
        spec.noverlap,
        spec.fs_hz,
        spec.enbw_hz,
        spec.signal_unit,
        spec.n_segments,
        spec.detrend,
    )


# ---------------------------------------------------------------------------------------------
def reduce_run(
    store: Any,
    run_id: str,
    settings: ReduceSettings,
    rig: Mapping[str, Any] | None = None,
    *,
    chunk_samples: int | None = None,
    fingerprint: str | None = None,
) -> RunResult:
    """Reduce one stored run.

    Parameters
    ----------
    store : mvtest.io.store.Store
        Open store (read mode is enough).
    run_id : str
        The run.
    settings : ReduceSettings
        What to compute.
    rig : mapping, optional
        ``store.campaign()["rig"]``; read from the store when omitted.
    chunk_samples : int, optional
        Read the run in blocks of this many samples (bounded memory: streaming Welch and
        streaming harmonic sums). ``None``: read the whole run at once.
    fingerprint : str, optional
        The run's store fingerprint when the caller has it already (saves a file open).

    Returns
    -------
    RunResult

    Raises
    ------
    ReduceError
        The run cannot be reduced (missing channels or rig keys, too short, no spin peak …);
        the message names the run.
    """
    in_memory = chunk_samples is None
    run = store.read_run(run_id) if in_memory else None
    info = (
        _info_from_run(run, store, run_id, fingerprint)
        if run is not None
        else store.run_info(run_id)
    )
    if rig is None:
        rig = store.campaign().get("rig", {})
    names = [c["name"] for c in info["channels"]]
    recipe = make_recipe(run_id, info["system"], info["plane"], names, rig, settings.inertia)
    fs = float(info["fs_hz"])
    n = int(info["n_samples"])
    nperseg = choose_nperseg(fs, n, settings)
    if n < 2 * nperseg and n < 8:
        raise ReduceError(f"run {run_id}: only {n} samples, too short to reduce")
    has_tacho = TACHO in names
    is_spin = info["kind"] == "spin" and float(info["speed_rpm"]) > 0
    try:
        if chunk_samples is None or chunk_samples >= n:
            core = _reduce_in_memory(
                run or store.read_run(run_id),
                run_id,
                recipe,
                fs,
                nperseg,
                settings,
                info,
                has_tacho,
                is_spin,
            )
        else:
            core = _reduce_streaming(
                store,
                run_id,
                recipe,
                fs,
                nperseg,
                settings,
                info,
                has_tacho,
                is_spin,
                int(chunk_samples),
            )
    except ReduceError as exc:
        if str(exc).startswith(f"run {run_id}"):
            raise
        raise ReduceError(f"run {run_id}: {exc}") from None
    res = _assemble(run_id, info, recipe, settings, nperseg, *core)
    if info["kind"] == "sweep":  # issue 12: order analysis (mvtest.reduce.sweeps)
        from mvtest.reduce import sweeps

        sweeps.attach(
            res, run, rig, settings, store=store, run_id=run_id, chunk_samples=chunk_samples
        )
    return res


def _line_setup(fs: float, n: int, spin_hz: float, s: ReduceSettings, run_id: str):
    """Orders below Nyquist, the noise band and the noise Welch's segment and overlap.

    The same for both paths. The default noise band is half the spin (it stays between
    neighbouring half-orders), and the noise Welch (:func:`mvtest.dsp.harmonics.noise_welch_plan`)
    gives >= 40 bins across it, capped at the record, without overlap on a long record. On a
    slow or short run the lines' excluded main lobes (``NOISE_EXCLUDE_BINS`` each side) can
    cover that whole band, so it is widened (×1.5 at a time) until every line keeps at least
    10 noise bins. A band given in the settings is used as is.
    """
    orders = tuple(o for o in s.orders if o * spin_hz < 0.45 * fs)
    if not orders:
        raise ReduceError(f"run {run_id}: spin {spin_hz:.4g} Hz is too close to Nyquist")
    excl = getattr(dsp_harm, "NOISE_EXCLUDE_BINS", 6)
    freqs = np.array(orders) * spin_hz
    band = spin_hz / 2.0 if s.noise_band_hz is None else float(s.noise_band_hz)
    bins = None  # (nperseg, distances, free of exclusions): the same while nperseg is
    for _ in range(16):
        noise_nperseg, noise_overlap = dsp_harm.noise_welch_plan(fs, band, n)
        if s.noise_band_hz is not None:
            break
        if bins is None or bins[0] != noise_nperseg:  # a short record's is capped at it
            df = fs / noise_nperseg
            f = np.arange(noise_nperseg // 2 + 1) * df
            dist = np.abs(f[:, None] - freqs)  # (bins, lines)
            excluded = (f < 2.0 * df) | np.any(dist <= excl * df, axis=1)
            bins = (noise_nperseg, dist, ~excluded[:, None])
        dist, kept = bins[1], bins[2]
        free = np.count_nonzero((dist <= band / 2.0) & kept, axis=0)
        if int(free.min()) >= 10 or band > fs / 4:
            break
        band *= 1.5
    return orders, band, noise_nperseg, noise_overlap


def _harmonics_by_quantity(res: list[Any], recipe: LoadRecipe) -> dict[str, list[Any]]:
    """Split 2-D Harmonic results (arrays over quantities) into per-quantity lists."""
    out: dict[str, list[Any]] = {q: [] for q in recipe.quantities}
    for h in res:
        # each field's values as Python floats at once (float(a[i]) each, the same values)
        cols = zip(
            np.asarray(h.amplitude, dtype=float).tolist(),
            np.asarray(h.phase_deg, dtype=float).tolist(),
            np.asarray(h.snr_db, dtype=float).tolist(),
            np.asarray(h.noise_amplitude, dtype=float).tolist(),
            strict=True,
        )
        for q, (amp, phase, snr, noise) in zip(recipe.quantities, cols, strict=True):
            out[q].append(_HarmonicRow(h.order, h.frequency_hz, amp, phase, snr, noise))
    return out


class _HarmonicRow(NamedTuple):
    """One line of one quantity (a tuple: ~36 are made per run)."""

    order: float
    frequency_hz: float
    amplitude: float
    phase_deg: float
    snr_db: float
    noise_amplitude: float


def _info_from_run(run: Any, store: Any, run_id: str, fingerprint: str | None) -> dict:
    """The run_info fields reduce needs, from an already loaded Run (one file open less)."""
    m = run.meta
    return {
        "run_id": run_id,
        "kind": m.kind,
        "system": m.system,
        "speed_rpm": m.speed_rpm,
        "plane": m.plane,
        "configuration": m.configuration,
        "added_mass_kg": m.added_mass_kg,
        "added_mass_radius_m": m.added_mass_radius_m,
        "repeat": m.repeat,
        "fs_hz": run.fs_hz,
        "n_samples": run.n_samples,
        "channels": [{"name": c.name} for c in run.channels],
        "warnings": list(run.warnings),
        "fingerprint": fingerprint if fingerprint is not None else store.fingerprint(run_id),
    }


def _reduce_in_memory(run, run_id, recipe, fs, nperseg, settings, info, has_tacho, is_spin):
    block = np.vstack([run.channel(c) for c in recipe.channels])
    values, m_axial = recipe.apply(block)
    acc = _Accumulator(recipe, fs, nperseg, settings)
    acc.update(values, m_axial)
    acc.workspace.release()  # one update: its scratch memory is not needed again
    spin_hz, t_ref, spin_method = float("nan"), None, ""
    spin_sigma, extra_hz = float("nan"), ()
    harmonics: dict[str, list[Any]] = {}
    warnings: list[str] = []
    if is_spin:
        nominal = float(info["speed_rpm"]) / 60.0
        if has_tacho:
            tacho = run.channel(TACHO)
            try:
                ref = dsp_harm.tacho_reference(tacho, fs)
                spin_hz, t_ref = ref.spin_hz, float(ref.pulse_times_s[0])
                spin_sigma, spin_method = ref.sigma_hz, "tacho"
            except ReduceError as exc:
                warnings.append(f"tacho unusable ({exc}); spin measured from the spectrum")
        if not spin_method:
            # the spin from the raw channels (accelerations, Kistler forces): never from loads,
            # whose rig geometry may be a placeholder
            try:
                est = dsp_spin.StreamingSpin(
                    fs, block.shape[1], nominal, settings.orders, search=settings.search_fraction
                )
                est.update(block)
                spin = est.result()
                spin_hz, spin_sigma, extra_hz = spin.spin_hz, spin.sigma_hz, spin.extra_lines_hz
                spin_method = "spectrum"
            except ReduceError as exc:
                warnings.append(f"spin not measurable ({exc}); lines taken at the nominal speed")
                spin_hz, spin_method = nominal, "nominal"
        if spin_method:
            try:
                orders, band, nn, n_ov = _line_setup(fs, values.shape[1], spin_hz, settings, run_id)
                res = dsp_harm.harmonic_amplitudes(
                    values,
                    fs,
                    spin_hz,
                    orders,
                    reference_time_s=t_ref,
                    noise_band_hz=band,
                    noise_nperseg=nn,
                    noise_overlap=n_ov,
                    extra_hz=extra_hz,
                )
                harmonics = _harmonics_by_quantity(res, recipe)
            except ReduceError as exc:
                warnings.append(f"no harmonics ({exc})")
    spin = (spin_hz, spin_sigma, spin_method)
    return acc, spin, t_ref is not None, harmonics, warnings


def _reduce_streaming(
    store, run_id, recipe, fs, nperseg, settings, info, has_tacho, is_spin, chunk
):
    n = int(info["n_samples"])
    use_tacho = has_tacho and is_spin
    channels = list(recipe.channels) + ([TACHO] if use_tacho else [])
    # the loads' linear map, checked on the record's first samples: the passes then transform
    # and fit the channels (fewer rows than the quantities) and combine
    heads = store.iter_chunks(run_id, min(chunk, 4096), list(recipe.channels))
    try:
        _start, head = next(heads)
    finally:
        heads.close()  # one block read: the file closes now
    mix = _linear_map(recipe, head, recipe.apply(head)[0])
    acc = _Accumulator(recipe, fs, nperseg, settings, mix)
    nominal = float(info["speed_rpm"]) / 60.0
    zoom = None
    zoom_error = ""
    if is_spin and not use_tacho:
        zoom, zoom_error = _spin_estimate(fs, n, nominal, settings)
    t_lo, t_hi = np.inf, -np.inf
    # pass 1: spectra, the tacho's range (for its threshold) or the spin zoom sums
    for _first, block in store.iter_chunks(run_id, chunk, channels):
        values, m_axial = recipe.apply(block[: len(recipe.channels)])
        acc.update(values, m_axial, block[: len(recipe.channels)])
        if use_tacho:
            t_lo, t_hi = min(t_lo, float(block[-1].min())), max(t_hi, float(block[-1].max()))
        elif zoom is not None:
            zoom.update(block[: len(recipe.channels)])
    spin_hz, t_ref, spin_method = float("nan"), None, ""
    spin_sigma, extra_hz = float("nan"), ()
    harmonics: dict[str, list[Any]] = {}
    warnings: list[str] = []
    if not is_spin:
        return acc, (spin_hz, spin_sigma, spin_method), False, harmonics, warnings
    if use_tacho:
        # pass 2: tacho pulse times (one float per revolution)
        try:
            ref = _streaming_tacho(store, run_id, chunk, fs, t_lo, t_hi)
            spin_hz, t_ref = ref.spin_hz, float(ref.pulse_times_s[0])
            spin_sigma, spin_method = ref.sigma_hz, "tacho"
        except ReduceError as exc:
            warnings.append(
                f"tacho unusable ({_strip(exc, run_id)}); spin measured from the spectrum"
            )
            zoom, zoom_error = _zoom_pass(store, run_id, chunk, recipe, fs, n, nominal, settings)
    if not spin_method and zoom is not None:
        try:
            spin = zoom.result()
            spin_hz, spin_sigma, extra_hz = spin.spin_hz, spin.sigma_hz, spin.extra_lines_hz
            spin_method = "spectrum"
        except ReduceError as exc:
            zoom_error = str(exc)
    if not spin_method:
        if not zoom_error:
            zoom_error = "spin search band does not fit the record"
        warnings.append(f"spin not measurable ({zoom_error}); lines taken at the nominal speed")
        spin_hz, spin_method = nominal, "nominal"
    # pass 3: harmonic least-squares sums at the exact line frequencies
    try:
        orders, band, noise_nperseg, noise_overlap = _line_setup(fs, n, spin_hz, settings, run_id)
        # the same least-squares sums with the design from rotated phasors (long records)
        sh = dsp_stream.PhasorHarmonics(
            fs,
            spin_hz,
            orders,
            reference_time_s=t_ref,
            noise_band_hz=band,
            noise_nperseg=noise_nperseg,
            noise_overlap=noise_overlap,
            extra_hz=extra_hz,
            welch_workspace=acc.workspace,  # pass 1 is over: its scratch memory serves again
            mix=mix,
        )
        for _first, block in store.iter_chunks(run_id, chunk, list(recipe.channels)):
            # with the loads' linear map, the channels themselves (fewer rows than the
            # quantities: the sums and the noise FFTs of a load are combinations of theirs)
            sh.update(block if mix is not None else recipe.apply(block)[0])
        harmonics = _harmonics_by_quantity(sh.result(), recipe)
    except ReduceError as exc:
        warnings.append(f"no harmonics ({_strip(exc, run_id)})")
    spin = (spin_hz, spin_sigma, spin_method)
    return acc, spin, t_ref is not None, harmonics, warnings


def _linear_map(recipe: LoadRecipe, block: np.ndarray, values: np.ndarray) -> np.ndarray | None:
    """The matrix L with ``recipe.apply(x)[0] == L @ x``, where it pays (else None).

    The loads are linear in the channels (Eqs. 20, 28), so L is the recipe applied to the
    identity; it is used only when the channels are fewer than the quantities (seismic: four
    accelerations, six quantities), and only after checking it on the first block (to 1e-12
    of the block's largest value: rounding) — a recipe that were not linear keeps the direct
    path.
    """
    nch = block.shape[0]
    if nch >= values.shape[0]:
        return None
    mat = np.asarray(recipe.apply(np.eye(nch))[0], dtype=float)
    probe = block[:, : min(block.shape[1], 4096)]
    ref = values[:, : probe.shape[1]]
    scale = max(float(np.max(np.abs(ref))), 1e-300)
    if mat.shape != (values.shape[0], nch) or not np.allclose(
        mat @ probe, ref, rtol=0.0, atol=1e-12 * scale
    ):
        return None
    return mat


def _strip(exc: Exception, run_id: str) -> str:
    msg = str(exc)
    prefix = f"run {run_id}: "
    return msg[len(prefix) :] if msg.startswith(prefix) else msg


def _spin_estimate(fs, n, nominal, settings):
    """The dsp streaming spin estimate for a record of n samples, or (None, why not)."""
    try:
        est = dsp_spin.StreamingSpin(
            fs, n, nominal, settings.orders, search=settings.search_fraction
        )
        return est, ""
    except ReduceError as exc:
        return None, str(exc)


def _zoom_pass(store, run_id, chunk, recipe, fs, n, nominal, settings):
    zoom, why = _spin_estimate(fs, n, nominal, settings)
    if zoom is None:
        return None, why
    for _first, block in store.iter_chunks(run_id, chunk, list(recipe.channels)):
        zoom.update(block)
    return zoom, ""


def _streaming_tacho(store, run_id, chunk, fs, lo_v, hi_v) -> dsp_harm.TachoReference:
    """Tacho pulses over chunks with the in-memory kernel's levels (from pass 1's range)."""
    if not hi_v > lo_v:
        raise ReduceError(f"run {run_id}: tacho channel is constant: no once-per-rev pulses")
    thr = 0.5 * (lo_v + hi_v)
    det = dsp_harm.StreamingTacho(fs, thr, thr - 0.2 * (hi_v - lo_v))
    for _first, block in store.iter_chunks(run_id, chunk, [TACHO]):
        det.update(block[0])
    return det.result()


# ---------------------------------------------------------------------------------------------
def _assemble(
    run_id,
    info,
    recipe: LoadRecipe,
    settings: ReduceSettings,
    nperseg: int,
    acc: _Accumulator,
    spin: tuple[float, float, str],
    tacho_ref: bool,
    harmonics: Mapping[str, list[Any]],
    extra_warnings: list[str],
) -> RunResult:
    spin_hz, spin_sigma, spin_method = spin
    units = recipe.units()
    # each unit group's quantities at once (2-D spectra, one Welch result per group): the
    # amplitude, cumulative and band rms are the dsp.spectra formulas applied to the 2-D
    # array directly (the same floating-point operations as Spectrum.amplitude,
    # cumulative_rms, rms and band_rms, row by row), without a Spectrum object per quantity
    # and kind: those constructions (a copy and a check each) were most of this function
    groups = acc.group_spectra()
    first = groups[0][0]
    df = first.resolution_hz
    arrays: dict[str, np.ndarray] = {"frequency_hz": np.asarray(first.frequency_hz)}
    rms_by_q: dict[str, float] = {}  # the PSD integral 0–fs/2 (band "all")
    record_rms = acc.record_rms()
    band_rows: list[dict[str, Any]] = []
    nyq = first.fs_hz / 2.0
    bands = {name: (lo, min(hi, nyq)) for name, lo, hi in settings.bands if lo < nyq}
    weights = {
        name: dsp_spec._band_weights(first, *dsp_spec._check_band(name, band, nyq))
        for name, band in bands.items()
    }
    edge = first._edge_mask()
    meta_cols = {
        "run_id": run_id,
        "configuration": info["configuration"],
        "speed_rpm": float(info["speed_rpm"]),
    }
    per_q: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray, float, dict[str, float]]] = {}
    psd_units: dict[str, str] = {}
    for spec, qs in groups:
        vals2 = np.atleast_2d(spec.values)
        power = vals2 * spec.enbw_hz
        amp2 = np.sqrt(np.where(edge, power, 2.0 * power))
        cum2 = np.sqrt(np.cumsum(vals2, axis=-1) * df)
        rms2 = np.sqrt(np.sum(vals2, axis=-1) * df).tolist()
        band2 = {k: np.sqrt(np.sum(vals2 * w, axis=-1) * df).tolist() for k, w in weights.items()}
        for j, q in enumerate(qs):
            per_q[q] = (
                vals2[j],
                amp2[j],
                cum2[j],
                rms2[j],
                {k: v[j] for k, v in band2.items()},
            )
            psd_units[q] = spec.unit
    for q, (values, amp, cum, q_rms, q_bands) in per_q.items():  # the groups' order
        arrays[f"psd_{q}"] = values
        arrays[f"amplitude_{q}"] = amp
        arrays[f"cumrms_{q}"] = cum
        rms_by_q[q] = q_rms
        plane = PLANE_OF.get(q, recipe.plane)
        band_rows.append(
            {
                **meta_cols,
                "plane": plane,
                "quantity": q,
                "band": "all",
                "band_lo_hz": 0.0,
                "band_hi_hz": nyq,
                "rms": q_rms,
                "unit": units[q],
            }
        )
        for name, value in q_bands.items():
            lo, hi = bands[name]
            band_rows.append(
                {
                    **meta_cols,
                    "plane": plane,
                    "quantity": q,
                    "band": name,
                    "band_lo_hz": lo,
                    "band_hi_hz": hi,
                    "rms": value,
                    "unit": units[q],
                }
            )
    spectra_attrs = {
        "kind": "psd",
        "window": first.window,
        "nperseg": first.nperseg,
        "noverlap": first.noverlap,
        "enbw_hz": first.enbw_hz,
        "fs_hz": first.fs_hz,
        "resolution_hz": first.resolution_hz,
        "n_segments": first.n_segments,
        "detrend": first.detrend,
        "units": units,
        "psd_units": psd_units,
        "load_method": recipe.method,
        "run_id": run_id,
    }
    warnings = list(info.get("warnings", [])) + list(extra_warnings)
    consistency = acc.consistency.result()
    harm_rows: list[dict[str, Any]] = []
    for q, hs in harmonics.items():
        for h in hs:
            harm_rows.append(
                {
                    "run_id": run_id,
                    "system": info["system"],
                    "configuration": info["configuration"],
                    "plane": PLANE_OF.get(q, recipe.plane),
                    "speed_rpm": float(info["speed_rpm"]),
                    "spin_hz": spin_hz,
                    "order": float(h.order),
                    "frequency_hz": float(h.frequency_hz),
                    "quantity": q,
                    "amplitude": float(h.amplitude),
                    "unit": units[q],
                    "phase_deg": float(h.phase_deg),
                    "snr_db": float(h.snr_db),
                    "noise_amplitude": float(h.noise_amplitude),
                    "phase_ref": "tacho" if tacho_ref else "first-sample",
                    "added_mass_kg": float(info["added_mass_kg"]),
                    "repeat": int(info["repeat"]),
                    "kind": info["kind"],
                    "load_method": recipe.method,
                }
            )
    if math.isfinite(spin_hz) and float(info["speed_rpm"]) > 0:
        nominal = float(info["speed_rpm"]) / 60.0
        if abs(spin_hz - nominal) > settings.search_fraction * nominal:
            warnings.append(
                f"measured spin {spin_hz:.3f} Hz is more than {settings.search_fraction:.0%} "
                f"from the nominal {nominal:.3f} Hz"
            )
    row = {
        "run_id": run_id,
        "kind": info["kind"],
        "system": info["system"],
        "configuration": info["configuration"],
        "plane": recipe.plane,
        "speed_rpm": float(info["speed_rpm"]),
        "spin_hz": spin_hz,
        "fs_hz": float(info["fs_hz"]),
        "duration_s": float(info["n_samples"]) / float(info["fs_hz"]),
        # the record's rms (mean removed); the PSD integral (rms_psd_*) is another estimate
        # (uneven Hann weighting of the record, per-segment detrend): 0.05-2 % off on 4 s runs
        "rms_N": record_rms[recipe.force],
        "rms_Nm": record_rms[recipe.moment],
        "added_mass_kg": float(info["added_mass_kg"]),
        "repeat": int(info["repeat"]),
        "load_method": recipe.method,
        "moment_consistency": consistency,
        "warnings": ";".join(warnings),
        "spin_method": spin_method,
        "force_quantity": recipe.force,
        "moment_quantity": recipe.moment,
        "added_mass_radius_m": float(info.get("added_mass_radius_m", 0.0)),
        "n_samples": int(info["n_samples"]),
        "spin_sigma_hz": float(spin_sigma),
        "rms_psd_N": rms_by_q[recipe.force],
        "rms_psd_Nm": rms_by_q[recipe.moment],
        "moment_consistency_note": recipe.consistency_note,
    }
    peaks = []
    for q in (q for q in recipe.quantities if q in _PEAK_QUANTITIES):
        peaks.extend(_spectral_peaks(run_id, q, per_q[q][0], df, settings, per_q[q][1]))
    return RunResult(
        run_id,
        str(info.get("fingerprint", "")),
        row,
        harm_rows,
        band_rows,
        peaks,
        arrays,
        spectra_attrs,
        record_rms,
    )


def _spectral_peaks(
    run_id: str,
    q: str,
    psd: np.ndarray,
    df: float,
    s: ReduceSettings,
    amplitude: np.ndarray,
) -> list[dict[str, Any]]:
    """Peaks of a PSD standing ``campbell_snr_db`` above the broad floor: Campbell test points.

    The PSD is first smoothed over 5 bins (a Welch PSD of a few segments scatters by ±50 % per
    bin, which would split one damped mode into many peaks); the floor is a running median over
    129 bins (wide enough that a damped mode's hump does not raise it); peaks closer than 4 Hz
    to a stronger one are dropped; the frequency is refined by a parabola through the smoothed
    log-PSD at the peak and its neighbours.
    """
    p = np.asarray(psd, dtype=float)
    if p.size < 16:
        return []
    sm = np.convolve(dsp_num.edge_padded(p, 2), np.ones(5) / 5.0, mode="valid")
    idx = dsp_num.peaks_with_distance(sm, max(1, int(round(4.0 / df))))
    idx = idx[(idx >= 2) & (idx < p.size - 1)]
    # the floor is only ever read at the peaks: the running median there alone (same values)
    floor_at = dsp_num.running_median_at(sm, min(129, 2 * (p.size // 2) - 1), idx)
    ratio = np.zeros(p.size)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio[idx] = np.where(floor_at > 0, sm[idx] / floor_at, 0.0)
    idx = idx[ratio[idx] >= 10.0 ** (s.campbell_snr_db / 10)]
    if idx.size == 0:
        return []
    idx = idx[np.argsort(ratio[idx])[::-1][: s.campbell_max_peaks]]
    amp = amplitude
    out = []
    for k in sorted(idx):
        y0, y1, y2 = np.log(np.maximum(sm[k - 1 : k + 2], 1e-300))
        den = y0 - 2.0 * y1 + y2
        delta = 0.5 * (y0 - y2) / den if den < 0 else 0.0
        out.append(
            {
                "run_id": run_id,
                "quantity": q,
                "frequency_hz": float((k + delta) * df),
                "amplitude": float(amp[k]),
                "snr_db": float(10.0 * np.log10(ratio[k])),
            }
        )
    return out


__all__ = ["RunResult", "reduce_run", "choose_nperseg", "MvtestError"]
