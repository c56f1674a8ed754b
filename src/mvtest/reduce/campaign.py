"""Campaign-level tables from the per-run results (cheap: no samples are read here).

Grouping rules (docs/reduced.md):

* A **ladder** is the set of spin runs of one (system, configuration, added_mass_kg). Its
  quantities carry their plane: ``Fx``/``My`` are the xz plane, ``Fy``/``Mx`` the yz plane (a
  seismic xz run gives Fx/My, a yz run Fy/Mx, a Kistler run all of them).
* A ladder whose median speed step is at most ``detect_max_step_rpm`` is a **detection sweep**
  (the paper's 10 rpm sweep, Fig. 9): it gives ``min_detectable.csv`` and nothing else.
  The other ladders give critical speeds and orbits; per (system, configuration) the
  non-detection ladder with the most speeds is the **main** ladder, which gives the cascades,
  the empirical harmonic model and the flexible-vs-rigid comparison.
* Repeats at one nominal speed are averaged: amplitudes as the mean of the complex amplitudes
  when every repeat is tacho-referenced (phases share an origin), else as the mean magnitude;
  spectra by averaging power.
"""

from __future__ import annotations

import math
from array import array
from collections import defaultdict
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mvtest.dsp import campaign as dsp_camp
from mvtest.dsp import spectra as dsp_spec
from mvtest.dsp._common import DspError
from mvtest.errors import ReduceError
from mvtest.reduce import sweeps
from mvtest.reduce.loads import PLANE_OF, UNITS
from mvtest.reduce.per_run import RunResult, choose_nperseg
from mvtest.reduce.settings import ReduceSettings
from mvtest.reduce.spill import RowStream
from mvtest.units import rpm_to_rad_s

FORCES = ("Fx", "Fy")
CASCADE_QUANTITIES = ("Fx", "Fy", "Fz", "Mx", "My", "Mz")


def plane_of(q: str, run_plane: str = "") -> str:
    """The plane of a quantity (``Fz``/``Mz``/accelerations: the run's plane)."""
    return PLANE_OF.get(q, run_plane)


#: The model modes a test load's peaks can belong to: the axial force sees the axial mode, the
#: lateral loads the lateral (whirl) modes; ``Mz`` and accelerations none.
MODE_KIND_OF: dict[str, str] = {
    "Fz": "axial",
    "Fx": "lateral",
    "Fy": "lateral",
    "Mx": "lateral",
    "My": "lateral",
}


def mode_kind(q: str) -> str | None:
    """``"axial"``, ``"lateral"`` or None: which model modes a peak of quantity ``q`` may match."""
    return MODE_KIND_OF.get(str(q))


def key_segment(text: str) -> str:
    """A result-key segment for a free label (empty → ``none``; odd characters → ``_``)."""
    out = "".join(c if (c.isalnum() or c in "_.=+@,-") else "_" for c in str(text))
    if not out or out[0] in ".-":
        out = "none" if not out else "_" + out
    return out


@dataclass
class CampaignTables:
    """The campaign-level tables (lists of rows) and arrays (result key → (arrays, attrs))."""

    tables: dict[str, list[dict[str, Any]]] = field(default_factory=dict)
    arrays: dict[str, tuple[dict[str, np.ndarray], dict[str, Any]]] = field(default_factory=dict)


@dataclass
class _Ladder:
    system: str
    configuration: str
    added_mass_kg: float
    speeds: list[float]
    detection: bool = False
    main: bool = False

    @property
    def step_rpm(self) -> float:
        s = np.unique(self.speeds)
        return float(np.median(np.diff(s))) if s.size > 1 else math.nan


def _ladders(results: Sequence[RunResult], s: ReduceSettings) -> dict[tuple, _Ladder]:
    out: dict[tuple, _Ladder] = {}
    for r in results:
        row = r.row
        if row["kind"] != "spin" or not row["speed_rpm"] > 0:
            continue
        key = (row["system"], row["configuration"], float(row["added_mass_kg"]))
        lad = out.setdefault(key, _Ladder(*key, []))
        lad.speeds.append(float(row["speed_rpm"]))
    best: dict[tuple, _Ladder] = {}
    for lad in out.values():
        lad.detection = bool(lad.step_rpm <= s.detect_max_step_rpm)
        if lad.detection:
            continue
        k = (lad.system, lad.configuration)
        if k not in best or len(set(lad.speeds)) > len(set(best[k].speeds)):
            best[k] = lad
    for lad in best.values():
        lad.main = True
    return out


def _ladder_key(row: Mapping[str, Any]) -> tuple:
    return (row["system"], row["configuration"], float(row["added_mass_kg"]))


@dataclass
class _Line:
    """Averaged line of one (ladder, quantity, order) at one nominal speed."""

    speed_rpm: float
    spin_hz: float
    amplitude: float
    complex_amplitude: complex
    noise_amplitude: float
    snr_db: float
    tacho: bool
    n: int
    frequency_hz: float = math.nan
    run_ids: tuple[str, ...] = ()


def _lines(results: Sequence[RunResult]) -> _Lines:
    """(ladder key, quantity, order) → {speed_rpm: averaged line} (a lazy mapping)."""
    return _Lines(results)


#: The numbers of a harmonics row a line is averaged from, in the order :class:`_Lines` packs
#: them (then the tacho flag and the run's index).
_LINE_FIELDS = (
    "speed_rpm",
    "amplitude",
    "phase_deg",
    "noise_amplitude",
    "snr_db",
    "spin_hz",
    "frequency_hz",
)
_LINE_WIDTH = len(_LINE_FIELDS) + 2


class _Lines(Mapping):
    """The averaged lines of every (ladder key, quantity, order), made when asked for.

    The harmonics rows of every run are read once and packed, 9 float64 per row (about 70
    bytes against the ~1 KiB of the row's dict), per key; a key's ``{speed_rpm: _Line}`` is
    made from them on each ``lines[key]`` and not kept, so the campaign's memory does not grow
    by a line object per harmonic. Only the lateral loads' lines (:data:`PLANE_OF`) are kept:
    the only ones the campaign tables use. The lines are the numbers the rows give (the same
    arithmetic on the same floats as averaging the rows themselves).
    """

    def __init__(self, results: Iterable[RunResult]):
        self._ids: dict[str, int] = {}
        self._acc: dict[tuple, array] = {}
        for r in results:
            for h in r.harmonics:
                q = h["quantity"]
                if q not in PLANE_OF:
                    continue
                k = (_ladder_key(h), q, float(h["order"]))
                a = self._acc.get(k)
                if a is None:
                    a = self._acc[k] = array("d")
                a.extend([float(h.get(f, math.nan)) for f in _LINE_FIELDS])
                a.append(1.0 if h.get("phase_ref") == "tacho" else 0.0)
                a.append(float(self._ids.setdefault(h["run_id"], len(self._ids))))
        self._run_ids = list(self._ids)

    def __len__(self) -> int:
        return len(self._acc)

    def __iter__(self):
        return iter(self._acc)

    def __contains__(self, key: object) -> bool:
        return key in self._acc

    def __getitem__(self, key: tuple) -> dict[float, _Line]:
        a = self._acc[key]
        by_speed: dict[float, list[dict]] = defaultdict(list)
        w = _LINE_WIDTH
        for i in range(0, len(a), w):
            v = a[i : i + w]
            h = dict(zip(_LINE_FIELDS, v, strict=False))
            h["phase_ref"] = "tacho" if v[7] else ""
            h["run_id"] = self._run_ids[int(v[8])]
            by_speed[v[0]].append(h)
        return {sp: _line(sp, hs) for sp, hs in sorted(by_speed.items())}


