"""Campaign-level kernels: orbits, critical speed, detection, harmonic model, cascades.

Inputs are arrays of per-run numbers; speed units are whatever the caller passes unless a
name says otherwise (``omega_rad_s``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from mvtest.dsp._common import DspError
from mvtest.dsp.spectra import Spectrum

# ---------------------------------------------------------------------------------------------
# force orbit


@dataclass(frozen=True)
class ForceOrbit:
    """Ellipse traced by (Fx, Fy) = (Re(X e^{iΩt}), Re(Y e^{iΩt})).

    Parameters
    ----------
    semi_major, semi_minor : float
        Semi-axes (signal unit), ``semi_major >= semi_minor >= 0``.
    orientation_deg : float
        Angle of the major axis from +x towards +y (deg, in (−90, 90]).
    direction : {"forward", "backward", "linear"}
        Sense of travel: ``forward`` = from +x towards +y (the sense of a positive Ω about z),
        ``linear`` when the orbit degenerates to a line (relative tolerance 1e-9).
    forward, backward : float
        Radii of the forward and backward circular components, ``|X + iY|/2`` and
        ``|X − iY|/2``; semi-axes are their sum and difference.
    """

    semi_major: float
    semi_minor: float
    orientation_deg: float
    direction: str
    forward: float
    backward: float


def force_orbit(X: complex, Y: complex) -> ForceOrbit:
    """Ellipse of a harmonic force from its two complex amplitudes.

    Parameters
    ----------
    X, Y : complex
        Complex amplitudes ``A e^{i phase}`` of Fx and Fy at the same frequency and phase origin
        (e.g. :attr:`mvtest.dsp.harmonics.Harmonic.complex_amplitude` of the two planes).

    Notes
    -----
    ``Fx + i Fy = F₊ e^{iΩt} + conj(F₋) e^{−iΩt}`` with ``F₊ = (X + iY)/2`` and
    ``F₋ = (X − iY)/2``: a forward circle of radius |F₊| plus a backward one of radius |F₋|. The
    semi-axes are ``|F₊| ± |F₋|``, the major axis points at ``(arg F₊ − arg F₋)/2``.
    """
    X, Y = complex(X), complex(Y)
    fp = (X + 1j * Y) / 2.0
    fm = (X - 1j * Y) / 2.0
    rp, rm = abs(fp), abs(fm)
    major, minor = rp + rm, abs(rp - rm)
    if major == 0.0:
        return ForceOrbit(0.0, 0.0, 0.0, "linear", 0.0, 0.0)
    # the backward component is conj(fm) e^{-iΩt}; the two meet (sum largest) along this angle
    angle = 0.5 * (np.angle(fp) - np.angle(fm))
    deg = math.degrees(angle) % 180.0
    if deg > 90.0:
        deg -= 180.0
    if deg <= -90.0:
        deg += 180.0
    if abs(rp - rm) <= 1e-9 * major:
        direction = "linear"
    else:
        direction = "forward" if rp > rm else "backward"
    return ForceOrbit(major, minor, deg, direction, rp, rm)


# ---------------------------------------------------------------------------------------------
# critical speed


class PeakEstimate(NamedTuple):
    """A refined amplitude peak: the speed (caller's unit) and amplitude at the vertex."""

    speed: float
    amplitude: float


def _sorted_pairs(speeds, values, what: str) -> tuple[np.ndarray, np.ndarray]:
    s = np.asarray(speeds, dtype=float)
    v = np.asarray(values, dtype=float)
    if s.ndim != 1 or v.shape != s.shape:
        raise DspError(
            f"speeds and {what} must be 1-D of equal length, got {s.shape} and {v.shape}"
        )
    if s.size == 0:
        raise DspError("no speeds given")
    if not (np.all(np.isfinite(s)) and np.all(np.isfinite(v))):
        raise DspError(f"speeds and {what} must be finite")
    order = np.argsort(s, kind="stable")
    s, v = s[order], v[order]
    if np.any(np.diff(s) == 0):
        dup = s[1:][np.diff(s) == 0][0]
        raise DspError(f"speed {dup:g} appears more than once; average repeats first")
    return s, v


def critical_speed_from_peak(speeds, amplitudes) -> PeakEstimate:
    """Critical speed from an amplitude-against-speed sweep: the peak, refined by a parabola.

    Parameters
    ----------
    speeds : array_like
        Spin speeds (any unit, e.g. rpm); sorted here.
    amplitudes : array_like
        Amplitude of the fundamental at each speed.

    Returns
    -------
    PeakEstimate
        ``(speed, amplitude)`` at the vertex of the parabola through the largest sample and its
        two neighbours (in speed; unequal steps allowed).

    Raises
    ------
    DspError
        Fewer than 3 speeds, or the largest amplitude at the first or last speed (the peak is not
        inside the sweep).
    """
    s, a = _sorted_pairs(speeds, amplitudes, "amplitudes")
    if s.size < 3:
        raise DspError(f"need at least 3 speeds to locate a peak, got {s.size}")
    k = int(np.argmax(a))
    if k in (0, s.size - 1):
        raise DspError(
            f"largest amplitude is at the {'first' if k == 0 else 'last'} speed ({s[k]:g}): "
            "no critical speed inside the sweep"
        )
    x0, x1, x2 = s[k - 1 : k + 2]
    y0, y1, y2 = a[k - 1 : k + 2]
    # Lagrange parabola through the three points; vertex where its derivative vanishes
    d01, d12 = (y1 - y0) / (x1 - x0), (y2 - y1) / (x2 - x1)
    d02 = (d12 - d01) / (x2 - x0)  # second divided difference = half the curvature
    if d02 >= 0.0:
        return PeakEstimate(float(x1), float(y1))
    xv = 0.5 * (x0 + x1) - d01 / (2.0 * d02)
    yv = y0 + d01 * (xv - x0) + d02 * (xv - x0) * (xv - x1)
    return PeakEstimate(float(xv), float(yv))


# ---------------------------------------------------------------------------------------------
# critical speed from a resonance fit

#: Method names written to ``critical_speeds.csv`` (``method`` column).
METHOD_SDOF_FIT = "sdof-fit-1x"
METHOD_PARABOLA = "parabolic-peak-1x"


@dataclass(frozen=True)
class ResonanceFit:
    """The critical speed of a sweep: the peak of a single-mode 1× response fitted to it.

    All speeds are in the caller's unit (e.g. rpm); amplitudes in the caller's signal unit.
    The sigmas are 1σ; NaN when the parabola fallback was used or not determined.

    Parameters
    ----------
    speed, speed_sigma : float
        Critical speed: the speed of the **peak of the fitted amplitude curve**, and its 1σ.
    amplitude : float
        Fitted amplitude at that peak.
    natural_speed, natural_speed_sigma : float
        ωn of the fitted mode (the undamped natural frequency, as a spin speed) and its 1σ.
    damping_ratio, damping_ratio_sigma : float
        ζ of the fitted mode and its 1σ.
    coefficient : float
        C of the fit (signal unit per speed unit²): the amplitude far below ωn is ``C Ω²``.
    chi2_per_dof : float
        ``Σ ((A − model)/σ_A)² / (n − 3)`` with the points' noise (≈ 1 when the model holds and
        the noise levels are right); with no noise levels, the residual variance itself.
    n_points : int
        Speeds the fit used (the window around the sampled peak).
    speed_lo, speed_hi : float
        First and last speed of that window.
    method : str
        :data:`METHOD_SDOF_FIT`, or :data:`METHOD_PARABOLA` when the fit was impossible.
    note : str
        Why the parabola was used (empty for the fit).
    """

    speed: float
    speed_sigma: float
    amplitude: float
    natural_speed: float
    natural_speed_sigma: float
    damping_ratio: float
    damping_ratio_sigma: float
    coefficient: float
    chi2_per_dof: float
    n_points: int
    speed_lo: float
    speed_hi: float
    method: str
    note: str = ""


def transmitted_imbalance_response(speeds, coefficient, natural_speed, damping_ratio):
    """Amplitude of the force a damped single-mode mount transmits under imbalance forcing.

    ``|F| = C Ω² |1 + 2iζr| / |1 − r² + 2iζr|``, ``r = Ω / ωn``: the spring-and-damper force
    ``(k + iΩc) x`` of a mass on a viscously damped mount driven by ``m e Ω²``.

    Parameters
    ----------
    speeds : array_like
        Ω (any unit, the same as ``natural_speed``).
    coefficient : float
        C (signal unit per speed unit²).
    natural_speed : float
        ωn (unit of ``speeds``).
    damping_ratio : float
        ζ.

    Returns
    -------
    numpy.ndarray
        |F| at each speed.
    """
    s = np.asarray(speeds, dtype=float)
    r = s / float(natural_speed)
    two_zr = 2.0 * float(damping_ratio) * r
    return float(coefficient) * s**2 * np.hypot(1.0, two_zr) / np.hypot(1.0 - r**2, two_zr)


def _peak_ratio(zeta: float) -> float:
    """``r = Ω/ωn`` of the maximum of the transmitted-force curve (NaN when it has none).

    With ``u = r²``, ``a = 4ζ²``, ``N = 1 + a u``, ``D = (1 − u)² + a u``, the curve is
    ``∝ sqrt(u² N / D)``; ``d ln(u² N/D)/du = 0`` times ``u N D`` is the cubic
    ``2 N D + a u D − (2u + a − 2) u N = 0``, i.e. ``a u³ + (2a² − 4a) u² + (4a − 2) u + 2``;
    the peak is its positive root of largest curve.

    The cubic's coefficients are written out term by term in the order the products and sums
    of ``numpy.polynomial.Polynomial`` arithmetic form them (so its roots are the same to the
    last bit), and its roots come from the same companion-matrix routine: building the
    polynomial objects was ~1 ms per call, a few dozen calls per critical-speed fit.
    """
    a = 4.0 * zeta * zeta
    am2 = a - 2.0  # D = 1 + (a − 2) u + u², N = 1 + a u
    two_a = 2.0 * a
    # 2 N D + a u D, coefficient by coefficient (each a sum of two products at most) …
    s0, s1 = 2.0, (2.0 * am2 + two_a) + a
    s2, s3 = (2.0 + two_a * am2) + a * am2, two_a + a
    # … minus (2u + a − 2) u N = (a − 2) u + (2 + (a − 2) a) u² + 2a u³
    cubic = np.array([s0, s1 - am2, s2 - (2.0 + am2 * a), s3 - two_a])
    roots = np.polynomial.polynomial.polyroots(cubic)
    real = roots[(np.abs(roots.imag) <= 1e-9 * np.abs(roots)) & (roots.real > 0)].real
    if real.size == 0:
        return math.nan
    g = real**2 * (1.0 + a * real) / (1.0 + (am2 + real) * real)  # u² N(u) / D(u), Horner
    return float(math.sqrt(real[int(np.argmax(g))]))


def _window(s: np.ndarray, k: int, window: float, min_points: int) -> slice:
    """Indices within ``window`` (relative) of the sampled peak, widened to ``min_points``."""
    lo = hi = k
    while lo > 0 and s[lo - 1] >= s[k] * (1.0 - window):
        lo -= 1
    while hi < s.size - 1 and s[hi + 1] <= s[k] * (1.0 + window):
        hi += 1
    while hi - lo + 1 < min_points and (lo > 0 or hi < s.size - 1):
        # widen on the side whose next speed is nearer the peak (below first on a tie)
        below = s[k] - s[lo - 1] if lo > 0 else math.inf
        above = s[hi + 1] - s[k] if hi < s.size - 1 else math.inf
        if below <= above:
            lo -= 1
        else:
            hi += 1
    return slice(lo, hi + 1)


def _model_and_jacobian(s, x):
    """Transmitted-force model at log-parameters ``x = (ln C, ln ωn, ln ζ)`` and ∂A/∂x."""
    c, wn, z = np.exp(x)
    u = (s / wn) ** 2
    a = 4.0 * z * z
    n_ = 1.0 + a * u
    d_ = (1.0 - u) ** 2 + a * u
    amp = c * s**2 * np.sqrt(n_ / d_)
    # ∂ln A/∂ln ωn = −u (a/N − (a − 2(1 − u))/D); ∂ln A/∂ln ζ = a u (1/N − 1/D)
    dlnw = -u * (a / n_ - (a - 2.0 * (1.0 - u)) / d_)
    dlnz = a * u * (1.0 / n_ - 1.0 / d_)
    return amp, amp[:, None] * np.stack([np.ones_like(u), dlnw, dlnz], axis=1)


def _levenberg_marquardt(s, a, sig, x0, *, max_iter: int = 200):
    """Weighted least squares of the transmitted-force model: returns (x, J, cost)."""
    x = np.array(x0, dtype=float)
    model, jac = _model_and_jacobian(s, x)
    res = (model - a) / sig
    cost = float(res @ res)
    lam = 1e-3
    for _ in range(max_iter):
        J = jac / sig[:, None]
        A = J.T @ J
        g = J.T @ res
        improved = False
        while lam < 1e12:
            try:
                step = -np.linalg.solve(A + lam * np.diag(np.diag(A)) + 1e-300, g)
            except np.linalg.LinAlgError:
                lam *= 10.0
                continue
            # at most a factor e per parameter and step: keeps ζ and ωn in a physical range
            step = np.clip(step, -1.0, 1.0)
            xn = x + step
            with np.errstate(all="ignore"):
                mn, jn = _model_and_jacobian(s, xn)
                rn = (mn - a) / sig
                cn = float(rn @ rn)
            if np.isfinite(cn) and np.all(np.isfinite(jn)) and cn <= cost:
                improved = True
                done = cost - cn <= 1e-14 * cost or float(np.max(np.abs(step))) < 1e-12
                x, jac, res, cost = xn, jn, rn, cn
                lam = max(lam / 10.0, 1e-12)
                break
            lam *= 10.0
        if not improved or done:
            break
    return x, jac / sig[:, None], cost


def critical_speed_from_fit(
    speeds,
    amplitudes,
    noise_levels=None,
    *,
    window: float = 0.4,
    min_points: int = 5,
) -> ResonanceFit:
    """Critical speed from a sweep by fitting a single-mode imbalance response around its peak.

    Parameters
    ----------
    speeds : array_like
        Spin speeds (any unit > 0, e.g. rpm); sorted here.
    amplitudes : array_like
        Amplitude of the fundamental (1×) at each speed.
    noise_levels : array_like, optional
        rms amplitude noise alone gives in each line's fit (``E|n|² = σ²``, as
        :attr:`~mvtest.dsp.harmonics.Harmonic.noise_amplitude`); the amplitude's own noise is
        ``σ/√2`` (the in-phase half). Weights ``2/σ²``. Default (or any non-finite / non-positive
        value): equal weights, the scale taken from the residuals.
    window : float
        Fit the speeds within ``±window`` (relative) of the sampled peak, so that one mode
        dominates; widened (nearest speeds first) to ``min_points`` when fewer.
    min_points : int
        Fewest speeds for the fit (3 parameters + at least 2 degrees of freedom for the
        residual variance); with fewer in the whole sweep the parabola of
        :func:`critical_speed_from_peak` is used instead.

    Returns
    -------
    ResonanceFit
        The critical speed = the **peak of the fitted amplitude curve** (not ωn), ± 1σ.

    Raises
    ------
    DspError
        Fewer than 3 speeds, the largest amplitude at the first or last speed (no critical
        speed inside the sweep), non-positive speeds, or bad ``window``/``min_points``.

    Notes
    -----
    The model is the force a damped single-mode mount transmits,
    ``A(Ω) = C Ω² |1 + 2iζr| / |1 − r² + 2iζr|``, ``r = Ω/ωn`` (see
    :func:`transmitted_imbalance_response`; the interface force of the wheel is the
    suspension's ``(k + iΩc)`` times its deflection), fitted by Levenberg–Marquardt in
    ``(ln C, ln ωn, ln ζ)``. The peak is at ``ωn r*(ζ)``, ``r*`` the root of a cubic
    (``_peak_ratio``). Its 1σ is propagated from the parameters' covariance ``(JᵀWJ)⁻¹``,
    scaled by ``max(1, χ²/ν)`` with noise levels (the points' noise, or the model misfit when
    that is larger) and by ``χ²/ν`` without. The parabola fallback (``method`` says so, sigmas
    NaN: its error is the ladder's bias, not noise) is used when the sweep has fewer than
    ``min_points`` speeds, or the fit does not converge to a peak inside the window.
    """
    s, a = _sorted_pairs(speeds, amplitudes, "amplitudes")
    if not (isinstance(min_points, int | np.integer) and min_points >= 4):
        raise DspError(f"min_points must be an integer >= 4, got {min_points!r}")
    if not (math.isfinite(float(window)) and float(window) > 0):
        raise DspError(f"window must be a positive number, got {window!r}")
    if np.any(s <= 0):
        raise DspError(f"speeds must be > 0, got {s.min():g}")
    if noise_levels is None:
        sig_all = np.full(s.size, math.nan)
    else:
        sig_raw = np.asarray(noise_levels, dtype=float)
        if sig_raw.shape != np.shape(speeds):
            raise DspError(f"noise_levels {sig_raw.shape} and speeds {s.shape} differ in shape")
        sig_all = sig_raw[np.argsort(np.asarray(speeds, dtype=float), kind="stable")]
    peak = critical_speed_from_peak(s, a)  # validates: ≥ 3 speeds, peak inside the sweep
    k = int(np.argmax(a))
    w = _window(s, k, float(window), int(min_points))
    sw, aw, sigw = s[w], a[w], sig_all[w]
    n = int(sw.size)

    def fallback(note: str) -> ResonanceFit:
        nan = math.nan
        return ResonanceFit(
            peak.speed, nan, peak.amplitude, nan, nan, nan, nan, nan, nan, n,
            float(sw[0]), float(sw[-1]), METHOD_PARABOLA, note,
        )  # fmt: skip

    if n < min_points:
        return fallback(f"{s.size} speeds: the resonance fit needs {min_points}")
    weighted = bool(np.all(np.isfinite(sigw) & (sigw > 0)))
    sig = sigw / math.sqrt(2.0) if weighted else np.ones(n)
    # start: ωn at the sampled peak, ζ from a coarse scan, C by linear least squares
    best = None
    for z0 in (0.02, 0.05, 0.1, 0.2, 0.4):
        for f0 in (0.95, 1.0, 1.05):
            shape = transmitted_imbalance_response(sw, 1.0, f0 * s[k], z0)
            c0 = float(np.sum(aw * shape / sig**2) / np.sum(shape**2 / sig**2))
            cost = float(np.sum(((c0 * shape - aw) / sig) ** 2))
            if c0 > 0 and (best is None or cost < best[0]):
                best = (cost, np.log([c0, f0 * s[k], z0]))
    x, J, cost = _levenberg_marquardt(sw, aw, sig, best[1])
    c, wn, zeta = (float(v) for v in np.exp(x))
    rp = _peak_ratio(zeta)
    if not (np.all(np.isfinite(x)) and math.isfinite(rp)):
        return fallback(f"fitted damping ratio {zeta:.3g} gives no peak")
    sp = wn * rp
    if not sw[0] <= sp <= sw[-1]:
        return fallback(f"fitted peak {sp:.6g} outside the fitted speeds {sw[0]:g}-{sw[-1]:g}")
    dof = n - 3
    chi2 = cost / dof
    try:
        cov = np.linalg.inv(J.T @ J) * (max(1.0, chi2) if weighted else chi2)
    except np.linalg.LinAlgError:
        cov = np.full((3, 3), math.nan)
    if not np.all(np.isfinite(cov)):
        return fallback("singular fit (the speeds do not determine the mode)")
    # ln s_p = ln ωn + ln r*(ζ): gradient (0, 1, d ln r*/d ln ζ), the last by central difference
    h = 1e-4
    dlr = math.log(_peak_ratio(zeta * math.exp(h))) - math.log(_peak_ratio(zeta * math.exp(-h)))
    grad = np.array([0.0, 1.0, dlr / (2.0 * h)])
    var_lnsp = float(grad @ cov @ grad)
    amp = float(transmitted_imbalance_response(sp, c, wn, zeta))
    return ResonanceFit(
        speed=sp,
        speed_sigma=sp * math.sqrt(max(var_lnsp, 0.0)),
        amplitude=amp,
        natural_speed=wn,
        natural_speed_sigma=wn * math.sqrt(max(float(cov[1, 1]), 0.0)),
        damping_ratio=zeta,
        damping_ratio_sigma=zeta * math.sqrt(max(float(cov[2, 2]), 0.0)),
        coefficient=c,
        chi2_per_dof=chi2,
        n_points=n,
        speed_lo=float(sw[0]),
        speed_hi=float(sw[-1]),
        method=METHOD_SDOF_FIT,
    )


# ---------------------------------------------------------------------------------------------
# first detectable line


def first_detectable(
    speeds,
    amplitudes=None,
    noise_levels=None,
    *,
    snr_db=None,
    threshold_db: float = 10.0,
    consecutive: int = 1,
) -> float | None:
    """First speed at which a line stands above the noise by ``threshold_db``.

    Parameters
    ----------
    speeds : array_like
        Speeds of the sweep (any unit); sorted here.
    amplitudes, noise_levels : array_like, optional
        Line amplitude and noise amplitude (same unit) per speed; SNR = 20 log10(amp / noise).
    snr_db : array_like, optional
        The SNR per speed directly (e.g. :attr:`Harmonic.snr_db`), instead of the two above.
    threshold_db : float
        Criterion: SNR ≥ threshold (dB).
    consecutive : int
        The criterion must hold at this many consecutive speed steps; the first of them is
        returned.

    Returns
    -------
    float or None
        The speed, or ``None`` when no step passes.
    """
    if (snr_db is None) == (amplitudes is None and noise_levels is None):
        raise DspError("give either amplitudes and noise_levels, or snr_db (not both)")
    if snr_db is None:
        if amplitudes is None or noise_levels is None:
            raise DspError("amplitudes and noise_levels must be given together")
        amp = np.asarray(amplitudes, dtype=float)
        noise = np.asarray(noise_levels, dtype=float)
        if amp.shape != noise.shape:
            raise DspError(f"amplitudes {amp.shape} and noise_levels {noise.shape} differ in shape")
        if np.any(noise <= 0):
            raise DspError("noise_levels must be positive")
        with np.errstate(divide="ignore"):
            snr = 20.0 * np.log10(np.abs(amp) / noise)
    else:
        snr = np.asarray(snr_db, dtype=float)
    if np.any(np.isnan(snr)):
        raise DspError(f"snr has {int(np.count_nonzero(np.isnan(snr)))} NaN value(s)")
    # −inf (a zero amplitude) is a legitimate SNR: clip it for the finiteness check only
    s, snr = _sorted_pairs(speeds, np.maximum(snr, -1e300), "snr")
    if isinstance(consecutive, bool) or int(consecutive) != consecutive or consecutive < 1:
        raise DspError(f"consecutive must be a positive integer, got {consecutive!r}")
    k = int(consecutive)
    ok = snr >= float(threshold_db)
    run = 0
    for i, passed in enumerate(ok):
        run = run + 1 if passed else 0
        if run == k:
            return float(s[i - k + 1])
    return None


@dataclass(frozen=True)
class LineLaw:
    """A line's amplitude law ``z(Ω) = C Ω^p`` fitted over a sweep (see :func:`fit_line_law`).

    Parameters
    ----------
    coefficient : complex
        C (signal unit · s^p); complex when fitted coherently, else real ≥ 0.
    exponent : float
        p.
    coherent : bool
        Whether the complex amplitudes (shared phase origin) were fitted.
    chi2_per_dof : float
        ``Σ |z − C Ω^p|² / σ² / (n − 1)`` (coherent) — about 1 when the law holds and the
        noise levels are right; NaN for the incoherent fit.
    n_points : int
        Points used.
    """

    coefficient: complex
    exponent: float
    coherent: bool
    chi2_per_dof: float
    n_points: int

    def amplitude(self, omega_rad_s) -> np.ndarray:
        """The law's amplitude ``|C| Ω^p`` at the given speeds (rad/s)."""
        return abs(self.coefficient) * np.asarray(omega_rad_s, dtype=float) ** self.exponent


def fit_line_law(
    omega_rad_s, amplitudes, noise_levels, *, exponent: float = 2.0, coherent: bool = True
) -> LineLaw:
    """Weighted least-squares fit of a line's law ``z = C Ω^p`` over a sweep.

    Parameters
    ----------
    omega_rad_s : array_like
        Spin speeds Ω (rad/s), shape (n,).
    amplitudes : array_like
        Line amplitudes, complex (phases from one origin, e.g. the tacho) for ``coherent``,
        else magnitudes; shape (n,).
    noise_levels : array_like
        rms amplitude noise alone gives in each line's fit (``E|n|² = σ²``), shape (n,).
    exponent : float
        p (2 for an imbalance: F = m r Ω²).
    coherent : bool
        Fit the complex amplitudes: ``C = Σ w z Ω^p / Σ w Ω^{2p}``, ``w = 1/σ²`` — unbiased,
        the noise averages out in amplitude. Otherwise fit the powers with the noise bias
        removed, ``|C|² = Σ w (|z|² − σ²) Ω^{2p} / Σ w Ω^{4p}``, ``w = 1/σ⁴`` (clipped at 0).

    Returns
    -------
    LineLaw
    """
    w = np.asarray(omega_rad_s, dtype=float)
    z = np.asarray(amplitudes, dtype=complex if coherent else float)
    sig = np.asarray(noise_levels, dtype=float)
    if not (w.ndim == 1 and z.shape == w.shape == sig.shape):
        raise DspError(
            f"omega {w.shape}, amplitudes {z.shape} and noise_levels {sig.shape} must be equal "
            "1-D shapes"
        )
    use = np.isfinite(w) & np.isfinite(z) & np.isfinite(sig) & (sig > 0) & (w > 0)
    n = int(np.count_nonzero(use))
    if n < 2:
        raise DspError(f"{n} usable point(s) (finite, positive speed and noise): need 2")
    x = w[use] ** float(exponent)
    zz, s2 = z[use], sig[use] ** 2
    if coherent:
        c = complex(np.sum(zz * x / s2) / np.sum(x * x / s2))
        chi2 = float(np.sum(np.abs(zz - c * x) ** 2 / s2) / (n - 1))
    else:
        p = np.abs(zz) ** 2 - s2
        c2 = float(np.sum(p * x**2 / s2**2) / np.sum(x**4 / s2**2))
        c, chi2 = complex(math.sqrt(max(c2, 0.0))), math.nan
    return LineLaw(c if coherent else complex(abs(c)), float(exponent), bool(coherent), chi2, n)


# ---------------------------------------------------------------------------------------------
# empirical harmonic model (Masterson & Miller)


@dataclass(frozen=True)
class HarmonicModelTerm:
    """One order of the empirical model ``F = C Ω²`` at ``order × spin``.

    Parameters
    ----------
    order : float
        Harmonic order h_i.
    coefficient : float
        C_i (signal unit · s², e.g. N s² with Ω in rad/s).
    r_squared : float
        Coefficient of determination against the mean (can be negative for a poor fit).
    max_speed_rad_s : float
        Upper speed bound used (rad/s); points above it were left out.
    n_points : int
        Points used.
    """

    order: float
    coefficient: float
    r_squared: float
    max_speed_rad_s: float
    n_points: int


def fit_harmonic_model(
    omega_rad_s,
    amplitudes,
    orders: Sequence[float] = (1.0,),
    *,
    max_speed_rad_s: float | None = None,
) -> list[HarmonicModelTerm]:
    """Least-squares fit of ``F_i = C_i Ω²`` per order (through the origin in Ω²).

    Parameters
    ----------
    omega_rad_s : array_like
        Spin speeds Ω (rad/s), shape (n,).
    amplitudes : array_like
        Line amplitudes, shape (n,) for one order or (orders, n).
    orders : sequence of float
        The orders h_i of the rows of ``amplitudes``.
    max_speed_rad_s : float, optional
        Use only Ω ≤ this bound (below the first critical speed); default all.

    Returns
    -------
    list of HarmonicModelTerm
        ``C = Σ Ω² F / Σ Ω⁴`` and ``r² = 1 − Σ(F − CΩ²)² / Σ(F − mean F)²`` per order.
    """
    w = np.asarray(omega_rad_s, dtype=float)
    amp = np.atleast_2d(np.asarray(amplitudes, dtype=float))
    orders = tuple(float(o) for o in orders)
    if w.ndim != 1 or amp.shape != (len(orders), w.size):
        raise DspError(
            f"amplitudes must have shape (orders={len(orders)}, speeds={w.size}), got {amp.shape}"
        )
    bound = math.inf if max_speed_rad_s is None else float(max_speed_rad_s)
    use = (w <= bound) & np.isfinite(w)
    n = int(np.count_nonzero(use))
    if n < 2:
        raise DspError(
            f"{n} speed(s) at or below the bound {bound:g} rad/s: need at least 2 to fit C Ω²"
        )
    x = w[use] ** 2
    out = []
    for o, row in zip(orders, amp, strict=True):
        y = row[use]
        if not np.all(np.isfinite(y)):
            raise DspError(f"order {o:g}: amplitudes must be finite")
        c = float(np.dot(x, y) / np.dot(x, x))
        ss_res = float(np.sum((y - c * x) ** 2))
        ss_tot = float(np.sum((y - y.mean()) ** 2))
        r2 = 1.0 - ss_res / ss_tot if ss_tot > 0 else (1.0 if ss_res == 0 else -math.inf)
        out.append(
            HarmonicModelTerm(o, c, r2, float(np.max(w[use])) if bound == math.inf else bound, n)
        )
    return out


# ---------------------------------------------------------------------------------------------
# cascade


@dataclass(frozen=True)
class Cascade:
    """Speed × frequency matrix of spectra (Figs. 14–15).

    Parameters
    ----------
    speed : numpy.ndarray
        Speeds (caller's unit), shape (n,), increasing.
    frequency_hz : numpy.ndarray
        Common frequency grid (Hz), shape (m,).
    values : numpy.ndarray
        Shape (n, m), of ``kind`` in ``unit``.
    kind, unit : str
        As the input spectra.
    """

    speed: np.ndarray
    frequency_hz: np.ndarray
    values: np.ndarray
    kind: str
    unit: str


def cascade_matrix(speeds, spectra: Sequence[Spectrum], *, frequency_hz=None) -> Cascade:
    """Stack single-channel spectra into a speed × frequency matrix.

    Parameters
    ----------
    speeds : array_like
        Speed of each spectrum (any unit); rows are sorted by it.
    spectra : sequence of Spectrum
        Same kind and unit, one channel each.
    frequency_hz : array_like, optional
        Common grid. Default: the input grid when all agree, else the finest grid among them
        cut to the lowest maximum frequency; spectra on other grids are interpolated linearly.
    """
    s = np.asarray(speeds, dtype=float)
    spectra = list(spectra)
    if s.ndim != 1 or s.size != len(spectra) or s.size == 0:
        raise DspError(
            f"need one speed per spectrum, got {s.size} speeds for {len(spectra)} spectra"
        )
    kinds = {sp.kind for sp in spectra}
    units = {sp.unit for sp in spectra}
    if len(kinds) > 1 or len(units) > 1:
        raise DspError(f"spectra mix kinds {sorted(kinds)} / units {sorted(units)}")
    for i, sp in enumerate(spectra):
        if sp.values.ndim != 1:
            raise DspError(f"spectrum {i} has {sp.values.shape[0]} channels; give one channel each")
    if frequency_hz is not None:
        grid = np.asarray(frequency_hz, dtype=float)
    elif all(
        sp.frequency_hz.shape == spectra[0].frequency_hz.shape
        and np.array_equal(sp.frequency_hz, spectra[0].frequency_hz)
        for sp in spectra
    ):
        grid = spectra[0].frequency_hz
    else:
        finest = min(spectra, key=lambda sp: sp.resolution_hz)
        fmax = min(sp.frequency_hz[-1] for sp in spectra)
        grid = finest.frequency_hz[finest.frequency_hz <= fmax]
    rows = np.array(
        [
            sp.values
            if np.array_equal(sp.frequency_hz, grid)
            else np.interp(grid, sp.frequency_hz, sp.values, left=np.nan, right=np.nan)
            for sp in spectra
        ]
    )
    order = np.argsort(s, kind="stable")
    return Cascade(s[order], np.array(grid), rows[order], kinds.pop(), units.pop())
