"""Raw acquisition files in the formats a lab's DAQs write, through each format's own library.

Every writer is deterministic (same input → same bytes), so the committed sample campaign can be
checked byte for byte: TDMS via npTDMS ``TdmsWriter`` (float32, ``wf_increment``,
``wf_start_time``, ``unit_string``), UFF58 via pyuff (binary, one dataset per channel, channel
name in ``id1``; pyuff stores doubles), MATLAB via ``scipy.io.savemat`` (float32 top-level
variables plus ``fs_hz``; the 116-byte descriptive header, where scipy puts the creation time,
is overwritten with a fixed text), CSV through numpy formatting (``%.7e``; time column optional).
"""

from __future__ import annotations

import datetime as dt
from pathlib import Path

import numpy as np

__all__ = ["write_csv", "write_mat", "write_tdms", "write_uff58", "MAT_HEADER"]

#: The MAT-file descriptive text (116 bytes, space padded) written instead of scipy's, which
#: embeds the creation time and would make every regeneration differ.
MAT_HEADER = b"MATLAB 5.0 MAT-file, Platform: mvtest simulate, deterministic header"


def write_tdms(
    path: Path,
    group: str,
    channels: dict[str, np.ndarray],
    units: dict[str, str],
    fs_hz: float,
    start: dt.datetime,
    root_props: dict[str, str],
) -> None:
    """One segment, one group; channels float32 with NI waveform properties."""
    from nptdms import ChannelObject, GroupObject, RootObject, TdmsWriter

    t0 = np.datetime64(start.replace(tzinfo=None), "us")
    objs = [RootObject(properties=dict(root_props)), GroupObject(group, properties={})]
    for name, data in channels.items():
        data = np.asarray(data, dtype=np.float32)
        objs.append(
            ChannelObject(
                group,
                name,
                data,
                properties={
                    "wf_increment": 1.0 / fs_hz,
                    "wf_start_time": t0,
                    "wf_start_offset": 0.0,
                    "wf_samples": int(data.size),
                    "unit_string": units.get(name, ""),
                    "NI_ChannelName": name,
                },
            )
        )
    with TdmsWriter(str(path)) as w:
        w.write_segment(objs)


_UFF_DIRS = {"x": 1, "y": 2, "z": 3, "": 0}


def write_uff58(
    path: Path,
    channels: dict[str, np.ndarray],
    units: dict[str, str],
    axes: dict[str, str],
    fs_hz: float,
    start: dt.datetime,
    run_id: str,
    note: str,
) -> None:
    """Binary UFF58 time responses, one dataset per channel (``id1`` = channel name)."""
    import pyuff

    path = Path(path)
    path.write_bytes(b"")  # pyuff's binary writer is reliable in 'add' mode only
    date = start.strftime("%d-%b-%y %H:%M:%S").upper()
    sets = []
    for node, (name, data) in enumerate(channels.items(), start=1):
        data = np.asarray(data, dtype=np.float32).astype(np.float64)
        sets.append(
            pyuff.prepare_58(
                binary=1,
                func_type=1,
                rsp_node=node,
                rsp_dir=_UFF_DIRS[axes.get(name, "")],
                ref_node=0,
                ref_dir=0,
                data=data,
                x=np.arange(data.size) / fs_hz,
                id1=name,
                id2=f"run {run_id}",
                id3=date,
                id4=note,
                id5="NONE",
                ordinate_axis_units_lab=units.get(name, ""),
                abscissa_axis_units_lab="s",
                abscissa_spacing=1,
                abscissa_spec_data_type=17,
                ordinate_spec_data_type=0,
                orddenom_spec_data_type=0,
                z_axis_spec_data_type=0,
            )
        )
    pyuff.UFF(str(path)).write_sets(sets, mode="add")


def write_mat(
    path: Path, channels: dict[str, np.ndarray], fs_hz: float, extra: dict[str, object]
) -> None:
    """MATLAB v5 file: float32 column variables, scalar ``fs_hz``, strings in ``extra``."""
    import scipy.io

    data: dict[str, object] = {k: np.asarray(v, dtype=np.float32) for k, v in channels.items()}
    data["fs_hz"] = float(fs_hz)
    data.update(extra)
    scipy.io.savemat(str(path), data, do_compression=False, oned_as="column")
    with open(path, "r+b") as fh:
        fh.write(MAT_HEADER.ljust(116, b" "))


def write_csv(
    path: Path,
    channels: dict[str, np.ndarray],
    units: dict[str, str],
    fs_hz: float,
    *,
    time_column: bool,
    header_fs: bool,
) -> None:
    """CSV with optional ``time_s`` column and ``# key = value`` header comments.

    Values are printed to float32 precision (``%.7e``); the time column (``i/fs``) exactly
    to 10 decimals, which represents multiples of 1/1024 s without rounding.
    """
    names = list(channels)
    cols = [np.asarray(channels[k], dtype=np.float32).astype(np.float64) for k in names]
    n = cols[0].size if cols else 0
    lines = []
    if header_fs:
        lines.append(f"# fs_hz = {fs_hz:g}")
    lines += [f"# unit {k} = {units[k]}" for k in names if units.get(k)]
    head = (["time_s"] if time_column else []) + names
    fmt = ",".join((["%.10f"] if time_column else []) + ["%.7e"] * len(names))
    table = np.column_stack(([np.arange(n) / fs_hz] if time_column else []) + cols)
    with open(path, "w", encoding="ascii", newline="\n") as fh:
        for ln in lines:
            fh.write(ln + "\n")
        fh.write(",".join(head) + "\n")
        np.savetxt(fh, table, fmt=fmt, delimiter=",")