def _line(sp: float, hs: list[Mapping[str, Any]]) -> _Line:
    """The averaged line at speed ``sp`` of its harmonics rows ``hs`` (repeats)."""
    if len(hs) == 1:
        return _single_line(sp, hs[0])
    z = np.array([h["amplitude"] * np.exp(1j * np.deg2rad(h["phase_deg"])) for h in hs])
    tacho = all(h.get("phase_ref") == "tacho" for h in hs)
    amp = float(abs(z.mean())) if tacho else float(np.mean(np.abs(z)))
    zc = complex(z.mean()) if tacho else complex(z[0])
    noise = float(np.sqrt(np.mean([h.get("noise_amplitude", math.nan) ** 2 for h in hs])))
    noise /= math.sqrt(len(hs)) if tacho else 1.0  # coherent averaging lowers the noise
    snr = (
        20.0 * math.log10(amp / noise)
        if noise > 0 and amp > 0
        else (float(np.mean([h["snr_db"] for h in hs])))
    )
    return _Line(
        sp,
        float(np.mean([h["spin_hz"] for h in hs])),
        amp,
        zc,
        noise,
        snr,
        tacho,
        len(hs),
        float(np.mean([h["frequency_hz"] for h in hs])),
        tuple(h["run_id"] for h in hs),
    )


def _single_line(sp: float, h: Mapping[str, Any]) -> _Line:
    """:func:`_lines` for one run at a speed (most of them), without its reductions.

    The same numbers: a mean of one value is that value; the modulus is taken as there (an
    array's ``np.abs`` for the first-sample phase, a scalar's for the tacho one: numpy's SIMD
    and scalar complex moduli may differ in the last bit).
    """
    z0 = h["amplitude"] * np.exp(1j * np.deg2rad(h["phase_deg"]))  # a numpy complex scalar
    tacho = h.get("phase_ref") == "tacho"
    # the mean of one value is that value exactly (numpy's reduce starts from it, then / 1);
    # sqrt is correctly rounded in math and numpy alike
    amp = float(abs(z0)) if tacho else float(np.abs(np.array([z0]))[0])
    noise = math.sqrt(h.get("noise_amplitude", math.nan) ** 2)
    snr = 20.0 * math.log10(amp / noise) if noise > 0 and amp > 0 else float(h["snr_db"])
    return _Line(
        sp,
        float(h["spin_hz"]),
        amp,
        complex(z0),
        noise,
        snr,
        tacho,
        1,
        float(h["frequency_hz"]),
        (h["run_id"],),
    )


# ---------------------------------------------------------------------------------------------
def critical_speeds(lines, ladders) -> list[dict[str, Any]]:
    """``critical_speeds.csv`` rows: peak of the 1× line against speed, per ladder and quantity.

    The critical speed is the peak of a single-mode imbalance response fitted to the 1× amplitude
    around the sampled peak (:func:`mvtest.dsp.campaign.critical_speed_from_fit`), ± its 1σ
    from the lines' noise; the abscissa is each speed's measured spin (``60 × spin_hz``, the
    nominal speed where none), so a spin a few rpm off nominal does not move the peak.
    """
    rows = []
    for lk, q, order in sorted(lines, key=str):  # a key's lines made only when used
        lad = ladders.get(lk)
        if order != 1.0 or q not in PLANE_OF or lad is None or lad.detection:
            continue
        by_speed = lines[(lk, q, order)]
        sp = np.array(sorted(by_speed))
        ls = [by_speed[v] for v in sp]
        amp = np.array([ln.amplitude for ln in ls])
        spin = np.array([ln.spin_hz * 60.0 for ln in ls])
        spin = np.where(np.isfinite(spin) & (spin > 0), spin, sp)
        # noise of each averaged point's amplitude: a coherent mean has it already; a mean of
        # n magnitudes averages n independent noises
        noise = np.array([ln.noise_amplitude / (1.0 if ln.tacho else math.sqrt(ln.n)) for ln in ls])
        extra: dict[str, Any] = {}
        try:
            dsp_camp.critical_speed_from_peak(sp, amp)  # no peak inside: say so in nominal rpm
            fit = dsp_camp.critical_speed_from_fit(spin, amp, noise)
            crit, peak, method, sigma = fit.speed, fit.amplitude, fit.method, fit.speed_sigma
            k = int(np.argmax(amp))
            step = float((sp[k + 1] - sp[k - 1]) / 2.0)
            extra = {
                "natural_speed_rpm": fit.natural_speed,
                "natural_speed_sigma_rpm": fit.natural_speed_sigma,
                "damping_ratio": fit.damping_ratio,
                "damping_ratio_sigma": fit.damping_ratio_sigma,
                "fit_chi2_per_dof": fit.chi2_per_dof,
                "fit_n_speeds": fit.n_points,
                "fit_note": fit.note,
            }
        except DspError as exc:
            crit, peak, step = math.nan, float(np.max(amp)) if amp.size else math.nan, math.nan
            method, sigma = f"none: {exc}", math.nan
        rows.append(
            {
                "configuration": lk[1],
                "plane": PLANE_OF[q],
                "system": lk[0],
                "quantity": q,
                "critical_speed_rpm": crit,
                "peak_amplitude": peak,
                "unit": UNITS[q],
                "speed_step_rpm": step if math.isfinite(step) else lad.step_rpm,
                "method": method,
                "critical_speed_sigma_rpm": sigma,
                "added_mass_kg": lk[2],
                "n_speeds": int(sp.size),
                "main_ladder": lad.main,
                **extra,
            }
        )
    return rows


def _pooled_noise(noise_psd, system: str, plane: str, q: str):
    """The background-noise PSD of one rig and plane: all its noise runs, power-averaged.

    The Eq. 28 force noise is the accelerometers' noise through the rig's constants — the same
    for every wheel configuration on the rig — so every noise run of the system and plane
    (``n_runs``-weighted) estimates it; with one 4 s run the 5-bin estimate near 2 Hz scatters
    by ±1.5 dB, with three by ±0.9 dB. Returns ``(frequency_hz, psd, n_runs, labels)`` or None.
    """
    parts = [(v, k[1]) for k, v in noise_psd.items() if (k[0], k[2], k[3]) == (system, plane, q)]
    if not parts:
        return None
    f = parts[0][0][0]
    weights = np.array([float(v[2]) for v, _ in parts])
    psd = np.sum(
        [wt * np.interp(f, v[0], v[1]) for wt, (v, _) in zip(weights, parts, strict=True)], axis=0
    )
    return f, psd / weights.sum(), int(weights.sum()), sorted(c for _, c in parts)


