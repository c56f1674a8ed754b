"""The reduced tables' schema, declared once: reduce writes through it, the report reads through it.

Each CSV that ``mvtest reduce`` writes under ``STORE/reduced/`` (docs/reduced.md) is a
:class:`TableSchema`: its fixed columns in order (name, type, unit, whether the report needs
it), the columns appended after every other one (added to the contract later, so no existing
column moves), and the columns its rows are ordered by. ``reduce`` lays out each CSV from
:data:`COLUMNS` and :data:`APPENDED`; the report checks :data:`REQUIRED_COLUMNS` and reads
the text columns as text (:func:`read_dtypes`). Further columns of a row, not declared here,
are written between the fixed and the appended ones, in sorted order.

This module imports nothing (of mvtest or else): the store, reduce and the report may all
import it without crossing a layer.
"""

from __future__ import annotations

from dataclasses import dataclass

#: The unit of a column whose unit is given, row by row, by the table's ``unit`` column.
ROW_UNIT = "[unit]"


@dataclass(frozen=True)
class Column:
    """One column of a reduced table.

    Attributes
    ----------
    name : str
        The CSV header.
    dtype : str
        ``"str"`` (labels), ``"float"``, ``"int"`` or ``"bool"`` (written ``true``/``false``).
        An empty cell is a missing value (NaN) of any type.
    unit : str
        SI unit of a number (``"rpm"`` and ``"Hz"`` where the name says so, ``""`` for a
        dimensionless number, :data:`ROW_UNIT` when the row's ``unit`` column gives it);
        ``""`` for a label.
    required : bool
        The report refuses a table without this column (the reduce -> report contract).
    """

    name: str
    dtype: str = "float"
    unit: str = ""
    required: bool = False


@dataclass(frozen=True)
class TableSchema:
    """One reduced table (``<name>.csv``).

    Attributes
    ----------
    name : str
        File stem.
    columns : tuple of Column
        The fixed columns, in order (always written, first).
    appended : tuple of Column
        Columns written last, in this order, when a row has them.
    sort_keys : tuple of str
        The rows are in ascending order of these columns (ties: in the order reduce makes
        the rows, e.g. a run's harmonics by quantity and order).
    """

    name: str
    columns: tuple[Column, ...]
    appended: tuple[Column, ...] = ()
    sort_keys: tuple[str, ...] = ()

    @property
    def column_names(self) -> tuple[str, ...]:
        """The fixed columns' names, in order."""
        return tuple(c.name for c in self.columns)

    @property
    def appended_names(self) -> tuple[str, ...]:
        """The appended columns' names, in order."""
        return tuple(c.name for c in self.appended)

    @property
    def required(self) -> tuple[str, ...]:
        """The columns the report needs, in order."""
        return tuple(c.name for c in self.columns + self.appended if c.required)

    def column(self, name: str) -> Column:
        """The declared column ``name`` (KeyError when it is not declared)."""
        for c in self.columns + self.appended:
            if c.name == name:
                return c
        raise KeyError(name)


def _s(name: str, required: bool = False) -> Column:
    return Column(name, "str", "", required)


def _f(name: str, unit: str = "", required: bool = False) -> Column:
    return Column(name, "float", unit, required)


def _i(name: str, required: bool = False) -> Column:
    return Column(name, "int", "", required)


_RUN = _s("run_id", True)
_KIND = _s("kind", True)
_SYSTEM = _s("system", True)
_CONF = _s("configuration", True)
_PLANE = _s("plane", True)
_QTY = _s("quantity", True)
_UNIT = _s("unit", True)
_SPEED = _f("speed_rpm", "rpm", True)
_SPIN = _f("spin_hz", "Hz", True)
_BAND_LO = _f("band_lo_hz", "Hz", True)
_BAND_HI = _f("band_hi_hz", "Hz", True)
#: Issue 12: which runs a campaign row comes from, ``ladder`` (spin runs) or ``sweep``.
_SOURCE = _s("source")

