"""Which runs a simulated campaign holds: the presets, as a list of :class:`RunPlan`.

Each run kind goes to its own file format so that every reader is exercised, and to one of the
manifest's three forms (run blocks, the run table, a filename pattern):

============================  ==========  ==========  ===============================
runs                          system      format      manifest form
============================  ==========  ==========  ===============================
flexible spin ladder          seismic     TDMS        ``[[run_patterns]]``
rigid spin ladder             seismic     UFF58 bin.  ``runs.csv`` (``[[run_tables]]``)
0.2 g sweep (``rigid-mdf``)   seismic     MATLAB      ``runs.csv``
1 g sweep (``rigid-accel``)   seismic     TDMS        ``runs.csv``
background noise              seismic     CSV+time    ``[[runs]]``
standstill                    seismic     CSV, no t   ``[[runs]]`` (with ``fs_hz``)
Kistler ladder/noise/stand.   kistler     TDMS/CSV    ``[[runs]]``
coast-down / run-up (speed)   seismic     TDMS        ``[[runs]]``
============================  ==========  ==========  ===============================

The speed sweeps (kind ``sweep``: one per plane, flexible wheel) come last in acquisition
order, so that adding or dropping them leaves every other run's bytes (its start time) as they
were. Their range and rate are the preset's (:data:`SWEEP_PRESETS`) unless given.
"""

from __future__ import annotations

from dataclasses import dataclass

from mvtest.errors import ConfigError, did_you_mean

__all__ = ["PRESETS", "RunPlan", "campaign_plan"]

#: Preset names.
PRESETS = ("small", "full")
#: Speed-sweep directions of ``campaign_plan(sweep=...)`` (``none``: no sweep runs).
SWEEP_MODES = ("coast-down", "run-up", "none")
#: Per preset: (high speed rpm, low speed rpm, rate rpm/s) of the speed sweeps. ``small``: 10 s
#: through both critical speeds (about 3560 and 3700 rpm) at a fast rate: the 1× peak comes
#: about 10 rpm late (docs/simulator.md), which the wheel model corrects; 0.4 MB for the two,
#: so sample_data stays small. ``full``: the whole range at a slow rate (350 s).
SWEEP_PRESETS = {"small": (5000.0, 2000.0, 300.0), "full": (7000.0, 0.0, 20.0)}


@dataclass(frozen=True)
class RunPlan:
    """One run to simulate.

    Attributes
    ----------
    run_id : str
        Id in the manifest.
    kind : str
        ``spin`` | ``noise`` | ``standstill``.
    system : str
        ``seismic`` | ``kistler``.
    configuration : str
        ``flexible`` | ``rigid`` | ``rigid-mdf`` (0.2 g sweep) | ``rigid-accel`` (1 g sweep).
    plane : str
        ``yz`` | ``xz`` (seismic), ``""`` for Kistler runs (the table measures both).
    speed_rpm : float
        Nominal speed, rpm.
    fmt : str
        ``tdms`` | ``uff`` | ``mat`` | ``csv`` | ``csv-notime``.
    file : str
        Path relative to the campaign folder.
    form : str
        ``block`` | ``table`` | ``pattern``: where the manifest lists it.
    duration_s : float
        Record length, s.
    added_mass_kg, added_mass_radius_m : float
        Point mass on the flywheel.
    repeat : int
        Repeat number.
    index : int
        Position in the preset's full plan (sets the acquisition start time).
    speed_start_rpm, speed_end_rpm : float
        A sweep's nominal speeds at the start and end of the record (0 for other kinds).
    """

    run_id: str
    kind: str
    system: str
    configuration: str
    plane: str
    speed_rpm: float
    fmt: str
    file: str
    form: str
    duration_s: float
    added_mass_kg: float = 0.0
    added_mass_radius_m: float = 0.0
    repeat: int = 1
    index: int = 0
    speed_start_rpm: float = 0.0
    speed_end_rpm: float = 0.0

    @property
    def sweep_rate_rpm_s(self) -> float:
        """A sweep's nominal rate |dn/dt|, rpm/s (0 for other kinds)."""
        if self.kind != "sweep":
            return 0.0
        return abs(self.speed_end_rpm - self.speed_start_rpm) / self.duration_s