def welch_enbw_hz(fs_hz: float, n_samples: int, s: ReduceSettings) -> float:
    """Equivalent noise bandwidth (Hz) of the Welch PSD reduce computes for such a run."""
    return float(dsp_spec.enbw_hz(s.window, choose_nperseg(fs_hz, n_samples, s), fs_hz))


def welch_line_to_floor_db(snr_db: float, record_s: float, enbw_hz: float) -> float:
    """The line-to-floor ratio (dB) in a Welch PSD of a line whose fit SNR is ``snr_db``.

    The fit SNR is ``20 log10(A / σ)`` with ``σ = sqrt(2 N0 / T)`` (``N0`` the one-sided noise
    PSD, ``T`` the record fitted); a line of amplitude ``A`` on a bin of a Welch PSD of
    equivalent noise bandwidth ``B`` stands ``(A²/2) / B`` above the floor ``N0``, so
    ``LFR = (A²/2) / (N0 B) = 10^(snr/10) / (T B)``, i.e. ``LFR_dB = snr_db − 10 log10(T B)``
    (the PSD then peaks at ``(1 + LFR) N0``; off-bin the Hann scalloping lowers the line by up
    to 1.42 dB).

    Parameters
    ----------
    snr_db : float
        Least-squares line SNR, dB.
    record_s : float
        Record length T fitted, s (× the repeats averaged coherently).
    enbw_hz : float
        Welch window's equivalent noise bandwidth B, Hz (Hann: 1.5 fs / nperseg).
    """
    return float(snr_db - 10.0 * math.log10(record_s * enbw_hz))


def min_detectable(
    lines, ladders, s: ReduceSettings, noise_psd=None, durations=None, enbw=None
) -> list[dict[str, Any]]:
    """``min_detectable.csv`` rows: first speed of a detection sweep whose 1× force line passes.

    The noise a line is judged against is the **background noise** (Fig. 9: "with background
    noise considered"): the PSD ``N0(f)`` of the noise runs of the same system and plane
    (pooled over configurations, :func:`_pooled_noise`) at the line's frequency (mean of 5
    bins), as the least-squares line fit over the run's length ``T`` sees it,
    ``σ = sqrt(2 N0 / T)``. The line is, with ``detect_method = "omega2-fit"``, the sweep's
    1× law ``C Ω²`` fitted over all its steps (:func:`mvtest.dsp.campaign.fit_line_law`;
    coherent when every step is tacho-referenced), so the SNR of a step is ``|C| Ω² / σ``;
    with ``"per-step"`` each step's measured amplitude. Without noise runs the line's own
    local-floor SNR is used (per step). ``criterion`` says which, in words, with the threshold
    and the line-to-floor ratio it means in the run's Welch PSD
    (:func:`welch_line_to_floor_db`; ``enbw``: run_id → the run's Welch ENBW, Hz).

    The minimum detectable force (``amplitude``) is the amplitude of the line the SNR was
    judged on at the first detectable speed: the fitted law's ``|C| Ω²`` with ``omega2-fit``,
    else the step's measured amplitude; ``run_amplitude`` is always the step's measured one.
    """
    noise_psd = noise_psd or {}
    durations = durations or {}
    enbw = enbw or {}
    rows = []
    for lk, q, order in sorted(lines, key=str):
        lad = ladders.get(lk)
        if order != 1.0 or q not in FORCES or lad is None or not lad.detection:
            continue
        by_speed = lines[(lk, q, order)]
        sp = np.array(sorted(by_speed))
        ln = [by_speed[v] for v in sp]
        amp = np.array([x.amplitude for x in ln])
        ref = _pooled_noise(noise_psd, lk[0], PLANE_OF[q], q)
        law_cols: dict[str, Any] = {"fitted_amplitude": math.nan, "law_chi2_per_dof": math.nan}
        if ref is not None:
            f_ref, p_ref, n_noise, cfgs = ref
            noise_amp = []
            for x in ln:
                t = float(np.mean([durations.get(r, math.nan) for r in x.run_ids]))
                k = int(np.clip(np.searchsorted(f_ref, x.frequency_hz), 1, f_ref.size - 1))
                n0 = float(np.mean(p_ref[max(2, k - 2) : max(2, k - 2) + 5]))  # no DC bins
                noise_amp.append(math.sqrt(2.0 * n0 / t) / math.sqrt(x.n if x.tacho else 1))
            noise_amp = np.array(noise_amp)
            how = (
                f"background noise ({n_noise} noise run(s) of {lk[0]}/{PLANE_OF[q]}: "
                f"{', '.join(c or 'none' for c in cfgs)}) PSD at the line (5-bin mean), "
                "sqrt(2 N0 / T)"
            )
            with np.errstate(divide="ignore"):
                snr = 20.0 * np.log10(amp / noise_amp)
            if s.detect_method == "omega2-fit":
                omega = 2.0 * np.pi * np.array([x.spin_hz for x in ln])
                # coherent over the tacho-referenced steps (a step slower than two revolutions
                # has no tacho phase and is left out of the fit, not of the criterion)
                tach = np.array([x.tacho for x in ln])
                coherent = int(np.count_nonzero(tach)) >= 3
                use = tach if coherent else np.ones(len(ln), dtype=bool)
                z = np.array([x.complex_amplitude for x in ln]) if coherent else amp
                try:
                    law = dsp_camp.fit_line_law(
                        omega[use], z[use], noise_amp[use], coherent=coherent
                    )
                    fitted = law.amplitude(omega)
                    with np.errstate(divide="ignore"):
                        snr = 20.0 * np.log10(fitted / noise_amp)
                    law_cols = {"fitted_amplitude": fitted, "law_chi2_per_dof": law.chi2_per_dof}
                    how = (
                        f"the sweep's 1x law |C| Omega^2 ({'coherent' if coherent else 'power'}"
                        f" weighted fit over {law.n_points} steps) vs {how}"
                    )
                except DspError as exc:
                    how = f"measured line (no Omega^2 law: {exc}) vs {how}"
            else:
                how = f"measured line vs {how}"
        else:
            noise_amp = np.array([x.noise_amplitude for x in ln])
            snr = np.array([x.snr_db for x in ln])
            how = "the run's local noise floor (no noise runs for this system/plane)"
        snr = np.where(np.isfinite(snr), snr, -np.inf)
        first = dsp_camp.first_detectable(
            sp, snr_db=snr, threshold_db=s.detect_snr_db, consecutive=s.detect_consecutive
        )
        i = int(np.flatnonzero(sp == first)[0]) if first is not None else None
        line = ln[i] if i is not None else None
        fa = law_cols["fitted_amplitude"]
        fitted_i = float(fa[i]) if i is not None and np.ndim(fa) else math.nan
        # the MDF is the amplitude the SNR was judged on: the law's where it was fitted
        mdf = fitted_i if math.isfinite(fitted_i) else (line.amplitude if line else math.nan)
        # the threshold as a line-to-floor ratio in the Welch PSD of a run of the sweep (at
        # the detected step, else the sweep's first): T = record × coherent repeats
        ref_line = line if line is not None else ln[0]
        t_rec = float(np.mean([durations.get(r, math.nan) for r in ref_line.run_ids]))
        t_rec *= ref_line.n if ref_line.tacho else 1
        b_hz = float(np.mean([enbw.get(r, math.nan) for r in ref_line.run_ids]))
        thr_welch = (
            welch_line_to_floor_db(s.detect_snr_db, t_rec, b_hz)
            if t_rec > 0 and b_hz > 0
            else math.nan
        )
        welch_words = (
            f"; {s.detect_snr_db:g} dB is a line-to-floor ratio (A^2/2)/(N0 B) of "
            f"{s.detect_snr_db:g} - 10 log10(T B) = {thr_welch:.2f} dB in the run's Welch PSD "
            f"(T = {t_rec:g} s, ENBW B = {b_hz:g} Hz, {s.window}; the PSD peaks at "
            f"(1 + {10 ** (thr_welch / 10):.2f}) N0 on a bin)"
            if math.isfinite(thr_welch)
            else ""
        )
        crit = (
            f"1x line snr_db = 20 log10(A / sigma) >= {s.detect_snr_db:g} dB: {how}; at "
            f"{s.detect_consecutive} consecutive speed step(s), the first reported"
            f"{welch_words}"
        )
        rows.append(
            {
                "configuration": lk[1],
                "plane": PLANE_OF[q],
                "quantity": q,
                "speed_rpm": float(first) if first is not None else math.nan,
                "spin_hz": line.spin_hz if line else math.nan,
                "amplitude": mdf,
                "unit": UNITS[q],
                "noise_amplitude": float(noise_amp[i]) if i is not None else math.nan,
                "snr_db": float(snr[i]) if i is not None else math.nan,
                "criterion": crit,
                "system": lk[0],
                "added_mass_kg": lk[2],
                "speed_step_rpm": lad.step_rpm,
                "fitted_amplitude": fitted_i,
                "law_chi2_per_dof": law_cols["law_chi2_per_dof"],
                "noise_runs": ref[2] if ref is not None else 0,
                "method": s.detect_method if ref is not None else "per-step",
                "run_amplitude": line.amplitude if line else math.nan,
                "threshold_db": float(s.detect_snr_db),
                "threshold_welch_db": thr_welch,
            }
        )
    return rows


