"""The physics of a simulated run: model responses → sensor signals (SI), and the truth.

Everything deterministic comes from :mod:`mvtest.model`: the 1× imbalance response
(:func:`mvtest.model.imbalance_response`), and, for the motor/bearing harmonics and the
broadband excitation, the frequency response ``(K − ω²M + iω(C + G(Ω)))⁻¹`` of the same matrices
(:func:`mvtest.model.harmonic_response`, batched over frequency) with the forcing on the flywheel
DOF. Interface loads at any frequency ω are the suspension element loads ``(k + iωc)·B q``
(:func:`mvtest.model.matrices.interface_operators`), the same expression the model uses at 1×.

Kinematics of the seismic body (rig frame, body c.m. C, heights z above C):

* ``yz`` run: lateral accelerometer at height z reads ``ÿ_c − z θ̈_c``; an axial one at lateral
  offset y reads ``z̈_c + y θ̈_c``.
* ``xz`` run (wheel turned 90° about its axis: rig y = wheel x, rotation about the rig's x =
  rotation about the wheel's −y): lateral ``ẍ_c + z φ̈_c``, axial at rig y: ``z̈_c − y φ̈_c``.
  Eq. 28 on an xz run therefore returns (F_x, −M_y).

a1 sits d1 below the system c.m. (height ``e − d1`` above C), a2 at the interface (height
``l``), a3/a4 at the interface level at rig y = ±d3.

Phase convention: every periodic component of order h is ``Re(A·e^{i h ψ(t)})`` with the spin
angle ψ = 0 at the tacho's rising edge (its 50 % crossing), ψ(t) = ψ₀ + Ω t with ψ₀ ∈ (−2π, 0]
so that the first rising edge is at t = −ψ₀/Ω (possibly after the record ends at very low
speed). The model's amplitudes (spin angle 0 at t = 0) are therefore tacho-referenced as they are.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mvtest.model import WheelParams, harmonic_response, imbalance_response
from mvtest.model.matrices import interface_operators, system_parts
from mvtest.simulate.rig import RigConfig
from mvtest.units import STANDARD_GRAVITY

__all__ = [
    "Geometry",
    "RunSignals",
    "accel_asd",
    "accel_from_body",
    "derive_rigid_wheel",
    "flywheel_plane_frequencies",
    "interface_loads",
    "kistler_channels",
    "rig_geometry",
    "synthesize_run",
    "synthesize_sweep",
    "sweep_pulse_times",
    "SweepSignals",
    "LOAD_NAMES",
    "ACCEL_NAMES",
    "KISTLER_NAMES",
]

#: Interface load components, in the order of the truth and of :func:`interface_loads`.
LOAD_NAMES = ("Fx", "Fy", "Fz", "Mx", "My")
ACCEL_NAMES = ("a1", "a2", "a3", "a4")
#: Kistler 9253B12 channel names (manifest sensor names) and their raw-file sources.
KISTLER_NAMES = ("fx12", "fx34", "fy14", "fy23", "fz1", "fz2", "fz3", "fz4")
#: Fraction of the sample rate above which the DAQ's anti-alias filter removes a component.
AA_FRACTION = 0.45


# ---- geometry ----------------------------------------------------------------------------


@dataclass(frozen=True)
class Geometry:
    """The seismic rig in the two descriptions reduce uses (whole system, seismic body).

    Attributes
    ----------
    Ms, Isxx, Isyy, Iszz : float
        Whole suspended system (wheel + seismic body): kg, kg·m² about the system c.m.
    d1, d2, d3 : float
        a1 lies d1 below the system c.m., a2 d2 above it (at the interface), a3/a4 at ±d3, m.
    e : float
        The system c.m. lies e above the seismic body's c.m. C, m.
    body_mass, body_Ixx, body_Iyy : float
        The seismic body alone, about its own c.m.
    z1, z2 : float
        Heights of a1 and a2 above C, m.
    """

    Ms: float
    Isxx: float
    Isyy: float
    Iszz: float
    d1: float
    d2: float
    d3: float
    e: float
    body_mass: float
    body_Ixx: float
    body_Iyy: float
    z1: float
    z2: float

    def manifest_dict(self) -> dict[str, float]:
        """The ``[rig.seismic]`` keys of docs/manifest.md."""
        return {
            "Ms_kg": self.Ms,
            "Isxx_kg_m2": self.Isxx,
            "Isyy_kg_m2": self.Isyy,
            "Iszz_kg_m2": self.Iszz,
            "d1_m": self.d1,
            "d2_m": self.d2,
            "d3_m": self.d3,
            "body_mass_kg": self.body_mass,
            "body_Ixx_kg_m2": self.body_Ixx,
            "body_Iyy_kg_m2": self.body_Iyy,
            "body_cm_below_system_cm_m": self.e,
        }


def rig_geometry(p: WheelParams, rig: RigConfig) -> Geometry:
    """Whole-system and body inertias and accelerometer distances for wheel ``p`` on the rig.

    The interface lies l above C and the flywheel c.m. d above the interface, so the system c.m.
    lies ``e = Mw(l + d)/(Mw + Mc)`` above C; ``Isxx = Icxx + Mc e² + Ir + Mw(l + d − e)²``
    (parallel axes), ``d2 = l − e``; ``Iszz = Iczz + Iz`` (the flywheel is on the axis).
    """
    s = p.seismic
    if s is None:
        raise ValueError("rig_geometry needs a wheel with a seismic mass")
    Ms = p.Mw + s.Mc
    e = p.Mw * (s.l + p.d) / Ms
    arm = s.l + p.d - e
    Isxx = s.Icxx + s.Mc * e**2 + p.Ir + p.Mw * arm**2
    Isyy = s.Icyy + s.Mc * e**2 + p.Ir + p.Mw * arm**2
    d1 = rig.d1_m
    return Geometry(
        Ms=Ms,
        Isxx=Isxx,
        Isyy=Isyy,
        Iszz=rig.Iczz_kg_m2 + p.Iz,
        d1=d1,
        d2=s.l - e,
        d3=rig.d3_m,
        e=e,
        body_mass=s.Mc,
        body_Ixx=s.Icxx,
        body_Iyy=s.Icyy,
        z1=e - d1,
        z2=s.l,
    )


def accel_from_body(body_acc: np.ndarray, plane: str, g: Geometry) -> np.ndarray:
    """Accelerometer readings a1..a4 from seismic-body accelerations.

    Parameters
    ----------
    body_acc : numpy.ndarray
        (..., 5) accelerations of (x_c, y_c, z_c, θ_c, φ_c), m/s² and rad/s² (real or complex).
    plane : {'yz', 'xz'}
        Which wheel plane the rig's lateral axis sees (module docstring).
    g : Geometry
        The rig.

    Returns
    -------
    numpy.ndarray
        (..., 4) a1..a4, m/s², in the sensors' positive directions (rig y, z).
    """
    x, y, z, th, ph = (body_acc[..., k] for k in range(5))
    if plane == "yz":
        cols = (y - g.z1 * th, y - g.z2 * th, z + g.d3 * th, z - g.d3 * th)
    elif plane == "xz":
        cols = (x + g.z1 * ph, x + g.z2 * ph, z - g.d3 * ph, z + g.d3 * ph)
    else:
        raise ValueError(f"plane must be 'yz' or 'xz', got {plane!r}")
    return np.stack(cols, axis=-1)


def interface_loads(p: WheelParams, system: str, q: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """Interface loads (Fx, Fy, Fz, Mx, My) of harmonic DOF amplitudes ``q`` at frequency ω.

    ``(k + iωc)·B q`` — the load the wheel applies on the ground / seismic mass, moments about
    the interface point (N, N·m). ``q`` is (n, ndof), ``omega`` (n,) rad/s.
    """
    B, k, c = interface_operators(p, system)
    return (k[None] + 1j * np.asarray(omega)[:, None] * c[None]) * (q @ B.T)


def kistler_channels(loads: np.ndarray, a: float, b: float, az0: float) -> np.ndarray:
    """Distribute interface loads over the 8 Kistler channels (one consistent distribution).

    The table reads in Kistler's frame (z down into the table; docs/manifest.md): the wheel
    frame (z up) is turned half a turn about x, so ``(Fx, Fy, Fz)_K = (Fx, −Fy, −Fz)`` and
    ``(Mx, My, Mz)_K = (Mx, −My, −Mz)``.

    Parameters
    ----------
    loads : numpy.ndarray
        (..., 6) Fx, Fy, Fz (N), Mx, My, Mz (N·m) in the wheel frame, moments about the top
        surface centre (the interface).
    a, b : float
        Sensor offsets along x and y, m (sensor 1 at (+a, +b), 2 (−a, +b), 3 (−a, −b),
        4 (+a, −b), Kistler's frame).
    az0 : float
        Top-surface offset as Kistler prints it, m: negative, the top lies at z_K = az0 above
        the sensor plane (Kistler: Mx' = Mx + Fy·az0, My' = My − Fx·az0).

    Returns
    -------
    numpy.ndarray
        (..., 8) fx12, fx34, fy14, fy23, fz1, fz2, fz3, fz4 (N), Kistler's signs; Eq. 20 and
        Kistler's moment equations give the loads back exactly.
    """
    Fx, Fy, Fz = loads[..., 0], -loads[..., 1], -loads[..., 2]  # Kistler's frame
    Mxp, Myp, Mz = loads[..., 3], -loads[..., 4], -loads[..., 5]
    Mx = Mxp - Fy * az0  # about the sensor-plane origin
    My = Myp + Fx * az0
    fx12 = Fx / 2 - Mz / (4 * b)
    fx34 = Fx / 2 + Mz / (4 * b)
    fy14 = Fy / 2 + Mz / (4 * a)
    fy23 = Fy / 2 - Mz / (4 * a)
    mx, my = Mx / (4 * b), My / (4 * a)
    fz1 = Fz / 4 + mx - my
    fz2 = Fz / 4 + mx + my
    fz3 = Fz / 4 - mx + my
    fz4 = Fz / 4 - mx - my
    return np.stack((fx12, fx34, fy14, fy23, fz1, fz2, fz3, fz4), axis=-1)


# ---- the rigid wheel and mode frequencies ------------------------------------------------


def flywheel_plane_frequencies(p: WheelParams, system: str) -> dict[str, list[float]]:
    """Standstill (Ω = 0) undamped frequencies per plane, Hz, rigid-body roots dropped.

    Returns ``{"xz": [lo, hi], "yz": [lo, hi], "axial": [f]}``. At standstill the planes
    decouple, so each is a small symmetric eigenproblem of (K, M) on that plane's DOF.
    """
    M, _, _, K = system_parts(p, system)
    if system == "grounded":
        sets = {"xz": [0, 4], "yz": [1, 3], "axial": [2]}
    else:
        sets = {"xz": [0, 4, 5, 9], "yz": [1, 3, 6, 8], "axial": [2, 7]}
    out = {}
    for name, idx in sets.items():
        Ks, Ms = K[np.ix_(idx, idx)], M[np.ix_(idx, idx)]
        lam = np.linalg.eigvals(np.linalg.solve(Ms, Ks)).real
        scale = max(abs(lam).max(), 1.0)
        lam = np.sort(lam[lam > 1e-9 * scale])  # drop the free-free rigid-body roots
        out[name] = [float(math.sqrt(v) / (2 * math.pi)) for v in lam]
    return out


def derive_rigid_wheel(
    flex: WheelParams, lateral_mode_hz: float, axial_mode_hz: float, damping_ratio: float
) -> WheelParams:
    """The rigid-suspension wheel: the flexible one with a stiff, well-damped suspension.

    Lateral and rocking stiffnesses (both planes) scale by one factor s so that the upper yz
    lateral mode on the seismic mass moves to ``lateral_mode_hz`` (mass unchanged and K ∝ s, so
    every lateral frequency scales by √s exactly and the cable anisotropy is kept); kz scales so
    the axial mode lands on ``axial_mode_hz``. Damping is stiffness-proportional with
    ``β = 2ζ/(2π·lateral_mode_hz)``, i.e. ζ at the upper lateral mode (a broad 200–400 Hz bump).
    """
    f = flywheel_plane_frequencies(flex, "coupled")
    s = (lateral_mode_hz / f["yz"][-1]) ** 2
    sz = (axial_mode_hz / f["axial"][0]) ** 2
    beta = 2.0 * damping_ratio / (2.0 * math.pi * lateral_mode_hz)
    kt_x, kt_y, kr_x, kr_y = (s * v for v in (flex.kt_x, flex.kt_y, flex.kr_x, flex.kr_y))
    kz = sz * flex.kz
    return flex.with_(
        name=f"{flex.name} (rigid suspension)".strip(),
        kt_x=kt_x,
        kt_y=kt_y,
        kr_x=kr_x,
        kr_y=kr_y,
        kz=kz,
        ct_x=beta * kt_x,
        ct_y=beta * kt_y,
        cr_x=beta * kr_x,
        cr_y=beta * kr_y,
        cz=beta * kz,
    )


# ---- noise shapes ------------------------------------------------------------------------


def accel_asd(f_hz: np.ndarray, n0: float, corner_hz: float, highpass_hz: float) -> np.ndarray:
    """Accelerometer noise ASD ``n0·sqrt(1 + (fc/f)²)·hp(f)``, m/s²/√Hz (0 at DC)."""
    f = np.asarray(f_hz, dtype=float)
    out = np.zeros_like(f)
    pos = f > 0
    r = (f[pos] / highpass_hz) ** 2
    out[pos] = n0 * np.sqrt(1.0 + (corner_hz / f[pos]) ** 2) * r / (1.0 + r)
    return out


def _colored(
    rng: np.random.Generator, asd: np.ndarray, n: int, fs: float, count: int
) -> np.ndarray:
    """Spectra (count, n//2+1) of Gaussian noise with one-sided ASD ``asd`` (per rfft bin).

    E|X_k|² = n·S(f_k)·fs/2 makes ``irfft(X, n)`` have the one-sided PSD S = asd² (white
    noise of variance σ² has rfft E|X_k|² = nσ² and PSD 2σ²/fs).
    """
    re = rng.standard_normal((count, asd.size))
    im = rng.standard_normal((count, asd.size))
    scale = np.sqrt(n * fs / 4.0) * asd  # /4: half the power in each of re and im
    X = (re + 1j * im) * scale
    X[:, 0] = 0.0
    if n % 2 == 0:
        X[:, -1] = 0.0
    return X


# ---- one run -----------------------------------------------------------------------------


@dataclass(frozen=True)
class RunSignals:
    """What a simulated run produced.

    Attributes
    ----------
    channels : dict
        Sensor name → samples in SI (a1..a4 m/s² in the sensors' directions, Kistler channel
        forces N, tacho V), float64.
    spin_hz : float
        True spin frequency, Hz (0 for noise/standstill).
    psi0 : float
        Spin angle at t = 0, rad, in (−2π, 0].
    harmonics : list of dict
        Per order: ``order``, ``frequency_hz``, ``loads`` (5 complex: Fx, Fy, Fz, Mx, My),
        ``accelerations`` (4 complex a1..a4, seismic only), ``in_band`` (below the
        anti-alias edge, i.e. present in the data).
    """

    channels: dict[str, np.ndarray]
    spin_hz: float
    psi0: float
    harmonics: list[dict]


def _tacho(t: np.ndarray, omega: float, psi0: float, fs: float, high: float) -> np.ndarray:
    """Once-per-rev tacho pulse whose rising edge crosses 50 % exactly at spin angle 0.

    Linear edges 2 samples long centred on ψ = 0 (rise) and on the end of the pulse, so the
    50 % crossing of the rise is exactly at spin angle 0 and linear interpolation between
    samples on the edge recovers it.
    """
    if omega <= 0:
        return np.zeros_like(t)
    rev = 2 * math.pi / omega
    width = min(max(0.05 * rev, 6.0 / fs), 0.5 * rev)
    ramp = 2.0 / fs
    # time since the most recent rising edge (edges at t_k = (2πk − ψ0)/ω)
    t0 = -psi0 / omega
    tau = np.mod(t - t0 + 0.5 * rev, rev) - 0.5 * rev  # in [−rev/2, rev/2)
    rise = np.clip((tau + ramp / 2) / ramp, 0.0, 1.0)
    fall = np.clip((width - tau + ramp / 2) / ramp, 0.0, 1.0)
    return high * np.minimum(rise, fall)


def synthesize_run(
    p: WheelParams,
    system: str,
    kind: str,
    plane: str,
    spin_hz: float,
    rig: RigConfig,
    harmonics_key: str,
    geom: Geometry | None,
    duration_s: float,
    rng: np.random.Generator,
) -> RunSignals:
    """Simulate one run's sensor signals (SI) from the model.

    Parameters
    ----------
    p : WheelParams
        The wheel as run (configuration, imbalance, point mass).
    system : {'coupled', 'grounded'}
        Seismic mass (coupled, accelerometers) or Kistler table (grounded).
    kind : {'spin', 'noise', 'standstill'}
        Spin: imbalance + harmonics + broadband; standstill: ambient broadband only;
        noise: sensor noise only.
    plane : {'yz', 'xz', ''}
        Seismic plane ('' for Kistler).
    spin_hz : float
        True spin frequency, Hz.
    rig : RigConfig
        Rig description.
    harmonics_key : {'flexible', 'rigid'}
        Which motor/bearing harmonic set and broadband shaping applies.
    geom : Geometry or None
        Seismic rig geometry (None for Kistler).
    duration_s : float
        Record length, s.
    rng : numpy.random.Generator
        The run's own generator (draw order fixed: spin angle, broadband, sensor noise).
    """
    fs = rig.fs_hz
    n = int(round(duration_s * fs))
    t = np.arange(n) / fs
    omega = 2 * math.pi * spin_hz
    psi0 = -2 * math.pi * float(rng.random())
    psi = psi0 + omega * t
    seismic = system == "coupled"
    aa_edge = AA_FRACTION * fs
    ndof = 10 if seismic else 5

    comps: list[dict] = []
    if kind == "spin" and omega > 0:
        resp = imbalance_response(p, [spin_hz * 60.0], system=system, imbalance="both")
        loads1 = np.concatenate([resp.interface_force[0], resp.interface_moment[0]])
        comps.append({"order": 1.0, "q": resp.dof[0], "loads": loads1})
        hs = rig.harmonics[harmonics_key]
        for h, C, ph in zip(hs.orders, hs.C_N_s2, hs.phase_deg, strict=True):
            F = np.zeros((1, ndof), dtype=complex)
            amp = C * omega**2 * np.exp(1j * math.radians(ph))
            F[0, 0], F[0, 1] = 1j * amp, amp  # forward-rotating, like the static imbalance
            q = harmonic_response(p, np.array([omega]), np.array([h * omega]), F, system)
            loads = interface_loads(p, system, q, np.array([h * omega]))[0]
            comps.append({"order": float(h), "q": q[0], "loads": loads})

    harmonics_out = []
    det_acc = np.zeros((n, 4)) if seismic else None
    det_loads = np.zeros((n, 5))
    for c in comps:
        w = c["order"] * omega
        in_band = w / (2 * math.pi) < aa_edge
        entry = {
            "order": c["order"],
            "frequency_hz": c["order"] * spin_hz,
            "loads": c["loads"],
            "in_band": bool(in_band),
        }
        phasor = np.exp(1j * c["order"] * psi)
        if seismic:
            acc = accel_from_body(-(w**2) * c["q"][5:10], plane, geom)
            entry["accelerations"] = acc
            if in_band:
                det_acc += np.real(phasor[:, None] * acc[None, :])
        if in_band:
            det_loads += np.real(phasor[:, None] * c["loads"][None, :])
        harmonics_out.append(entry)

    # broadband excitation on the flywheel, shaped by the structure (frequency domain)
    f = np.fft.rfftfreq(n, 1 / fs)
    bb = rig.broadband
    if kind == "spin" and omega > 0:
        level = bb.force_asd_N_rtHz * (spin_hz * 60.0 / bb.ref_speed_rpm) ** bb.speed_exponent
    elif kind == "standstill":
        level = bb.standstill_asd_N_rtHz
    else:
        level = 0.0
    band = (f >= bb.f_lo_hz) & (f < aa_edge)
    bb_acc = np.zeros((f.size, 4), dtype=complex)
    bb_loads = np.zeros((f.size, 5), dtype=complex)
    if level > 0:
        if kind == "standstill":
            shape = np.where(band, level, 0.0)  # ambient/tap excitation: flat
        else:
            r = f / bb.corner_hz
            shape = np.where(band, level * r / np.sqrt(1.0 + r**2), 0.0)
        X = _colored(rng, shape, n, fs, 5)  # Fx, Fy, Fz, Mθ, Mφ sources
        X[2] *= bb.axial_fraction
        X[3:5] *= bb.moment_arm_m
        idx = np.nonzero(band)[0]
        wk = 2 * math.pi * f[idx]
        Fk = np.zeros((idx.size, ndof), dtype=complex)
        Fk[:, :5] = X[:, idx].T
        qk = harmonic_response(p, np.full(idx.size, omega), wk, Fk, system)
        if seismic:
            bb_acc[idx] = accel_from_body(-(wk**2)[:, None] * qk[:, 5:10], plane, geom)
        else:
            bb_loads[idx] = interface_loads(p, system, qk, wk)

    channels: dict[str, np.ndarray] = {}
    nz = rig.noise
    if seismic:
        asd = accel_asd(f, nz.accel_asd_m_s2_rtHz, nz.corner_hz, nz.highpass_hz)
        noise = _colored(rng, asd, n, fs, 4)
        spec = bb_acc.T + noise
        sig = np.fft.irfft(spec, n, axis=-1).T + det_acc
        for k, name in enumerate(ACCEL_NAMES):
            channels[name] = sig[:, k]
        if kind == "spin":
            tach = _tacho(t, omega, psi0, fs, rig.tacho_high_V)
            channels["tacho"] = tach + nz.tacho_rms_V * rng.standard_normal(n)
    else:
        loads_t = np.fft.irfft(bb_loads.T, n, axis=-1).T + det_loads
        six = np.concatenate([loads_t, np.zeros((n, 1))], axis=1)  # Mz = 0
        ch = kistler_channels(six, rig.kistler.a_m, rig.kistler.b_m, rig.kistler.az0_m)
        white = np.where(f > 0, nz.kistler_asd_N_rtHz, 0.0)
        noise = np.fft.irfft(_colored(rng, white, n, fs, 8), n, axis=-1).T
        ch = ch + noise
        for k, name in enumerate(KISTLER_NAMES):
            channels[name] = ch[:, k]
    return RunSignals(channels=channels, spin_hz=spin_hz, psi0=psi0, harmonics=harmonics_out)


def volts_from_accel(a: np.ndarray, sensitivity_mV_per_g: float, sign: int) -> np.ndarray:
    """Accelerometer output, V, for acceleration ``a`` (m/s²)."""
    return sign * a / STANDARD_GRAVITY * (sensitivity_mV_per_g * 1e-3)


# ---- sweep runs (speed varying within the record) -----------------------------------------


@dataclass(frozen=True)
class SweepSignals:
    """What a simulated sweep run produced.

    Attributes
    ----------
    channels : dict
        Sensor name → samples in SI (as :class:`RunSignals`).
    speed_start_hz, speed_end_hz : float
        True spin frequency at the first and at the last sample, Hz (linear in between).
    accel_hz_s : float
        dΩ/dt / 2π, Hz/s (negative: coast-down).
    psi0 : float
        Spin angle at t = 0, rad, in (−2π, 0].
    pulse_times_s : numpy.ndarray
        Times of the tacho's rising edges (spin angle a multiple of 2π), s.
    substeps : int
        RK4 sub-steps per sample of the integration.
    """

    channels: dict[str, np.ndarray]
    speed_start_hz: float
    speed_end_hz: float
    accel_hz_s: float
    psi0: float
    pulse_times_s: np.ndarray
    substeps: int


def sweep_pulse_times(f0_hz: float, rate_hz_s: float, psi0: float, duration_s: float) -> np.ndarray:
    """Times (s) in [0, duration] at which ψ(t) = ψ₀ + 2π(f₀ t + ½ r t²) is a multiple of 2π.

    ψ is monotonic while the speed stays ≥ 0; each edge is the root of a quadratic.
    """
    revs0 = psi0 / (2 * math.pi)
    f1 = f0_hz + rate_hz_s * duration_s
    revs1 = revs0 + 0.5 * (f0_hz + f1) * duration_s
    k = np.arange(math.ceil(revs0 - 1e-12), math.floor(revs1) + 1, dtype=float)
    c = revs0 - k  # f0 t + ½ r t² + c = 0, c ≤ 0
    # the first root t ≥ 0, (−f0 + √(f0² − 2rc))/r, in the form without cancellation (and
    # continuous as r → 0): −2c / (f0 + √(f0² − 2rc))
    den = f0_hz + np.sqrt(np.maximum(f0_hz**2 - 2.0 * rate_hz_s * c, 0.0))
    t = np.where(den > 0, -2.0 * c / np.where(den > 0, den, 1.0), 0.0)
    return t[(t >= 0) & (t <= duration_s)]


def _sweep_tacho(t: np.ndarray, edges: np.ndarray, fs: float, high: float) -> np.ndarray:
    """Once-per-rev pulses at ``edges``: each a 5 % duty pulse of its own revolution.

    Linear edges 2 samples long centred on the edge times (the 50 % crossing of the rise is at
    spin angle 0, as :func:`_tacho`); the width is 5 % of the interval to the next edge (of the
    previous interval for the last), at least 6 samples, at most half the interval.
    """
    out = np.zeros_like(t)
    if edges.size == 0:
        return out
    gaps = np.diff(edges)
    rev = np.append(gaps, gaps[-1] if gaps.size else t[-1] - edges[0] + 1.0)
    width = np.minimum(np.maximum(0.05 * rev, 6.0 / fs), 0.5 * rev)
    ramp = 2.0 / fs
    k = np.searchsorted(edges, t + ramp / 2, side="right") - 1  # the latest edge (its ramp begun)
    has = k >= 0
    tau = np.where(has, t - edges[np.maximum(k, 0)], -np.inf)
    wk = width[np.maximum(k, 0)]
    rise = np.clip((tau + ramp / 2) / ramp, 0.0, 1.0)
    fall = np.clip((wk - tau + ramp / 2) / ramp, 0.0, 1.0)
    out = np.where(has, high * np.minimum(rise, fall), 0.0)
    return out


def synthesize_sweep(
    p: WheelParams,
    system: str,
    plane: str,
    speed_start_hz: float,
    speed_end_hz: float,
    rig: RigConfig,
    harmonics_key: str,
    geom: Geometry | None,
    duration_s: float,
    rng: np.random.Generator,
) -> SweepSignals:
    """Simulate a sweep run (run-up or coast-down) by time integration of the wheel model.

    The spin speed goes linearly from ``speed_start_hz`` to ``speed_end_hz`` over the record;
    the wheel's response to the imbalance (with its Ω̇ term), the motor/bearing harmonics and
    the broadband force (speed-scaled like a spin run's, at the instantaneous speed) is
    :func:`mvtest.model.transient.sweep_response` (RK4, started from the steady state at the
    first speed). Seismic runs: accelerometers a1..a4 from the seismic body's accelerations
    (:func:`accel_from_body`, the kinematics Eq. 28 inverts) plus the ladder's accelerometer
    noise, and a tacho; Kistler runs: the interface loads on the 8 channels plus their noise
    (``Mz = 0``, as for a spin run: the drive torque is not modelled).

    Parameters
    ----------
    p, system, plane, rig, harmonics_key, geom, duration_s, rng
        As :func:`synthesize_run` (``rng`` draws: spin angle, broadband, sensor noise).
    speed_start_hz, speed_end_hz : float
        True spin frequency at the start and at the end of the record, Hz (≥ 0, different).
    """
    from mvtest.model.transient import sweep_response

    fs = rig.fs_hz
    n = int(round(duration_s * fs))
    t = np.arange(n) / fs
    span = (n - 1) / fs  # the last sample is at the end speed
    rate = (speed_end_hz - speed_start_hz) / span  # Hz/s
    psi0 = -2 * math.pi * float(rng.random())
    seismic = system == "coupled"
    aa_edge = AA_FRACTION * fs
    ndof = 10 if seismic else 5
    speed_rpm = np.maximum(60.0 * (speed_start_hz + rate * t), 0.0)  # a coast-down to 0: no −0

    # broadband flywheel force (as a spin run's, its level following the instantaneous speed)
    f = np.fft.rfftfreq(n, 1 / fs)
    bb = rig.broadband
    band = (f >= bb.f_lo_hz) & (f < aa_edge)
    r = f / bb.corner_hz
    shape = np.where(band, bb.force_asd_N_rtHz * r / np.sqrt(1.0 + r**2), 0.0)
    X = _colored(rng, shape, n, fs, 5)  # Fx, Fy, Fz, Mθ, Mφ sources at the reference speed
    X[2] *= bb.axial_fraction
    X[3:5] *= bb.moment_arm_m
    src = np.fft.irfft(X, n, axis=-1).T
    src *= ((speed_rpm / bb.ref_speed_rpm) ** bb.speed_exponent)[:, None]
    force = np.zeros((n, ndof))
    force[:, :5] = src

    hs = rig.harmonics[harmonics_key]
    harm = [
        (h, C, math.radians(ph))
        for h, C, ph in zip(hs.orders, hs.C_N_s2, hs.phase_deg, strict=True)
    ]
    resp = sweep_response(
        p,
        system,
        t,
        2 * math.pi * speed_start_hz,
        2 * math.pi * rate,
        psi0=psi0,
        imbalance="both",
        harmonics=harm,
        force=force,
        cutoff_hz=aa_edge,
    )
    edges = sweep_pulse_times(speed_start_hz, rate, psi0, (n - 1) / fs)

    channels: dict[str, np.ndarray] = {}
    nz = rig.noise
    if seismic:
        acc = accel_from_body(resp.qdd[:, 5:10], plane, geom)
        asd = accel_asd(f, nz.accel_asd_m_s2_rtHz, nz.corner_hz, nz.highpass_hz)
        noise = np.fft.irfft(_colored(rng, asd, n, fs, 4), n, axis=-1).T
        sig = acc + noise
        for k, name in enumerate(ACCEL_NAMES):
            channels[name] = sig[:, k]
        tach = _sweep_tacho(t, edges, fs, rig.tacho_high_V)
        channels["tacho"] = tach + nz.tacho_rms_V * rng.standard_normal(n)
    else:
        six = np.concatenate([resp.interface_loads, np.zeros((n, 1))], axis=1)  # Mz = 0
        ch = kistler_channels(six, rig.kistler.a_m, rig.kistler.b_m, rig.kistler.az0_m)
        white = np.where(f > 0, nz.kistler_asd_N_rtHz, 0.0)
        ch = ch + np.fft.irfft(_colored(rng, white, n, fs, 8), n, axis=-1).T
        for k, name in enumerate(KISTLER_NAMES):
            channels[name] = ch[:, k]
    return SweepSignals(
        channels=channels,
        speed_start_hz=speed_start_hz,
        speed_end_hz=speed_end_hz,
        accel_hz_s=rate,
        psi0=psi0,
        pulse_times_s=edges,
        substeps=resp.substeps,
    )
