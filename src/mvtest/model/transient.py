"""Transient response of the wheel through a speed sweep: time integration of the model.

The equation of motion ``M q̈ + (C + Ω(t)·G₁) q̇ + K q = f(t)`` (:mod:`mvtest.model.matrices`)
is linear and time-varying: the gyroscopic matrix follows the spin speed. During a run-up or a
coast-down the spin speed is ``Ω(t) = Ω₀ + α t`` (linear in speed, α in rad/s²) and the spin
angle ``ψ(t) = ψ₀ + Ω₀ t + ½ α t²``.

Forcing (flywheel DOF, the same complex amplitudes as :func:`mvtest.model.imbalance_forcing`,
real force ``Re(A e^{i h ψ})``):

* imbalance (static ``ms rs + me re`` and dynamic ``md rd h``): a mass at angle ψ whose
  position is ``e·(−sin ψ, cos ψ)``; its inertia force on the rotor is ``−m ρ̈`` =
  ``m e Ω² (−sin ψ, cos ψ) + m e Ω̇ (cos ψ, sin ψ)``: the centrifugal term plus the tangential
  Ω̇ term, i.e. the steady-state amplitude scaled by ``(Ω² − i Ω̇)`` instead of ``Ω²`` (the
  dynamic imbalance's rotating moment alike);
* forward-rotating harmonic forces ``C Ω² e^{i φ}`` at order h (motor, bearings), on x and y
  of the flywheel like the static imbalance;
* an optional sampled force (e.g. broadband), linearly interpolated between samples.

Method: the classical 4th-order Runge–Kutta scheme on the first-order form
``ẋ = A(Ω(t)) x + b(t)``, ``x = (q, q̇)``, with ``m`` sub-steps per sample; Ω(t) and the forcing
are evaluated exactly at every stage time (no frozen speed). The sub-step is chosen so that
``|λ|_max h ≤ 0.25`` for the largest eigenvalue of A over the sweep: RK4's relative amplitude
and phase error per step is then below ``(λh)⁵/120 ≈ 1e-5`` for the fastest mode and below
1e-8 for the 1× line (λh ≈ 0.06 at 60 Hz and 1024 Hz × 6 sub-steps). It conserves the energy
of the undamped, unforced system to ~1e-9 per second (tests/test_model_transient.py), which a
time-varying gyroscopic term must not change (``q̇ᵀ G₁ q̇ = 0``).

The response is the full transient (not a succession of steady states): a fast sweep shows the
resonance peak delayed (at a lower speed on a coast-down, a higher one on a run-up) and lowered.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from mvtest.errors import ConfigError
from mvtest.model.matrices import COUPLED_DOF, GROUNDED_DOF, interface_operators, system_parts
from mvtest.model.params import WheelParams
from mvtest.model.response import harmonic_response, imbalance_forcing

__all__ = ["TransientResponse", "sweep_response"]

#: Largest |λ|·h of a sub-step (λ: eigenvalue of the first-order system matrix): see the module.
MAX_LAMBDA_H = 0.25


@dataclass(frozen=True)
class TransientResponse:
    """The wheel's response through a sweep, at the sample times.

    Attributes
    ----------
    t_s : numpy.ndarray
        (n,) sample times, s.
    speed_rad_s : numpy.ndarray
        (n,) spin speed Ω(t), rad/s.
    angle_rad : numpy.ndarray
        (n,) spin angle ψ(t), rad.
    q, qd, qdd : numpy.ndarray
        (n, ndof) displacements (m, rad), velocities and accelerations (SI), DOF order of
        ``dof_names``.
    interface_loads : numpy.ndarray
        (n, 5) Fx, Fy, Fz (N), Mx, My (N·m): ``k·(B q) + c·(B q̇)``, the load the wheel applies on
        the ground / seismic mass at the interface point (as
        :func:`mvtest.model.imbalance_response`).
    dof_names : tuple of str
    substeps : int
        RK4 sub-steps per sample used.
    """

    t_s: np.ndarray
    speed_rad_s: np.ndarray
    angle_rad: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    interface_loads: np.ndarray
    dof_names: tuple[str, ...]
    substeps: int


def _forcing_terms(
    p: WheelParams,
    ndof: int,
    imbalance: str | None,
    harmonics: Sequence[tuple[float, float, float]],
) -> list[tuple[float, np.ndarray, bool]]:
    """``(order, amplitude per Ω², imbalance?)`` of each rotating force."""
    terms = []
    if imbalance is not None:
        terms.append((1.0, imbalance_forcing(p, np.array([1.0]), ndof, imbalance)[0], True))
    for order, C, phase in harmonics:
        a = np.zeros(ndof, dtype=complex)
        amp = C * np.exp(1j * phase)
        a[0], a[1] = 1j * amp, amp  # forward-rotating, like the static imbalance
        terms.append((float(order), a, False))
    return terms


def sweep_response(
    p: WheelParams,
    system: str,
    t_s: np.ndarray,
    speed_start_rad_s: float,
    accel_rad_s2: float,
    *,
    psi0: float = 0.0,
    imbalance: str | None = "both",
    harmonics: Sequence[tuple[float, float, float]] = (),
    force: np.ndarray | None = None,
    cutoff_hz: float | None = None,
    substeps: int | None = None,
    initial: str | np.ndarray = "steady",
) -> TransientResponse:
    """Integrate the wheel model through a linear speed sweep.

    Parameters
    ----------
    p : WheelParams
        Wheel parameters (SI).
    system : {'grounded', 'coupled'}
        Wheel on rigid ground (5 DOF) or on the free–free seismic mass (10 DOF).
    t_s : numpy.ndarray
        (n,) uniformly spaced sample times, s (``t_s[0]`` is the sweep's start, Ω = Ω₀).
    speed_start_rad_s : float
        Ω₀ ≥ 0, rad/s.
    accel_rad_s2 : float
        α = dΩ/dt, rad/s² (negative: coast-down); Ω(t) must stay ≥ 0 over ``t_s``.
    psi0 : float
        Spin angle at ``t_s[0]``, rad.
    imbalance : {'static', 'dynamic', 'both'} or None
        Which imbalance forces the wheel (None: none).
    harmonics : sequence of (order, C_N_s2, phase_rad)
        Forward-rotating flywheel forces ``C Ω² e^{iφ}`` at ``order`` × ψ.
    force : numpy.ndarray, optional
        (n, ndof) further forcing at the sample times (N, N·m), linearly interpolated.
    cutoff_hz : float, optional
        A rotating force whose frequency ``order·Ω/2π`` is at or above this is left out at that
        instant (the DAQ's anti-alias filter would remove its response).
    substeps : int, optional
        RK4 sub-steps per sample (default: the least with ``|λ|_max h ≤`` :data:`MAX_LAMBDA_H`).
    initial : {'steady', 'rest'} or numpy.ndarray
        Start from the steady-state response at Ω₀ (no start transient), at rest, or from the
        given state ``(q, q̇)`` (2·ndof,).

    Returns
    -------
    TransientResponse

    Raises
    ------
    ConfigError
        Bad times, a speed that goes negative, an unknown ``initial``.
    """
    t = np.asarray(t_s, dtype=float)
    if t.ndim != 1 or t.size < 2:
        raise ConfigError("sweep_response: t_s must be a 1-D array of at least 2 times")
    h = float(t[1] - t[0])
    if not h > 0 or not np.allclose(np.diff(t), h, rtol=1e-9, atol=1e-12 * abs(t[-1])):
        raise ConfigError("sweep_response: t_s must be increasing and uniformly spaced")
    state0 = None if isinstance(initial, str) else np.asarray(initial, dtype=float)
    if state0 is None and initial not in ("steady", "rest"):
        raise ConfigError(f"sweep_response: initial must be 'steady' or 'rest', got {initial!r}")
    dur = t[-1] - t[0]
    om0, alpha = float(speed_start_rad_s), float(accel_rad_s2)
    if om0 < 0 or om0 + alpha * dur < -1e-9 * max(om0, 1.0):
        raise ConfigError(
            f"sweep_response: the speed must stay >= 0 (from {om0:g} rad/s at "
            f"{alpha:g} rad/s² for {dur:g} s)"
        )
    M, C, G1, K = system_parts(p, system)
    ndof = M.shape[0]
    Minv = np.linalg.inv(M)  # diagonal: exact
    A0 = np.zeros((2 * ndof, 2 * ndof))
    A0[:ndof, ndof:] = np.eye(ndof)
    A0[ndof:, :ndof] = -Minv @ K
    A0[ndof:, ndof:] = -Minv @ C
    A1 = np.zeros_like(A0)
    A1[ndof:, ndof:] = -Minv @ G1
    if substeps is None:
        top = max(om0, om0 + alpha * dur)
        lam = max(np.max(np.abs(np.linalg.eigvals(A0 + w * A1))) for w in (0.0, top))
        substeps = max(1, math.ceil(lam * h / MAX_LAMBDA_H))
    m = int(substeps)
    hs = h / m

    # Ω, ψ and the forcing at every stage time: t0 + j·hs/2, j = 0 … 2m(n−1)
    tau = np.arange(2 * m * (t.size - 1) + 1) * (0.5 * hs)
    om = om0 + alpha * tau
    om = np.maximum(om, 0.0)  # a coast-down to exactly 0: no last-bit negative speed
    psi = psi0 + om0 * tau + 0.5 * alpha * tau**2
    terms = _forcing_terms(p, ndof, imbalance, harmonics)
    g = np.zeros((tau.size, ndof))
    for order, a, is_imb in terms:
        scale = om**2 - 1j * alpha if is_imb else om**2 + 0j  # (Ω² − iΩ̇): module docstring
        if is_imb:
            scale = np.where(om > 0, scale, 0.0)  # at rest the imbalance exerts nothing
        if cutoff_hz is not None:
            scale = np.where(order * om / (2 * math.pi) < cutoff_hz, scale, 0.0)
        g += np.real((scale * np.exp(1j * order * psi))[:, None] * a[None, :])
    if force is not None:
        fs = np.asarray(force, dtype=float)
        if fs.shape != (t.size, ndof):
            raise ConfigError(f"sweep_response: force must be ({t.size}, {ndof}), got {fs.shape}")
        pos = tau / h
        k = np.minimum(pos.astype(int), t.size - 2)
        w = (pos - k)[:, None]
        g += (1.0 - w) * fs[k] + w * fs[k + 1]
    b = np.zeros((tau.size, 2 * ndof))
    b[:, ndof:] = g @ Minv.T

    x = np.zeros(2 * ndof)
    if state0 is not None:
        if state0.shape != x.shape:
            raise ConfigError(
                f"sweep_response: an initial state must be ({x.size},), got {state0.shape}"
            )
        x = state0.copy()
    elif initial == "steady" and om0 > 0:
        for order, a, _ in terms:
            if cutoff_hz is not None and order * om0 / (2 * math.pi) >= cutoff_hz:
                continue
            amp = a * om0**2
            Q = harmonic_response(p, np.array([om0]), np.array([order * om0]), amp[None], system)
            ph = np.exp(1j * order * psi0)
            x[:ndof] += np.real(Q[0] * ph)
            x[ndof:] += np.real(1j * order * om0 * Q[0] * ph)

    X = np.empty((t.size, 2 * ndof))
    X[0] = x
    A1x = A1[ndof:, ndof:]  # only the velocity block of A1 is non-zero
    # RK4 is linear in (x, b): one sample (m sub-steps) is x ← P_i x + r_i. P_i and r_i are
    # formed for blocks of samples at once (batched matrix products), then applied in order:
    # one 20×20 product per sample in Python instead of ~30 numpy calls per sub-step.
    n2 = 2 * ndof
    eye = np.eye(n2)
    half = 0.5 * hs
    block = 512
    for i0 in range(1, t.size, block):
        i1 = min(i0 + block, t.size)
        ns = i1 - i0
        js = 2 * m * (i0 - 1) + 2 * np.arange(ns * m)  # stage index at each sub-step start
        Aa = A0[None] + om[js][:, None, None] * A1[None]
        Am = A0[None] + om[js + 1][:, None, None] * A1[None]
        Ae = A0[None] + om[js + 2][:, None, None] * A1[None]
        ba, bm, be = b[js], b[js + 1], b[js + 2]
        K1, c1 = Aa, ba
        K2 = Am + half * (Am @ K1)
        c2 = half * np.einsum("sij,sj->si", Am, c1) + bm
        K3 = Am + half * (Am @ K2)
        c3 = half * np.einsum("sij,sj->si", Am, c2) + bm
        K4 = Ae + hs * (Ae @ K3)
        c4 = hs * np.einsum("sij,sj->si", Ae, c3) + be
        P = eye + (hs / 6.0) * (K1 + 2.0 * (K2 + K3) + K4)
        r = (hs / 6.0) * (c1 + 2.0 * (c2 + c3) + c4)
        P = P.reshape(ns, m, n2, n2)
        r = r.reshape(ns, m, n2)
        Ps, rs = P[:, 0], r[:, 0]
        for k in range(1, m):  # compose the sub-steps of each sample
            Ps = P[:, k] @ Ps
            rs = np.einsum("sij,sj->si", P[:, k], rs) + r[:, k]
        for i in range(ns):
            x = Ps[i] @ x + rs[i]
            X[i0 + i] = x
    q, qd = X[:, :ndof], X[:, ndof:]
    samp = slice(0, None, 2 * m)
    om_s, b_s = om[samp], b[samp]
    qdd = q @ A0[ndof:, :ndof].T + qd @ A0[ndof:, ndof:].T + b_s[:, ndof:]
    qdd += om_s[:, None] * (qd @ A1x.T)
    B, kel, cel = interface_operators(p, system)
    loads = kel[None] * (q @ B.T) + cel[None] * (qd @ B.T)
    return TransientResponse(
        t_s=t,
        speed_rad_s=om_s,
        angle_rad=psi[samp],
        q=q,
        qd=qd,
        qdd=qdd,
        interface_loads=loads,
        dof_names=GROUNDED_DOF if system == "grounded" else COUPLED_DOF,
        substeps=m,
    )