def orbits(lines, ladders) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """``orbits.csv`` rows (every speed of every non-detection ladder with both planes) + tubes."""
    rows = []
    tubes: dict[str, Any] = {}
    pairs = {"force": ("Fx", "Fy"), "moment": ("Mx", "My")}
    keys = {(lk, o) for (lk, q, o) in lines}
    for lk, order in sorted(keys, key=str):
        lad = ladders.get(lk)
        if lad is None or lad.detection:
            continue
        for kind, (qx, qy) in pairs.items():
            bx, by = lines.get((lk, qx, order)), lines.get((lk, qy, order))
            if not bx or not by:
                continue
            tube = []
            for sp in sorted(set(bx) & set(by)):
                lx, ly = bx[sp], by[sp]
                ob = dsp_camp.force_orbit(lx.complex_amplitude, ly.complex_amplitude)
                # The ellipse's orientation and sense need the x and y phases on one time
                # origin: the tacho, or both lines read from one and the same run.
                if lx.tacho and ly.tacho:
                    phase_ref = "tacho"
                elif len(lx.run_ids) == 1 and lx.run_ids == ly.run_ids:
                    phase_ref = "same run"
                else:
                    phase_ref = "none (orientation and direction meaningless)"
                shared_origin = not phase_ref.startswith("none")
                row = {
                    "configuration": lk[1],
                    "speed_rpm": sp,
                    "order": order,
                    "quantity": kind,
                    "x_amplitude": lx.amplitude,
                    "x_phase_deg": float(np.angle(lx.complex_amplitude, deg=True)),
                    "y_amplitude": ly.amplitude,
                    "y_phase_deg": float(np.angle(ly.complex_amplitude, deg=True)),
                    # without a shared origin the relative phase, hence the ellipse, is unknown
                    "semi_major": ob.semi_major if shared_origin else math.nan,
                    "semi_minor": ob.semi_minor if shared_origin else math.nan,
                    "orientation_deg": ob.orientation_deg if shared_origin else math.nan,
                    "direction": ob.direction if shared_origin else "",
                    "system": lk[0],
                    "added_mass_kg": lk[2],
                    "phase_ref": phase_ref,
                    "unit": UNITS[qx],
                }
                rows.append(row)
                tube.append(row)
            if tube and order == 1.0 and lad.main:
                key = f"tube/{key_segment(lk[1])}/{key_segment(lk[0])}/{kind}"
                tubes[key] = (
                    {
                        "speed_rpm": np.array([r["speed_rpm"] for r in tube]),
                        "semi_major": np.array([r["semi_major"] for r in tube]),
                        "semi_minor": np.array([r["semi_minor"] for r in tube]),
                        "orientation_deg": np.array([r["orientation_deg"] for r in tube]),
                        "x_amplitude": np.array([r["x_amplitude"] for r in tube]),
                        "y_amplitude": np.array([r["y_amplitude"] for r in tube]),
                    },
                    {
                        "configuration": lk[1],
                        "system": lk[0],
                        "quantity": kind,
                        "order": 1.0,
                        "unit": UNITS[qx],
                    },
                )
    return rows, tubes


def harmonic_model(lines, ladders, crit_rows, s: ReduceSettings) -> list[dict[str, Any]]:
    """``harmonic_model.csv``: F_i = C_i Ω² per order and ladder, on the speeds where it holds.

    The speeds used for order h are those whose line stands ``detect_snr_db`` above its noise,
    below ``model_speed_fraction × (first critical speed) / max(h, 1)`` when the ladder has a
    critical speed (the h× line meets the first mode near crit/h), and then only the lowest
    speeds on which the Ω² law holds: the range grows from the two slowest speeds while every
    used point stays within ``model_tolerance`` of the fit (resonant amplification bends the
    curve upward long before the critical speed). Orders with fewer than two such speeds get
    no row.
    """
    crit: dict[tuple, float] = {}
    for r in crit_rows:  # the first critical speed of a plane: its 1× force peak
        if r["quantity"] in FORCES and math.isfinite(r["critical_speed_rpm"]):
            k = (r["system"], r["configuration"], r["added_mass_kg"], r["plane"])
            crit[k] = min(crit.get(k, math.inf), r["critical_speed_rpm"])
    rows = []
    for lk, q, order in sorted(lines, key=str):
        lad = ladders.get(lk)
        if lad is None or lad.detection or q not in PLANE_OF:
            continue
        by_speed = lines[(lk, q, order)]
        sp = np.array(sorted(by_speed))
        amp = np.array([by_speed[v].amplitude for v in sp])
        snr = np.array([by_speed[v].snr_db for v in sp])
        noise_amp = np.array([by_speed[v].noise_amplitude for v in sp])
        c = crit.get((lk[0], lk[1], lk[2], PLANE_OF[q]))
        fit = omega2_law_fit(sp, amp, snr, noise_amp, c, order, s)
        if fit is None:
            continue
        rows.append(harmonic_model_row(lk[1], q, order, lk[0], lk[2], fit))
    return rows