def _ladder(lo: int, hi: int, step: int) -> list[int]:
    return list(range(lo, hi + 1, step))


def campaign_plan(
    preset: str,
    *,
    mdf_mass_kg: float,
    mdf_radius_m: float,
    accel_mass_kg: float,
    accel_radius_m: float,
    sweep: str = "coast-down",
    sweep_rate_rpm_s: float | None = None,
) -> list[RunPlan]:
    """The runs of a preset, in acquisition order.

    Parameters
    ----------
    preset : {'small', 'full'}
        ``small``: the committed sample campaign (every run kind, ≤ 10 MB); ``full``: the
        paper's 0–7000 rpm ladder in 100 rpm steps for both configurations and planes.
    mdf_mass_kg, mdf_radius_m, accel_mass_kg, accel_radius_m : float
        Point masses of the two sweeps (from the rig description).
    sweep : {'coast-down', 'run-up', 'none'}
        The speed sweeps' direction (one per plane, flexible wheel, seismic), or none.
    sweep_rate_rpm_s : float, optional
        Their rate, rpm/s (default: the preset's, :data:`SWEEP_PRESETS`).

    Raises
    ------
    ConfigError
        Unknown preset or sweep mode, a rate that is not > 0.
    """
    if preset not in PRESETS:
        raise ConfigError(
            f"unknown preset {preset!r} (known: {', '.join(PRESETS)})"
            f"{did_you_mean(preset, PRESETS)}"
        )
    if sweep not in SWEEP_MODES:
        raise ConfigError(
            f"unknown sweep {sweep!r} (known: {', '.join(SWEEP_MODES)})"
            f"{did_you_mean(sweep, SWEEP_MODES)}"
        )
    if sweep_rate_rpm_s is not None and not (0 < sweep_rate_rpm_s < float("inf")):
        raise ConfigError(f"sweep rate must be > 0 rpm/s, got {sweep_rate_rpm_s:g}")
    if preset == "small":
        flex_speeds, rigid_speeds, kistler_speeds = (
            _ladder(500, 7000, 500),
            _ladder(1000, 7000, 1000),
            _ladder(500, 7000, 500),
        )
    else:
        flex_speeds = rigid_speeds = _ladder(100, 7000, 100)
        kistler_speeds = _ladder(500, 7000, 500)
    spin_s, long_s = 2.0, 4.0  # 0.5 Hz and 0.25 Hz resolution
    runs: list[RunPlan] = []

    def add(**kw) -> None:
        runs.append(RunPlan(index=len(runs), **kw))

    # background noise first, as a lab does at the start of a night (wheel off)
    # (CSV is bulky: three of each kind in the small preset, all four in the full one)
    noise = [("rigid", "yz"), ("rigid", "xz"), ("flexible", "yz")]
    stand = [("flexible", "yz"), ("flexible", "xz"), ("rigid", "yz")]
    if preset == "full":
        noise.append(("flexible", "xz"))
        stand.append(("rigid", "xz"))
    for cfg, plane in noise:
        rid = f"noise-{cfg}-{plane}-r1"
        add(
            run_id=rid,
            kind="noise",
            system="seismic",
            configuration=cfg,
            plane=plane,
            speed_rpm=0.0,
            fmt="csv",
            file=f"raw/{rid}.csv",
            form="block",
            duration_s=long_s,
        )
    for cfg, plane in stand:
        rid = f"standstill-{cfg}-{plane}-r1"
        add(
            run_id=rid,
            kind="standstill",
            system="seismic",
            configuration=cfg,
            plane=plane,
            speed_rpm=0.0,
            fmt="csv-notime",
            file=f"raw/{rid}.csv",
            form="block",
            duration_s=long_s,
        )
    # the paper compares the two wheels at 2400 rpm (Figs. 16-17): make sure that speed exists
    if 2400 not in flex_speeds:
        flex_speeds = sorted(flex_speeds + [2400])
    if 2400 not in rigid_speeds:
        rigid_speeds = sorted(rigid_speeds + [2400])
    for plane in ("yz", "xz"):
        for s in flex_speeds:
            add(
                run_id=f"flex-{plane}-{s}-r1",
                kind="spin",
                system="seismic",
                configuration="flexible",
                plane=plane,
                speed_rpm=float(s),
                fmt="tdms",
                file=f"raw/flex-{plane}-{s}rpm-r1.tdms",
                form="pattern",
                duration_s=spin_s,
            )
    for plane in ("yz", "xz"):
        for s in rigid_speeds:
            rid = f"rigid-{plane}-{s}-r1"
            add(
                run_id=rid,
                kind="spin",
                system="seismic",
                configuration="rigid",
                plane=plane,
                speed_rpm=float(s),
                fmt="uff",
                file=f"raw/{rid}.uff",
                form="table",
                duration_s=spin_s,
            )
    # minimum detectable force: 0.2 g, 10 rpm steps from 0 rpm (the 0 rpm point is the
    # wheel at rest with the mass fitted: a noise run of that configuration)
    for s in _ladder(0, 200, 10):
        rid = f"mdf-yz-{s}-r1"
        add(
            run_id=rid,
            kind="spin" if s > 0 else "noise",
            system="seismic",
            configuration="rigid-mdf",
            plane="yz",
            speed_rpm=float(s),
            fmt="mat",
            file=f"raw/{rid}.mat",
            form="table",
            duration_s=long_s,
            added_mass_kg=mdf_mass_kg,
            added_mass_radius_m=mdf_radius_m,
        )
    # acceleration verification (Fig. 7): 1 g, 100 rpm steps to 2000 rpm
    for s in _ladder(100, 2000, 100):
        rid = f"accel-yz-{s}-r1"
        add(
            run_id=rid,
            kind="spin",
            system="seismic",
            configuration="rigid-accel",
            plane="yz",
            speed_rpm=float(s),
            fmt="tdms",
            file=f"raw/{rid}.tdms",
            form="table",
            duration_s=spin_s,
            added_mass_kg=accel_mass_kg,
            added_mass_radius_m=accel_radius_m,
        )
    # the grounded wheel on the Kistler table
    add(
        run_id="kistler-noise-r1",
        kind="noise",
        system="kistler",
        configuration="flexible",
        plane="",
        speed_rpm=0.0,
        fmt="tdms",
        file="raw/kistler-noise-r1.tdms",
        form="block",
        duration_s=long_s,
    )
    add(
        run_id="kistler-standstill-r1",
        kind="standstill",
        system="kistler",
        configuration="flexible",
        plane="",
        speed_rpm=0.0,
        fmt="csv",
        file="raw/kistler-standstill-r1.csv",
        form="block",
        duration_s=long_s,
    )
    for s in kistler_speeds:
        rid = f"kistler-{s}-r1"
        add(
            run_id=rid,
            kind="spin",
            system="kistler",
            configuration="flexible",
            plane="",
            speed_rpm=float(s),
            fmt="tdms",
            file=f"raw/{rid}.tdms",
            form="block",
            duration_s=spin_s,
        )
    if sweep != "none":
        high, low, rate = SWEEP_PRESETS[preset]
        rate = rate if sweep_rate_rpm_s is None else float(sweep_rate_rpm_s)
        start, end = (high, low) if sweep == "coast-down" else (low, high)
        word = sweep.replace("-", "")
        for plane in ("yz", "xz"):
            add(
                run_id=f"{word}-flex-{plane}-r1",
                kind="sweep",
                system="seismic",
                configuration="flexible",
                plane=plane,
                speed_rpm=0.0,
                fmt="tdms",
                file=f"raw/{word}-flex-{plane}-{start:g}-{end:g}rpm-r1.tdms",
                form="block",
                duration_s=(high - low) / rate,
                speed_start_rpm=start,
                speed_end_rpm=end,
            )
    return runs
