"""The optional model side of the report: a wheel config and the predictions drawn from it.

Everything is computed on first use and cached, so a report without Figs. 4/7/12 never runs
the model. The identified model too may come later: :meth:`ModelContext.with_identified` takes
a zero-argument callable, called when :attr:`ModelContext.identified` is first read
(``mvtest pipeline`` identifies the wheel in a child process meanwhile, and the report waits
for it only where a figure, a table or the provenance needs it).

A model routine that raises an :class:`~mvtest.errors.MvtestError` marks only the figure or
table that needed it as missing (with the message); any other exception is a bug and
propagates.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mvtest.errors import MvtestError, ReportError

#: The report's name for each model system, by the reduced tables' ``system`` column.
SYSTEM_OF_RIG: dict[str, str] = {"kistler": "grounded", "seismic": "coupled"}


class ModelUnavailable(Exception):
    """A model prediction cannot be made; the message says why (shown in the report)."""


@dataclass
class ModelContext:
    """A loaded wheel config and cached predictions.

    Attributes
    ----------
    path : Path
        The config file.
    sha256 : str
        Its content hash (provenance).
    params : Any
        The :class:`mvtest.model.WheelParams` loaded from it.
    identified : ModelContext or None
        The model identified from this test (``mvtest model fit --from-store``), drawn beside
        the a-priori one in Figs. 4 and 12 and given its own column in Tables 1–2 (a
        property: a pending source given to :meth:`with_identified` is resolved on first
        read, once).
    """

    path: Path
    sha256: str
    params: Any
    _cache: dict[tuple, Any] = field(default_factory=dict, repr=False)
    _identified: ModelContext | None = field(default=None, repr=False)
    #: the identified config still to come (``with_identified`` given a callable)
    _pending: Callable[[], Path | str | None] | None = field(default=None, repr=False)

    @classmethod
    def load(cls, path: Path | str) -> ModelContext:
        """Load the wheel config at ``path`` (ConfigError from the model, one line)."""
        path = Path(path)
        if not path.is_file():
            raise ReportError(f"model config {path} does not exist")
        from mvtest.model import load_wheel_config

        params = load_wheel_config(path)
        return cls(path, hashlib.sha256(path.read_bytes()).hexdigest(), params)

    def with_identified(
        self, path: Path | str | Callable[[], Path | str | None] | None
    ) -> ModelContext:
        """Attach the identified config at ``path``; returns self.

        Parameters
        ----------
        path : path, callable or None
            The identified wheel config; None: nothing attached. A zero-argument callable
            returning the path (or None) is called on the first read of :attr:`identified`,
            not now, so whatever makes the config can still be running; its exceptions
            propagate from that read (and it is called again on the next one).
        """
        if callable(path):
            self._identified, self._pending = None, path
        else:
            self._pending = None
            self._identified = None if path is None else ModelContext.load(path)
        return self

    @property
    def identified(self) -> ModelContext | None:
        """The identified model (see the class' Attributes); a pending one is loaded now."""
        if self._pending is not None:
            path = self._pending()  # may wait for the process that writes the config
            self._identified = None if path is None else ModelContext.load(path)
            self._pending = None  # only once it loaded: a failed source raises again
        return self._identified

    @identified.setter
    def identified(self, value: ModelContext | None) -> None:
        self._identified, self._pending = value, None

    @property
    def has_seismic(self) -> bool:
        """Whether the config describes the seismic mass (the coupled model exists)."""
        return getattr(self.params, "seismic", None) is not None

    def parameters(self) -> dict[str, Any]:
        """The resolved parameters (paper symbols, SI) for the provenance section."""
        to_dict = getattr(self.params, "to_dict", None)
        return dict(to_dict()) if callable(to_dict) else {}

    def _call(self, name: str, key: tuple, *args: Any, **kwargs: Any) -> Any:
        if key in self._cache:
            value = self._cache[key]
            if isinstance(value, ModelUnavailable):
                raise value
            return value
        import mvtest.model as model

        fn = getattr(model, name, None)
        try:
            if fn is None:
                raise ModelUnavailable(f"mvtest.model.{name} is not available")
            value = fn(*args, **kwargs)
        except MvtestError as exc:
            value = ModelUnavailable(f"model {name} failed for {self.path}: {exc}")
        except ModelUnavailable as exc:
            value = exc
        self._cache[key] = value
        if isinstance(value, ModelUnavailable):
            raise value
        return value

    def _check_system(self, system: str) -> None:
        if system == "coupled" and not self.has_seismic:
            raise ModelUnavailable(f"model config {self.path.name} has no seismic mass")

    def campbell(self, speeds_rpm: np.ndarray, system: str) -> Any:
        """:func:`mvtest.model.campbell` on ``speeds_rpm`` (rpm)."""
        self._check_system(system)
        speeds = np.asarray(speeds_rpm, dtype=float)
        return self._call(
            "campbell", ("campbell", system, speeds.tobytes()), self.params, speeds, system=system
        )

    def critical_speeds(self, system: str, max_speed_rpm: float = 20000.0) -> list[Any]:
        """Forward-whirl 1x critical speeds (rpm) of ``system``."""
        self._check_system(system)
        return list(
            self._call(
                "critical_speeds",
                ("critical", system, max_speed_rpm),
                self.params,
                system=system,
                orders=(1.0,),
                max_speed_rpm=max_speed_rpm,
            )
        )

    def damped_critical_speeds(self, system: str, max_speed_rpm: float = 20000.0) -> dict:
        """Per-axis peak of the damped 1× interface force: ``{"x": rpm|None, "y": ...}``."""
        self._check_system(system)
        peaks = self._call(
            "damped_critical_speeds",
            ("damped-critical", system, max_speed_rpm),
            self.params,
            system=system,
            max_speed_rpm=max_speed_rpm,
        )
        return {axis: pk.speed_rpm for axis, pk in peaks.items()}

    def standstill(self, system: str) -> dict[str, Any]:
        """Standstill frequencies (Hz): ``{"lateral": [4 sorted], "axial": fz}``."""
        self._check_system(system)
        return dict(
            self._call("standstill_frequencies", ("standstill", system), self.params, system)
        )

    def response(self, speeds_rpm: np.ndarray, system: str) -> Any:
        """:func:`mvtest.model.imbalance_response` (both imbalances) on ``speeds_rpm``."""
        self._check_system(system)
        speeds = np.asarray(speeds_rpm, dtype=float)
        return self._call(
            "imbalance_response",
            ("response", system, speeds.tobytes()),
            self.params,
            speeds,
            system=system,
            imbalance="both",
        )

    def accelerometers(
        self,
        rig: dict[str, Any],
        me_kg: float,
        radius_m: float,
        height_m: float,
        speeds_rpm: np.ndarray,
    ) -> np.ndarray:
        """Rigid-system accelerometer amplitudes a1..a4 (complex, m/s²), shape (n, 4).

        Needs the rig's ``Ms_kg, Isxx_kg_m2, Isyy_kg_m2, d1_m, d2_m`` (Isyy: the gyroscopic
        coupling of the two tilts); a3/a4 are NaN without ``d3_m``.
        """
        import mvtest.model as model

        rig_cls = getattr(model, "RigidSeismicRig", None)
        if rig_cls is None:
            raise ModelUnavailable("mvtest.model.RigidSeismicRig is not available")
        try:
            rig_obj = rig_cls(
                Ms=float(rig["Ms_kg"]),
                Isxx=float(rig["Isxx_kg_m2"]),
                Isyy=float(rig["Isyy_kg_m2"]),
                # optional keys (docs/manifest.md): Iszz is not used by the linear model, and
                # without d3_m (no a3/a4 on the rig) only the a3/a4 curves are NaN
                Iszz=float(rig.get("Iszz_kg_m2", float("nan"))),
                d1=float(rig["d1_m"]),
                d2=float(rig["d2_m"]),
                d3=float(rig.get("d3_m", float("nan"))),
            )
        except KeyError as exc:
            raise ModelUnavailable(f"the campaign's seismic rig lacks {exc.args[0]}") from None
        except MvtestError as exc:
            raise ModelUnavailable(f"the campaign's seismic rig: {exc}") from None
        speeds = np.asarray(speeds_rpm, dtype=float)
        key = ("accel", repr(rig_obj), me_kg, radius_m, height_m, speeds.tobytes())
        return np.asarray(
            self._call(
                "accelerometer_prediction",
                key,
                rig_obj,
                me_kg,
                radius_m,
                height_m,
                speeds,
                self.params.Iz,
            )
        )

    def inertia_bias(self, rig: dict[str, Any], speeds_rpm: np.ndarray) -> dict[str, np.ndarray]:
        """Model-predicted ratio of Eq. 28's whole-system reading to the true interface force.

        The coupled model's 1× imbalance response gives the seismic body's motion; the lateral
        accelerometers sit on it, a2 at the interface level (``l`` above the body's c.m., as
        Eq. 28 assumes) and a1 ``d1 + d2`` below (the campaign's rig). Eq. 28 with the rig's
        whole-system mass (``Ms_kg``, ``d1_m``, ``d2_m``: what ``--inertia system`` reads) is
        applied to those accelerations and divided by the model's interface force — the load
        the seismic-body variant recovers exactly (the free body's Newton law).

        Parameters
        ----------
        rig : dict
            The campaign's ``[rig.seismic]`` (``campaign.json``).
        speeds_rpm : numpy.ndarray
            Spin speeds, rpm (> 0).

        Returns
        -------
        dict
            ``{"xz": |F_sys / Fx|, "yz": |F_sys / Fy|}``, arrays over ``speeds_rpm``.

        Raises
        ------
        ModelUnavailable
            No seismic mass in the config, or the rig lacks a key.
        """
        self._check_system("coupled")
        try:
            ms, d1, d2 = (float(rig[k]) for k in ("Ms_kg", "d1_m", "d2_m"))
        except KeyError as exc:
            raise ModelUnavailable(f"the campaign's seismic rig lacks {exc.args[0]}") from None
        speeds = np.asarray(speeds_rpm, dtype=float)
        resp = self.response(speeds, "coupled")
        omega = speeds * (np.pi / 30.0)
        acc = -(omega**2)[:, None] * np.asarray(resp.dof)[:, 5:10]  # body: x, y, z, θ, φ
        z2 = float(self.params.seismic.l)
        z1 = z2 - (d1 + d2)
        out = {}
        # a point z above the body's c.m. moves x_c + z φ_c (xz) and y_c − z θ_c (yz)
        for plane, (t, r, sign, f) in {"xz": (0, 4, 1.0, 0), "yz": (1, 3, -1.0, 1)}.items():
            a1 = acc[:, t] + sign * z1 * acc[:, r]
            a2 = acc[:, t] + sign * z2 * acc[:, r]
            f_sys = ms * (d2 * a1 + d1 * a2) / (d1 + d2)
            with np.errstate(divide="ignore", invalid="ignore"):
                out[plane] = np.abs(f_sys / np.asarray(resp.interface_force)[:, f])
        return out