def harmonic_model_row(
    configuration: str,
    quantity: str,
    order: float,
    system: str,
    added_mass_kg: float,
    fit: dict[str, Any],
) -> dict[str, Any]:
    """One ``harmonic_model.csv`` row from an :func:`omega2_law_fit` (ladder and sweep alike)."""
    return {
        "configuration": configuration,
        "plane": PLANE_OF[quantity],
        "quantity": quantity,
        "order": order,
        "C": fit["C"],
        "C_unit": "N s^2" if quantity.startswith("F") else "N m s^2",
        "max_speed_rpm": fit["max_speed_rpm"],
        "r2": fit["r2"],
        "n_points": fit["n_points"],
        "system": system,
        "added_mass_kg": added_mass_kg,
        "min_speed_rpm": fit["min_speed_rpm"],
        "bound": fit["bound"],
        "median_snr_db": fit["median_snr_db"],
    }


def omega2_law_fit(sp, amp, snr, noise_amp, crit_rpm, order: float, s: ReduceSettings):
    """The harmonic model's C Ω² fit of one line against speed (ladder and sweep alike).

    Parameters
    ----------
    sp, amp, snr, noise_amp : numpy.ndarray
        Speeds (rpm, ascending), line amplitudes, their SNR (dB) and noise amplitudes.
    crit_rpm : float or None
        The plane's first critical speed (rpm), None when none was found (no bound).
    order : float
    s : ReduceSettings

    Returns
    -------
    dict or None
        ``C``, ``max_speed_rpm``, ``r2``, ``n_points``, ``min_speed_rpm``, ``bound`` and
        ``median_snr_db``; None when fewer than two speeds qualify.
    """
    ok = snr >= s.detect_snr_db
    bound = "detected lines"
    if crit_rpm is not None:
        ok &= sp <= s.model_speed_fraction * crit_rpm / max(order, 1.0)
        bound += f", <= {s.model_speed_fraction:g} x critical / max(order, 1)"
    use_sp, use_amp = sp[ok], amp[ok]
    noise_amp = noise_amp[ok]
    noise_amp = np.where(np.isfinite(noise_amp), noise_amp, 0.0)
    if use_sp.size < 2:
        return None
    w = rpm_to_rad_s(use_sp)
    # reference: the Ω² law of the two slowest speeds; a faster speed belongs to the law
    # while its F/Ω² stays within the tolerance (plus twice its noise) of that reference,
    # i.e. while resonant amplification is still negligible
    c_ref = float(np.mean(use_amp[:2] / w[:2] ** 2))  # both speeds weigh the same
    n_use = 2
    for k in range(2, use_sp.size):
        pred = c_ref * w[k] ** 2
        if abs(use_amp[k] - pred) > s.model_tolerance * pred + 2.0 * noise_amp[k]:
            break
        n_use = k + 1
    (term,) = dsp_camp.fit_harmonic_model(w[:n_use], use_amp[None, :n_use], (order,))
    return {
        "C": term.coefficient,
        "max_speed_rpm": float(use_sp[term.n_points - 1]),
        "r2": term.r_squared,
        "n_points": term.n_points,
        "min_speed_rpm": float(use_sp[0]),
        "bound": bound + f", F/Omega^2 within {s.model_tolerance:.0%} + 2 x line noise of "
        "the two slowest speeds' law",
        "median_snr_db": float(np.median(snr[ok][: term.n_points])),
    }


def noise(results: Sequence[RunResult], spectra: Callable[[str], tuple[dict, dict]]):
    """``noise.csv`` rows (whole band and named bands) and ``noise/...`` mean PSD arrays."""
    groups: dict[tuple, list[RunResult]] = defaultdict(list)
    for r in results:
        if r.row["kind"] == "noise":
            groups[(r.row["configuration"], r.row["plane"], r.row["system"])].append(r)
    rows, arrays = [], {}
    for (cfg, plane, system), rs in sorted(groups.items()):
        loaded = [spectra(r.run_id) for r in rs]
        quantities = [k[4:] for k in loaded[0][0] if k.startswith("psd_")]
        for q in quantities:
            if q not in PLANE_OF and q not in ("Fz", "Mz"):
                continue  # noise tables are about loads (accelerations stay in spectra/)
            f = loaded[0][0]["frequency_hz"]
            psd = np.mean(
                [np.interp(f, a["frequency_hz"], a[f"psd_{q}"]) for a, _ in loaded], axis=0
            )
            fs = float(loaded[0][1]["fs_hz"])
            # band "all": the records' rms (mean removed, time domain; what runs.csv rms_N
            # says), quadratic mean over the runs; rms_psd: the PSD integral 0-fs/2
            whole = math.sqrt(np.mean([_record_rms(r, q) ** 2 for r in rs]))
            whole_psd = math.sqrt(np.mean([_row_rms(r, q) ** 2 for r in rs]))
            rows.append(
                {
                    "configuration": cfg,
                    "plane": plane_of(q, plane),
                    "system": system,
                    "quantity": q,
                    "rms": whole,
                    "unit": UNITS[q],
                    "band_lo_hz": 0.0,
                    "band_hi_hz": fs / 2.0,
                    "n_runs": len(rs),
                    "band": "all",
                    "rms_psd": whole_psd,
                }
            )
            bands: dict[str, list[dict]] = defaultdict(list)
            for r in rs:
                for b in r.band_rms:
                    if b["quantity"] == q:
                        bands[b["band"]].append(b)
            for name, bs in bands.items():
                if name == "all":
                    continue
                band_psd = math.sqrt(np.mean([b["rms"] ** 2 for b in bs]))
                rows.append(
                    {
                        "configuration": cfg,
                        "plane": plane_of(q, plane),
                        "system": system,
                        "quantity": q,
                        "rms": band_psd,  # a band's rms is its PSD integral
                        "unit": UNITS[q],
                        "band_lo_hz": bs[0]["band_lo_hz"],
                        "band_hi_hz": bs[0]["band_hi_hz"],
                        "n_runs": len(bs),
                        "band": name,
                        "rms_psd": band_psd,
                    }
                )
            key = f"noise/{key_segment(cfg)}/{key_segment(plane_of(q, plane))}/{q}"
            if system != "seismic":  # keep the seismic rig's keys plain (docs/reduced.md)
                key += f"@{key_segment(system)}"
            arrays[key] = (
                {"frequency_hz": f, "psd": psd},
                {
                    "configuration": cfg,
                    "plane": plane_of(q, plane),
                    "system": system,
                    "quantity": q,
                    "unit": f"{UNITS[q]}^2/Hz",
                    "n_runs": len(rs),
                    "runs": [r.run_id for r in rs],
                },
            )
    return rows, arrays