#: Every reduced table, in the order reduce writes and the report loads them.
SCHEMAS: dict[str, TableSchema] = {
    t.name: t
    for t in (
        TableSchema(
            "runs",
            (
                _RUN,
                _KIND,
                _SYSTEM,
                _CONF,
                _PLANE,
                _SPEED,
                _SPIN,
                _f("fs_hz", "Hz"),
                _f("duration_s", "s"),
                _f("rms_N", "N"),
                _f("rms_Nm", "N m"),
                _f("added_mass_kg", "kg"),
                _i("repeat"),
                _s("load_method"),
                _f("moment_consistency"),
                _s("warnings"),
            ),
            (_f("rms_psd_N", "N"), _f("rms_psd_Nm", "N m")),
            ("run_id",),
        ),
        TableSchema(
            "harmonics",
            (
                _RUN,
                _SYSTEM,
                _CONF,
                _PLANE,
                _SPEED,
                _f("spin_hz", "Hz"),
                _f("order", "", True),
                _f("frequency_hz", "Hz", True),
                _QTY,
                _f("amplitude", ROW_UNIT, True),
                _UNIT,
                _f("phase_deg", "deg"),
                _f("snr_db", "dB"),
            ),
            (_SOURCE,),
            sort_keys=("run_id",),
        ),
        TableSchema(
            "critical_speeds",
            (
                _CONF,
                _PLANE,
                _SYSTEM,
                _QTY,
                _f("critical_speed_rpm", "rpm", True),
                _f("peak_amplitude", ROW_UNIT),
                _s("unit"),
                _f("speed_step_rpm", "rpm"),
                _s("method"),
                _f("critical_speed_sigma_rpm", "rpm"),
            ),
            (_SOURCE,),
            sort_keys=("system", "configuration", "quantity", "source"),
        ),
        TableSchema(
            "min_detectable",
            (
                _CONF,
                _PLANE,
                _QTY,
                _SPEED,
                _SPIN,
                _f("amplitude", ROW_UNIT, True),
                _UNIT,
                _f("noise_amplitude", ROW_UNIT),
                _f("snr_db", "dB"),
                _s("criterion"),
            ),
            (
                _f("run_amplitude", ROW_UNIT),
                _f("threshold_db", "dB"),
                _f("threshold_welch_db", "dB"),
            ),
            ("system", "configuration", "plane", "quantity"),
        ),
        TableSchema(
            "noise",
            (
                _CONF,
                _PLANE,
                _SYSTEM,
                _QTY,
                _f("rms", ROW_UNIT, True),
                _UNIT,
                _BAND_LO,
                _BAND_HI,
                _i("n_runs"),
            ),
            (_f("rms_psd", ROW_UNIT),),
            ("system", "configuration"),
        ),
        TableSchema(
            "band_rms",
            (
                _RUN,
                _CONF,
                _PLANE,
                _SPEED,
                _QTY,
                _s("band"),
                _BAND_LO,
                _BAND_HI,
                _f("rms", ROW_UNIT, True),
                _UNIT,
            ),
            sort_keys=("run_id",),
        ),
        TableSchema(
            "campbell_test",
            (
                _RUN,
                _KIND,
                _CONF,
                _PLANE,
                _SYSTEM,
                _SPEED,
                _f("frequency_hz", "Hz", True),
                _f("amplitude", ROW_UNIT),
                _s("quantity"),
                _s("model_mode"),
                _s("model_whirl"),
                _f("model_frequency_hz", "Hz"),
                _f("diff_hz", "Hz"),
            ),
            (_SOURCE,),
            sort_keys=("run_id",),
        ),
        TableSchema(
            "orbits",
            (
                _CONF,
                _SPEED,
                _f("order", "", True),
                _QTY,
                _f("x_amplitude", ROW_UNIT, True),
                _f("x_phase_deg", "deg", True),
                _f("y_amplitude", ROW_UNIT, True),
                _f("y_phase_deg", "deg", True),
                _f("semi_major", ROW_UNIT),
                _f("semi_minor", ROW_UNIT),
                _f("orientation_deg", "deg"),
                _s("direction"),
            ),
            (_SOURCE, _s("run_id")),  # issue 12: a sweep's 1× orbits name their run(s)
            sort_keys=("system", "configuration", "order", "quantity", "speed_rpm"),
        ),
        TableSchema(
            "harmonic_model",
            (
                _CONF,
                _PLANE,
                _QTY,
                _f("order", "", True),
                _f("C", "[C_unit]", True),
                _s("C_unit", True),
                _f("max_speed_rpm", "rpm"),
                _f("r2"),
                _i("n_points"),
            ),
            (_SOURCE, _s("run_id")),  # issue 12: a sweep's rows name their run
            sort_keys=("configuration", "quantity", "order"),
        ),
        TableSchema(
            "compare",  # reduce's addition: band rms of the runs compared in Figs. 16-17
            (
                _CONF,
                _s("plane"),
                _s("system"),
                _QTY,
                _RUN,
                _SPEED,
                _s("band"),
                _f("band_lo_hz", "Hz"),
                _f("band_hi_hz", "Hz"),
                _f("rms", ROW_UNIT, True),
                _UNIT,
            ),
            sort_keys=("system", "run_id", "quantity", "band_lo_hz"),
        ),
        TableSchema(
            "order_tracks",  # issue 12: sweep runs' order amplitude and phase against speed
            (
                _RUN,
                _SYSTEM,
                _CONF,
                _PLANE,
                _QTY,
                _s("method", True),
                _f("order", "", True),
                _f("time_s", "s"),
                _SPEED,
                _f("speed_sigma_rpm", "rpm"),
                _f("frequency_hz", "Hz"),
                _f("amplitude", ROW_UNIT, True),
                _UNIT,
                _f("phase_deg", "deg"),
            ),
            (_SOURCE,),
            sort_keys=("run_id",),
        ),
        TableSchema(
            "sweep_maps",  # issue 12: the rpm-order map of each sweep run, at half orders
            (
                _RUN,
                _SYSTEM,
                _CONF,
                _PLANE,
                _QTY,
                _SPEED,
                _f("speed_lo_rpm", "rpm"),
                _f("speed_hi_rpm", "rpm"),
                _f("order", "", True),
                _f("amplitude", ROW_UNIT, True),
                _UNIT,
                _i("n_blocks"),
            ),
            (_SOURCE,),
            sort_keys=("run_id",),
        ),
    )
}

#: The tables' file stems, in order.
TABLE_NAMES: tuple[str, ...] = tuple(SCHEMAS)

#: Fixed column order of every CSV, by table (what reduce writes first).
COLUMNS: dict[str, tuple[str, ...]] = {n: t.column_names for n, t in SCHEMAS.items()}

#: Columns written after a table's others, by table (only tables that have some).
APPENDED: dict[str, tuple[str, ...]] = {
    n: t.appended_names for n, t in SCHEMAS.items() if t.appended
}

#: Columns the report needs in each table (the reduce -> report contract).
REQUIRED_COLUMNS: dict[str, tuple[str, ...]] = {n: t.required for n, t in SCHEMAS.items()}


def read_dtypes(name: str, header: list[str] | tuple[str, ...]) -> dict[str, type]:
    """``pandas.read_csv`` dtypes of table ``name``: its declared text columns as ``str``.

    Numbers are left to the parser (an empty cell is NaN whatever the declared type); only
    labels are pinned, so a configuration or run named ``1`` stays the text ``"1"``.
    """
    t = SCHEMAS[name]
    declared = {c.name: c for c in t.columns + t.appended}
    return {h: str for h in header if h in declared and declared[h].dtype == "str"}
