"""The report's CSV writer against pandas' own ``to_csv(index=False)``: the same text, byte for
byte, on awkward values and random frames, and pandas' text where the fast path does not apply."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from mvtest.report.csvfile import frame_csv, write_frame_csv

AWKWARD_FLOATS = [
    0.1 + 0.2, 1e-7, 1.2345678901234568e17, 5e-324, -0.0, 1e22, 1.5e300, 1e16, 1e15,
    12345.678, np.inf, -np.inf, np.nan, 3.0, 2.5e-5, -1.0e-300, 2.0**53 + 2,
]  # fmt: skip
AWKWARD_TEXT = [
    "x", "y,z", 'q"', "", None, "a\nb", "é", "carriage\rreturn", '"', ",", "N·m", " lead",
    "trail ", "σ Ω", "1", np.nan, "tab\there",
]  # fmt: skip


def _same(frame: pd.DataFrame) -> None:
    assert frame_csv(frame) == frame.to_csv(index=False)


def test_awkward_values_are_written_as_pandas_writes_them():
    n = len(AWKWARD_FLOATS)
    frame = pd.DataFrame(
        {
            "value (N)": AWKWARD_FLOATS,
            "count": np.arange(n, dtype=np.int64) - 3,
            "flag": np.arange(n) % 2 == 0,
            "label, quoted": AWKWARD_TEXT,
            'with "quotes"': pd.array(AWKWARD_TEXT, dtype="string"),
        }
    )
    _same(frame)


@pytest.mark.parametrize("values", [[""], [None], ["a", ""], [np.nan, 1.0]])
def test_one_column_frames_quote_a_lone_empty_field(values):
    _same(pd.DataFrame({"only": values}))
    _same(pd.DataFrame({"": values}))


def test_empty_and_header_only_frames():
    _same(pd.DataFrame({"a": pd.Series([], dtype=float), "b": pd.Series([], dtype=str)}))


@pytest.mark.parametrize("seed", range(20))
def test_random_frames(seed):
    """Random columns of every kind the fast path takes, with NaN and special characters."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(0, 40))
    alphabet = list('ab,"\n é1.-') + [""]
    cols = {}
    for j in range(int(rng.integers(1, 6))):
        kind = rng.integers(0, 4)
        if kind == 0:
            x = rng.standard_normal(n) * 10.0 ** rng.integers(-12, 12, n)
            x[rng.random(n) < 0.2] = np.nan
            cols[f"f{j}"] = x
        elif kind == 1:
            cols[f"i{j}"] = rng.integers(-(10**12), 10**12, n)
        elif kind == 2:
            cols[f"b{j}"] = rng.random(n) < 0.5
        else:
            cols[f"s,{j}"] = [
                None if rng.random() < 0.1 else "".join(rng.choice(alphabet, rng.integers(0, 5)))
                for _ in range(n)
            ]
    _same(pd.DataFrame(cols))


def test_other_frames_are_pandas_own_text(tmp_path):
    """Kinds the fast path leaves to pandas: the text is still pandas'."""
    frames = [
        pd.DataFrame({"t": pd.to_datetime(["2026-01-01", "2026-12-15"]), "x": [1.0, 2.0]}),
        pd.DataFrame({"c": pd.Categorical(["a", "b"])}),
        pd.DataFrame({"z": [1 + 2j, 3.0]}),
        pd.DataFrame({"f32": np.array([0.1, 0.2], dtype=np.float32)}),
        pd.DataFrame({"n": pd.array([1, None], dtype="Int64")}),
        pd.DataFrame({"o": [1, "a"]}),
        pd.DataFrame({"x": [1.0, 2.0]}, index=[5, 7]),
        pd.DataFrame([[1.0, 2.0]], columns=["a", "a"]),
        pd.DataFrame(),
    ]
    for frame in frames:
        _same(frame)
    write_frame_csv(frames[0], tmp_path / "a.csv")
    frames[0].to_csv(tmp_path / "b.csv", index=False)
    assert (tmp_path / "a.csv").read_bytes() == (tmp_path / "b.csv").read_bytes()