def _record_rms(r: RunResult, q: str) -> float:
    """The record's rms of ``q`` (time domain, mean removed); NaN if the result lacks it."""
    return float(r.record_rms.get(q, math.nan))


def _row_rms(r: RunResult, q: str) -> float:
    for b in r.band_rms:
        if b["quantity"] == q and b["band"] == "all":
            return float(b["rms"])
    return math.nan


def _spectrum(
    arrays: Mapping[str, np.ndarray], attrs: Mapping[str, Any], q: str, kind: str = "amplitude"
) -> dsp_spec.Spectrum:
    p = dsp_spec.Spectrum(
        arrays["frequency_hz"],
        arrays[f"psd_{q}"],
        "psd",
        f"{UNITS[q]}^2/Hz",
        attrs["window"],
        attrs["nperseg"],
        attrs["noverlap"],
        attrs["fs_hz"],
        attrs["enbw_hz"],
        UNITS[q],
        attrs.get("n_segments", 1),
        attrs.get("detrend", "constant"),
    )
    return p if kind == "psd" else p.amplitude()


class _CascadeRows:
    """A cascade's amplitude rows added speed by speed (ascending), straight into its matrix.

    While every spectrum shares the first one's grid (the rule) each row is copied into a
    matrix allocated once for ``capacity`` speeds, so the rows are never held twice; a
    spectrum on another grid keeps the rows as spectra for
    :func:`mvtest.dsp.campaign.cascade_matrix` (common grid, interpolation). Either way the
    matrix is the one ``cascade_matrix`` returns for the same spectra.
    """

    def __init__(self, capacity: int):
        self.speeds: list[float] = []
        self.matrix: np.ndarray | None = None
        self.first: dsp_spec.Spectrum | None = None
        self.specs: list[dsp_spec.Spectrum] | None = None  # the general case
        self.capacity = capacity

    def add(self, speed: float, amp: dsp_spec.Spectrum) -> None:
        k = len(self.speeds)
        self.speeds.append(float(speed))
        if self.specs is not None:
            self.specs.append(amp)
            return
        if self.first is None:
            self.first = amp
            self.matrix = np.empty((self.capacity, np.asarray(amp.values).size))
        same = (
            amp.values.ndim == 1
            and amp.kind == self.first.kind
            and amp.unit == self.first.unit
            and amp.frequency_hz.shape == self.first.frequency_hz.shape
            and np.array_equal(amp.frequency_hz, self.first.frequency_hz)
        )
        if not same:  # rebuild the spectra seen so far: the general path decides
            f = self.first
            self.specs = [f._replace(self.matrix[i], f.kind) for i in range(k)] + [amp]
            self.matrix = None
            return
        self.matrix[k] = amp.values

    def cascade(self) -> dsp_camp.Cascade:
        speeds = np.array(self.speeds)
        if self.specs is not None:
            return dsp_camp.cascade_matrix(speeds, self.specs)
        f = self.first
        n = len(self.speeds)
        values = self.matrix if n == self.capacity else self.matrix[:n].copy()
        return dsp_camp.Cascade(speeds, np.array(f.frequency_hz), values, f.kind, f.unit)


def cascades(results, ladders, spectra) -> dict[str, Any]:
    """``cascade/<configuration>/<plane>/<Q>`` arrays from the main ladders' spectra.

    Read one speed at a time (its runs' spectra, power-averaged when repeated, then the
    amplitude row), so what is held is the cascade matrices themselves and not every run's
    spectra: the memory of a campaign's reduction does not grow by its runs' spectra.
    """
    out = {}
    by_ladder: dict[tuple, list[RunResult]] = defaultdict(list)
    for r in results:
        if r.row["kind"] == "spin" and r.row["speed_rpm"] > 0:
            by_ladder[_ladder_key(r.row)].append(r)
    for lk, rs in sorted(by_ladder.items(), key=lambda kv: str(kv[0])):
        lad = ladders.get(lk)
        if lad is None or not lad.main:
            continue
        by_speed: dict[float, list[RunResult]] = defaultdict(list)
        for r in rs:
            by_speed[float(r.row["speed_rpm"])].append(r)
        # quantity → its rows, in speed order
        per_q: dict[str, _CascadeRows] = {}
        for sp in sorted(by_speed):
            group: dict[str, list[dsp_spec.Spectrum]] = defaultdict(list)
            for r in by_speed[sp]:
                arrays, attrs = spectra(r.run_id)
                for q in CASCADE_QUANTITIES:
                    if f"psd_{q}" in arrays:
                        group[q].append(_spectrum(arrays, attrs, q, "psd"))
                del arrays
            for q, specs in group.items():
                base = specs[0]
                if len(specs) > 1:  # power-average repeats on the first one's grid
                    vals = np.mean(
                        [np.interp(base.frequency_hz, g.frequency_hz, g.values) for g in specs],
                        axis=0,
                    )
                    base = dsp_spec.Spectrum(
                        base.frequency_hz,
                        vals,
                        "psd",
                        base.unit,
                        base.window,
                        base.nperseg,
                        base.noverlap,
                        base.fs_hz,
                        base.enbw_hz,
                        base.signal_unit,
                        base.n_segments,
                        base.detrend,
                    )
                if q not in per_q:
                    per_q[q] = _CascadeRows(len(by_speed))
                per_q[q].add(sp, base.amplitude())
        for q in sorted(per_q, key=lambda k: CASCADE_QUANTITIES.index(k)):
            cas = per_q.pop(q).cascade()
            plane = plane_of(q, rs[0].row["plane"])
            key = f"cascade/{key_segment(lk[1])}/{key_segment(plane)}/{q}"
            if lk[0] != "seismic":
                key = f"cascade/{key_segment(lk[1])}/{key_segment(plane)}/{q}@{lk[0]}"
            out[key] = (
                {
                    "speed_rpm": np.asarray(cas.speed),
                    "frequency_hz": cas.frequency_hz,
                    "amplitude": cas.values,
                },
                {
                    "configuration": lk[1],
                    "plane": plane,
                    "system": lk[0],
                    "quantity": q,
                    "unit": UNITS[q],
                    "kind": "amplitude (peak, window-corrected)",
                    "added_mass_kg": lk[2],
                },
            )
    return out


