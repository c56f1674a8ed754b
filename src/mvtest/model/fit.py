"""Parameter identification from standstill frequencies and critical speeds (least squares).

The chosen free parameters are fitted in log space (they are all positive) to the relative
residuals ``(predicted − measured)/measured``, the others held fixed. Identifiability is judged
from the singular values of the sensitivity matrix ``J = ∂r/∂ln(p)`` at the solution: the
numerical rank and, for each near-null direction, the parameters that dominate it are reported —
never a silent guess.

Measured data (``measured``) mirrors the ``mvtest model summary --json`` shape::

    {"grounded": {"standstill_hz": {"lateral": [28, 28, 53, 53], "axial": 46},
                  "critical_speeds_rpm": [3120]},
     "coupled":  {...}}

Any entry may be left out. ``lateral`` may list 4 values (sorted) or 2 (one per ± pair of an
isotropic wheel, compared with the pair means).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy.optimize import least_squares

from mvtest.errors import ConfigError
from mvtest.model.modes import _crossings, standstill_frequencies
from mvtest.model.params import WheelParams
from mvtest.tomlfile import read_toml

__all__ = ["FitResult", "fit_parameters", "load_measured", "measured_from_dict", "predict"]

_SEISMIC = ("Mc", "Icxx", "Icyy", "l")
#: Free-parameter names accepted besides the WheelParams fields: both axes / both inertias.
_ALIASES = {
    "kt": ("kt_x", "kt_y"),
    "kr": ("kr_x", "kr_y"),
    "ct": ("ct_x", "ct_y"),
    "cr": ("cr_x", "cr_y"),
    "Ic": ("Icxx", "Icyy"),
}
_FITTABLE = (
    "Mw",
    "Ir",
    "Iz",
    "d",
    "kt",
    "kr",
    "kz",
    "kt_x",
    "kt_y",
    "kr_x",
    "kr_y",
    "Mc",
    "Icxx",
    "Icyy",
    "Ic",
    "l",
)


@dataclass(frozen=True)
class FitResult:
    """Outcome of :func:`fit_parameters`.

    Attributes
    ----------
    params : WheelParams
        The fitted parameter set (free ones changed, the rest as given).
    residuals : dict
        ``{label: (measured, predicted, relative_error)}``; labels like
        ``grounded.lateral[2]``, ``coupled.axial``, ``grounded.critical[0]``.
    rank : int
        Numerical rank of the sensitivity matrix (≤ number of free parameters).
    unidentifiable : list of str
        Free parameters (or combinations, "a+b") the data cannot determine.
    singular_values : list of float
        Of J = ∂(relative residual)/∂ln(parameter), largest first.
    free : tuple of str
        The free parameters.
    initial, fitted : dict
        Their values before and after, SI.
    cost : float
        ½·Σ residual².
    success : bool
        Optimiser status.
    message : str
        Optimiser message.
    """

    params: WheelParams
    residuals: dict[str, tuple[float, float, float]]
    rank: int
    unidentifiable: list[str]
    singular_values: list[float]
    free: tuple[str, ...]
    initial: dict[str, float]
    fitted: dict[str, float]
    cost: float
    success: bool
    message: str = ""
    sensitivity: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)), repr=False)

    @property
    def max_abs_relative_error(self) -> float:
        """Largest |relative residual|."""
        return max((abs(r[2]) for r in self.residuals.values()), default=0.0)

    def to_dict(self) -> dict[str, Any]:
        """JSON-able summary (for ``mvtest model fit --json``)."""
        return {
            "free": list(self.free),
            "initial": self.initial,
            "fitted": self.fitted,
            "residuals": {
                k: {"measured": m, "predicted": p, "relative_error": e}
                for k, (m, p, e) in self.residuals.items()
            },
            "max_abs_relative_error": self.max_abs_relative_error,
            "rank": self.rank,
            "n_free": len(self.free),
            "identifiable": not self.unidentifiable,
            "unidentifiable": self.unidentifiable,
            "singular_values": self.singular_values,
            "success": self.success,
            "parameters": self.params.to_dict(),
        }


# ---- measured data ----------------------------------------------------------------------


def _num_list(v: Any, key: str, source: str) -> list[float]:
    vals = v if isinstance(v, list) else [v]
    out = []
    for x in vals:
        if isinstance(x, bool) or not isinstance(x, int | float) or not math.isfinite(x) or x <= 0:
            raise ConfigError(f"{source}: {key} must hold positive numbers, got {x!r}")
        out.append(float(x))
    return out


def measured_from_dict(d: dict[str, Any], source: str = "<dict>") -> dict[str, dict[str, Any]]:
    """Validate measured data (nested like the summary JSON or flat TOML) and normalise it.

    Accepted per system table (``grounded``/``coupled``): either the summary-JSON layout
    (``standstill_hz = {lateral = [...], axial = f}``, ``critical_speeds_rpm = [...]``) or the
    flat TOML keys ``standstill_lateral_hz``, ``standstill_axial_hz``, ``critical_speeds_rpm``.

    Returns
    -------
    dict
        ``{system: {"lateral": [...], "axial": [f] or [], "critical": [...]}}``.

    Raises
    ------
    ConfigError
        Unknown systems or keys, non-positive values, nothing to fit.
    """
    out: dict[str, dict[str, Any]] = {}
    for system, table in d.items():
        if system in ("name", "description"):
            continue
        if system not in ("grounded", "coupled"):
            raise ConfigError(f"{source}: unknown table {system!r} (expected grounded, coupled)")
        if not isinstance(table, dict):
            raise ConfigError(f"{source}: {system} must be a table")
        entry: dict[str, list[float]] = {"lateral": [], "axial": [], "critical": []}
        for key, v in table.items():
            k = f"{system}.{key}"
            if key == "standstill_hz" and isinstance(v, dict):
                for sub, vv in v.items():
                    if sub not in ("lateral", "axial"):
                        raise ConfigError(f"{source}: unknown key {sub!r} in {k}")
                    entry[sub] = _num_list(vv, f"{k}.{sub}", source)
            elif key == "standstill_lateral_hz":
                entry["lateral"] = _num_list(v, k, source)
            elif key == "standstill_axial_hz":
                entry["axial"] = _num_list(v, k, source)
            elif key == "critical_speeds_rpm":
                entry["critical"] = sorted(_num_list(v, k, source))
            else:
                raise ConfigError(
                    f"{source}: unknown key {key!r} in [{system}] (known: standstill_lateral_hz,"
                    " standstill_axial_hz, critical_speeds_rpm)"
                )
        if len(entry["lateral"]) not in (0, 2, 4):
            raise ConfigError(
                f"{source}: {system} lateral standstill frequencies: give 2 (one per pair) or 4,"
                f" got {len(entry['lateral'])}"
            )
        if len(entry["axial"]) > 1:
            raise ConfigError(f"{source}: {system} axial standstill frequency: give one value")
        entry["lateral"] = sorted(entry["lateral"])
        out[system] = entry
    if not any(v for e in out.values() for v in e.values()):
        raise ConfigError(f"{source}: no measured frequencies or critical speeds to fit")
    return out


def load_measured(path: str | Path) -> dict[str, dict[str, Any]]:
    """Read a MEASURED.toml file (see :func:`measured_from_dict`)."""
    path = Path(path)
    data = read_toml(path, "measured-data file")
    return measured_from_dict(data, source=str(path))


# ---- prediction and residuals --------------------------------------------------------------


def predict(p: WheelParams, measured: dict[str, dict[str, Any]]) -> dict[str, float]:
    """Model values for every measured item, keyed by the residual labels."""
    pred: dict[str, float] = {}
    for system, e in measured.items():
        if e["lateral"] or e["axial"]:
            st = standstill_frequencies(p, system)
            lat = st["lateral"]
            if len(e["lateral"]) == 2:
                lat = [0.5 * (lat[0] + lat[1]), 0.5 * (lat[2] + lat[3])]
            for i in range(len(e["lateral"])):
                pred[f"{system}.lateral[{i}]"] = lat[i]
            if e["axial"]:
                pred[f"{system}.axial"] = st["axial"]
        if e["critical"]:
            top = 2.0 * max(e["critical"])
            cs = [v for v in _crossings(p, system, 1.0) if v <= top]
            for i in range(len(e["critical"])):
                # a missing crossing is scored at the search limit: a large but finite residual
                pred[f"{system}.critical[{i}]"] = cs[i] if i < len(cs) else top
    return pred


def _targets(measured: dict[str, dict[str, Any]]) -> dict[str, float]:
    t: dict[str, float] = {}
    for system, e in measured.items():
        for i, v in enumerate(e["lateral"]):
            t[f"{system}.lateral[{i}]"] = v
        if e["axial"]:
            t[f"{system}.axial"] = e["axial"][0]
        for i, v in enumerate(e["critical"]):
            t[f"{system}.critical[{i}]"] = v
    return t


def _get(p: WheelParams, name: str) -> float:
    name = _ALIASES.get(name, (name,))[0]
    if name in _SEISMIC:
        assert p.seismic is not None
        return float(getattr(p.seismic, name))
    return float(getattr(p, name))


def _set(p: WheelParams, values: dict[str, float]) -> WheelParams:
    changes: dict[str, float] = {}
    for k, v in values.items():
        for target in _ALIASES.get(k, (k,)):
            changes[target] = v
    seismic = {k: changes.pop(k) for k in list(changes) if k in _SEISMIC}
    if seismic:
        assert p.seismic is not None
        from dataclasses import replace

        changes["seismic"] = replace(p.seismic, **seismic)  # type: ignore[assignment]
    return p.with_(**changes)


def fit_parameters(
    p: WheelParams,
    measured: dict[str, dict[str, Any]],
    free=("kt", "kr"),
    system: str | None = None,
    rank_tol: float = 1e-4,
) -> FitResult:
    """Fit free parameters to measured standstill frequencies and/or critical speeds.

    Parameters
    ----------
    p : WheelParams
        Starting point; parameters not in ``free`` stay fixed.
    measured : dict
        Output of :func:`measured_from_dict` / :func:`load_measured` (or raw dict of that shape).
    free : sequence of str
        Parameters to fit: WheelParams symbols (``kt_x`` ...), ``kt``/``kr`` for both axes,
        seismic ``Mc, Icxx, Icyy, l`` and ``Ic`` for both seismic inertias.
    system : {'grounded', 'coupled'}, optional
        Use only that system's data (default: all given).
    rank_tol : float
        Singular values below ``rank_tol·s_max`` count as null (unidentifiable directions);
        J comes from finite differences (step 1e-6 in ln p), whose noise is ~1e-5·s_max.

    Returns
    -------
    FitResult

    Raises
    ------
    ConfigError
        Unknown free parameters, seismic ones without a seismic mass, coupled data without a
        seismic mass, or no data for the chosen system.
    """
    if not all(isinstance(e, dict) and "critical" in e for e in measured.values()):
        measured = measured_from_dict(measured)
    if system is not None:
        if system not in measured:
            raise ConfigError(f"no measured data for the {system} system")
        measured = {system: measured[system]}
    free = tuple(dict.fromkeys(free))
    if not free:
        raise ConfigError("give at least one free parameter (e.g. --free kt,kr)")
    bad = [f for f in free if f not in _FITTABLE]
    if bad:
        raise ConfigError(
            f"cannot fit {', '.join(bad)}: free parameters are {', '.join(_FITTABLE)}"
        )
    if p.seismic is None and (
        "coupled" in measured or any(f in _SEISMIC or f == "Ic" for f in free)
    ):
        raise ConfigError(
            f"wheel {p.name or '<params>'}: coupled data or seismic parameters need a [seismic]"
            " table in the config"
        )
    targets = _targets(measured)
    labels = list(targets)
    tvec = np.array([targets[k] for k in labels])
    start = {f: _get(p, f) for f in free}
    if any(v <= 0 for v in start.values()):
        raise ConfigError(f"free parameters must start > 0 (fitted in log space): {start}")
    x0 = np.log(list(start.values()))

    def resid(x: np.ndarray) -> np.ndarray:
        q = _set(p, dict(zip(free, np.exp(x), strict=True)))
        pr = predict(q, measured)
        return np.array([pr[k] for k in labels]) / tvec - 1.0

    sol = least_squares(
        resid,
        x0,
        method="lm" if len(labels) >= len(free) else "trf",
        x_scale=1.0,
        diff_step=1e-6,
        xtol=1e-12,
        ftol=1e-12,
        gtol=1e-12,
        max_nfev=400 * (len(free) + 1),
    )
    q = _set(p, dict(zip(free, np.exp(sol.x), strict=True)))
    J = np.asarray(sol.jac)
    pred = predict(q, measured)
    s, vt = _svd(J)
    rank = int(np.sum(s > rank_tol * s[0])) if s.size and s[0] > 0 else 0
    unident: list[str] = []
    for row in vt[rank:]:
        big = [free[i] for i in np.nonzero(np.abs(row) > 0.3)[0]]
        unident.append("+".join(big) if big else free[int(np.argmax(np.abs(row)))])
    residuals = {
        k: (float(targets[k]), float(pred[k]), float(pred[k] / targets[k] - 1.0)) for k in labels
    }
    return FitResult(
        params=q,
        residuals=residuals,
        rank=rank,
        unidentifiable=unident,
        singular_values=[float(v) for v in s],
        free=free,
        initial={f: _get(p, f) for f in free},
        fitted={f: _get(q, f) for f in free},
        cost=float(sol.cost),
        success=bool(sol.success),
        message=str(sol.message),
        sensitivity=J,
    )


def _svd(J: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Singular values (padded with zeros to n_free) and right singular vectors of J."""
    n = J.shape[1]
    _, s, vt = np.linalg.svd(J, full_matrices=True)
    s = np.concatenate([s, np.zeros(n - s.size)])
    return s, vt