def compare(results, ladders, spectra, s: ReduceSettings):
    """Flexible vs rigid at ``compare_speed_rpm`` (Figs. 16–17): rows and arrays per plane/Q."""
    pick: dict[tuple, RunResult] = {}
    for r in results:
        row = r.row
        lad = ladders.get(_ladder_key(row)) if row["kind"] == "spin" else None
        if lad is None or not lad.main:
            continue
        k = (row["system"], row["configuration"], row["plane"])
        tol = 0.5 * (lad.step_rpm if math.isfinite(lad.step_rpm) else s.compare_speed_rpm)
        d = abs(row["speed_rpm"] - s.compare_speed_rpm)
        if d <= tol and (k not in pick or d < abs(pick[k].row["speed_rpm"] - s.compare_speed_rpm)):
            pick[k] = r
    rows = []
    arrays: dict[str, Any] = {}
    band = next((b for b in s.bands if b[0] == "hf"), None)
    for (system, cfg, run_plane), r in sorted(pick.items()):
        arr, attrs = spectra(r.run_id)
        # the run's lateral pair; a Kistler run (both planes at once) gives all four
        qs = [r.row["force_quantity"], r.row["moment_quantity"]]
        if system != "seismic":
            qs = [q for q in ("Fx", "Fy", "Mx", "My") if f"psd_{q}" in arr]
        for q in qs:
            plane = plane_of(q, run_plane)
            p = _spectrum(arr, attrs, q, "psd")
            for b in r.band_rms:
                if b["quantity"] == q:
                    rows.append(
                        {
                            "configuration": cfg,
                            "plane": plane,
                            "system": system,
                            "quantity": q,
                            "run_id": r.run_id,
                            "speed_rpm": r.row["speed_rpm"],
                            "band": b["band"],
                            "band_lo_hz": b["band_lo_hz"],
                            "band_hi_hz": b["band_hi_hz"],
                            "rms": b["rms"],
                            "unit": UNITS[q],
                        }
                    )
            f = np.asarray(p.frequency_hz)
            lo, hi = (band[1], band[2]) if band else (0.0, p.fs_hz / 2)
            inband = (f >= lo) & (f <= hi)
            cum = np.sqrt(np.cumsum(np.where(inband, p.values, 0.0)) * p.resolution_hz)
            key = f"compare/{key_segment(plane)}/{q}/{key_segment(cfg)}"
            if system != "seismic":
                key += f"@{key_segment(system)}"
            arrays[key] = (
                {
                    "frequency_hz": f,
                    "amplitude": np.asarray(p.amplitude().values),
                    "psd": np.asarray(p.values),
                    "cumrms_band": cum,
                },
                {
                    "configuration": cfg,
                    "plane": plane,
                    "system": system,
                    "quantity": q,
                    "run_id": r.run_id,
                    "speed_rpm": r.row["speed_rpm"],
                    "band_lo_hz": lo,
                    "band_hi_hz": hi,
                    "unit": UNITS[q],
                },
            )
    return rows, arrays


def campbell_points(
    results: Sequence[RunResult], model: Any = None, settings: ReduceSettings | None = None
) -> list[dict[str, Any]]:
    """``campbell_test.csv``: spectral peaks of every run (spin and standstill runs alike).

    A peak is matched to the nearest model mode of its quantity's kind — an axial force
    (``Fz``) only to the axial mode, a lateral load (``Fx, Fy, Mx, My``) only to the lateral
    (whirl: translation/rocking, forward/backward) modes, anything else (``Mz``: the model
    has no torsion mode) to none — only when its run's configuration is one the model describes
    (``settings.model_configurations``) and the mode lies within ``settings.campbell_match_rel``
    of the peak's frequency (relative to the mode's); otherwise its model columns stay empty.

    Parameters
    ----------
    model : callable, optional
        ``model(system, speeds_rpm) -> (mode_names, whirl (n, m), frequencies_hz (n, m))``;
        ``system`` is ``coupled`` for seismic runs and ``grounded`` for Kistler runs.
    settings : ReduceSettings, optional
        Default ``ReduceSettings()``.
    """
    return list(_campbell(results, model, settings)())


def _campbell_base_rows(r: RunResult) -> Iterator[dict[str, Any]]:
    """The ``campbell_test.csv`` rows of one run's peaks, before tracks and model modes."""
    for p in r.peaks:
        # a sweep's points each have their own speed (its resonance crossings)
        spin = p.get("spin_hz", r.row["spin_hz"])
        order = math.nan
        if math.isfinite(spin) and spin > 0:
            h = p["frequency_hz"] / spin
            nearest = round(h * 2) / 2
            if nearest > 0 and abs(p["frequency_hz"] - nearest * spin) < 0.01 * max(
                p["frequency_hz"], 1.0
            ):
                order = nearest
        yield {
            "run_id": r.run_id,
            "kind": r.row["kind"],
            "configuration": r.row["configuration"],
            "plane": plane_of(p["quantity"], r.row["plane"]),
            "system": r.row["system"],
            "speed_rpm": p.get("speed_rpm", r.row["speed_rpm"]),
            "frequency_hz": p["frequency_hz"],
            "amplitude": p["amplitude"],
            "quantity": p["quantity"],
            "model_mode": "",
            "model_whirl": "",
            "model_frequency_hz": math.nan,
            "diff_hz": math.nan,
            "harmonic_order": order,
            "snr_db": p["snr_db"],
            "unit": UNITS[p["quantity"]],
        }


def _campbell(
    results: Sequence[RunResult],
    model: Any = None,
    settings: ReduceSettings | None = None,
    source: Callable[[dict[str, Any]], str] | None = None,
) -> Callable[[], Iterator[dict[str, Any]]]:
    """:func:`campbell_points`' rows as a function making them anew, run by run.

    One pass over the runs' peaks keeps what the tracks and the model matching need (a few
    numbers per off-line peak, the speeds per model system); each iteration of the returned
    function then makes the rows again from the runs, with their tracks and model columns,
    so the table is never held. ``source(row)``, if given, fills the ``source`` column.
    """
    s = settings or ReduceSettings()
    groups: dict[tuple, list[tuple[float, float, float, int]]] = defaultdict(list)
    speeds: dict[str, set[float]] = defaultdict(set)
    n = 0
    for r in results:
        for row in _campbell_base_rows(r):
            sp = row["speed_rpm"]
            if not math.isfinite(row["harmonic_order"]) and sp == sp:  # (a NaN speed: no track)
                k = (
                    row["system"],
                    row["configuration"],
                    row["plane"],
                    row["quantity"],
                    row["kind"],
                )
                groups[k].append((row["speed_rpm"], row["frequency_hz"], row["snr_db"], n))
            if model is not None and row["configuration"] in s.model_configurations:
                speeds["coupled" if row["system"] == "seismic" else "grounded"].add(
                    row["speed_rpm"]
                )
            n += 1
    tracks = _track(groups)
    del groups
    modes: dict[str, tuple] = {}
    for system, sp in speeds.items():
        sp_arr = np.unique(list(sp))
        names, whirl, freq = model(system, sp_arr)
        # an axial force sees the axial mode, a lateral load the lateral (whirl) modes; the
        # model names its axial mode ``omega_z`` (mvtest.model.modes.MODE_NAMES)
        axial = np.array([str(nm).endswith("_z") for nm in names])
        modes[system] = (sp_arr, names, whirl, freq, axial)

    def make() -> Iterator[dict[str, Any]]:
        i = 0
        for r in results:
            for row in _campbell_base_rows(r):
                order = row["harmonic_order"]
                track = f"{order:g}x" if math.isfinite(order) else tracks.get(i)
                if track is not None:
                    row["track"] = track
                i += 1
                if modes and row["configuration"] in s.model_configurations:
                    _match_mode(
                        row, modes["coupled" if row["system"] == "seismic" else "grounded"], s
                    )
                if source is not None:
                    row["source"] = source(row)
                yield row

    return make


def _match_mode(row: dict[str, Any], mode: tuple, s: ReduceSettings) -> None:
    """Fill a Campbell row's model columns with the nearest mode of its kind, if close enough."""
    speeds, names, whirl, freq, axial = mode
    kind = mode_kind(row["quantity"])
    if kind is None:
        return
    i = int(np.searchsorted(speeds, row["speed_rpm"]))
    want = axial if kind == "axial" else ~axial
    cand = np.where(want, np.abs(freq[i] - row["frequency_hz"]), np.nan)
    if not want.any() or np.all(np.isnan(cand)):
        return
    j = int(np.nanargmin(cand))
    if not abs(row["frequency_hz"] - freq[i, j]) <= s.campbell_match_rel * freq[i, j]:
        return
    row.update(
        model_mode=names[j],
        model_whirl=str(whirl[i, j]),
        model_frequency_hz=float(freq[i, j]),
        diff_hz=float(row["frequency_hz"] - freq[i, j]),
    )


def _track(
    groups: Mapping[tuple, list[tuple[float, float, float, int]]],
    rel_tol: float = 0.05,
    abs_tol_hz: float = 3.0,
) -> dict[int, str]:
    """The ``track`` id of each peak that is not on a spin line: ``{peak index: id}``.

    ``groups``: per (system, configuration, plane, quantity, run kind), the peaks as
    ``(speed_rpm, frequency_hz, snr_db, index)`` in row order. Peaks are visited by
    increasing speed; a peak joins the track whose last peak was at the previous speed seen
    and lies within ``max(abs_tol_hz, rel_tol × f)`` of it (the closest such track), else it
    starts a new one. (Lines at harmonic orders get ``track = "<order>x"`` where the rows are
    made.)
    """
    out: dict[int, str] = {}
    for key, rs in groups.items():
        tracks: list[dict[str, Any]] = []  # {"id", "f", "speed"}
        by_speed: dict[float, list[tuple[float, float, float, int]]] = defaultdict(list)
        for p in rs:
            by_speed[p[0]].append(p)
        prev = None
        for sp in sorted(by_speed):
            here = sorted(by_speed[sp], key=lambda p: -p[2])
            taken: set[int] = set()
            for _, f, _, idx in here:
                best, best_d = None, math.inf
                for i, t in enumerate(tracks):
                    d = abs(t["f"] - f)
                    if (
                        i not in taken
                        and t["speed"] == prev
                        and d <= max(abs_tol_hz, rel_tol * f)
                        and d < best_d
                    ):
                        best, best_d = i, d
                if best is None:
                    tracks.append(
                        {
                            "id": f"{key[1] or 'none'}-{key[2] or 'none'}-{key[3]}-"
                            f"{key[4]}-{len(tracks) + 1}",
                            "f": f,
                            "speed": sp,
                        }
                    )
                    best = len(tracks) - 1
                tracks[best].update(f=f, speed=sp)
                taken.add(best)
                out[idx] = tracks[best]["id"]
            for t in tracks:  # tracks not continued at this speed end here
                if t["speed"] != sp:
                    t["speed"] = None
            prev = sp
    return out


def build_tables(
    results: Sequence[RunResult],
    spectra: Callable[[str], tuple[dict, dict]],
    settings: ReduceSettings,
    model: Any = None,
) -> CampaignTables:
    """All campaign tables and arrays from the per-run results.

    Parameters
    ----------
    results : sequence of RunResult
        Per-run results (rows; spectra are fetched on demand through ``spectra``).
    spectra : callable
        ``run_id -> (arrays, attrs)`` of ``spectra/<run_id>``.
    settings : ReduceSettings
    model : callable, optional
        See :func:`campbell_points`.
    """
    results = sorted(results, key=lambda r: r.run_id)
    ladders = _ladders(results, settings)
    lines = _lines(results)
    out = CampaignTables()
    t = out.tables
    t["runs"] = [r.row for r in results]
    # the tables of every run's rows are streamed from the results each time they are read,
    # never held whole (a RowStream; with spilled results the rows come from disk)
    t["harmonics"] = RowStream(lambda: sweeps.harmonics_rows(results))
    t["band_rms"] = RowStream(lambda: (b for r in results for b in r.band_rms))
    t["critical_speeds"] = critical_speeds(lines, ladders)
    t["noise"], noise_arrays = noise(results, spectra)
    noise_psd = {
        (a["system"], a["configuration"], a["plane"], a["quantity"]): (
            arr["frequency_hz"],
            arr["psd"],
            a["n_runs"],
        )
        for arr, a in noise_arrays.values()
    }
    durations = {r.run_id: float(r.row["duration_s"]) for r in results}
    enbw = {
        r.run_id: welch_enbw_hz(float(r.row["fs_hz"]), int(r.row["n_samples"]), settings)
        for r in results
        if r.row.get("n_samples")
    }
    t["min_detectable"] = min_detectable(lines, ladders, settings, noise_psd, durations, enbw)
    t["orbits"], tubes = orbits(lines, ladders)
    t["harmonic_model"] = harmonic_model(lines, ladders, t["critical_speeds"], settings)
    t["campbell_test"] = RowStream(_campbell(results, model, settings, sweeps.campbell_source))
    t["compare"], compare_arrays = compare(results, ladders, spectra, settings)
    out.arrays.update(tubes)
    out.arrays.update(noise_arrays)
    out.arrays.update(cascades(results, ladders, spectra))
    out.arrays.update(compare_arrays)
    sweeps.add_to_tables(
        t, results, settings
    )  # issue 12: source column; the sweeps' rows and tables
    return out


def model_matcher(config_path: str) -> Callable[[str, Iterable[float]], tuple]:
    """A :func:`campbell_points` model from a wheel config (``mvtest.model``).

    Raises
    ------
    ReduceError
        The model package cannot provide a Campbell diagram.
    """
    from mvtest.model import load_wheel_config

    try:
        from mvtest.model import campbell
    except ImportError:  # not re-exported (yet)
        from mvtest.model.modes import campbell

    p = load_wheel_config(config_path)

    def match(system: str, speeds_rpm: Iterable[float]):
        sp = np.asarray(list(speeds_rpm), dtype=float)
        if system == "coupled" and getattr(p, "seismic", None) is None:
            raise ReduceError(
                f"model {config_path}: no seismic mass, cannot match seismic-mass test points"
            )
        res = campbell(p, sp, system)
        return res.mode_names, res.whirl, res.frequencies_hz

    return match
