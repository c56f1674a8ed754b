"""Sweep runs (kind ``sweep``: speed varying within the record) in the manifest, store, ls,
init, validation and reduce (order analysis: tests/test_reduce_sweeps.py)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from typer.testing import CliRunner

from mvtest.cli import app
from mvtest.errors import ManifestError
from mvtest.init import FileInfo, _guess_run
from mvtest.io import store as store_mod
from mvtest.io.manifest import RUN_KEYS, load_manifest
from mvtest.io.run import ChannelInfo, Run, RunMeta
from mvtest.io.store import SUMMARY_KEYS, Store, meta_sha256
from mvtest.io.validate import spin_warnings, sweep_warnings
from test_io_manifest import _write

runner = CliRunner()

SWEEP = """
[[runs]]
id = "cd-yz"
file = "raw/noise-1.csv"
kind = "sweep"
system = "seismic"
plane = "yz"
fs_hz = 2048
"""


def test_run_keys_keep_their_order_and_append_the_sweep_speeds():
    assert RUN_KEYS[:11] == (
        "id",
        "file",
        "kind",
        "system",
        "speed_rpm",
        "plane",
        "configuration",
        "added_mass_kg",
        "added_mass_radius_m",
        "repeat",
        "fs_hz",
    )
    assert RUN_KEYS[11:] == ("speed_start_rpm", "speed_end_rpm")


def test_a_sweep_block_and_a_sweep_table_row_load(tmp_path):
    (tmp_path / "runs.csv").write_text(
        "id,file,kind,system,plane,speed_start_rpm,speed_end_rpm\n"
        "ru-xz,raw/noise-1.csv,sweep,seismic,xz,0,7000\n"
        "n-1,raw/noise-1.csv,noise,seismic,xz,,\n"
    )
    body = SWEEP + "speed_start_rpm = 7000\nspeed_end_rpm = 0.0\n"
    path = _write(tmp_path, body + '\n[[run_tables]]\nfile = "runs.csv"\n')
    runs = {s.meta.run_id: s.meta for s in load_manifest(path).runs}
    cd, ru, noise = runs["cd-yz"], runs["ru-xz"], runs["n-1"]
    assert (cd.kind, cd.speed_rpm, cd.speed_start_rpm, cd.speed_end_rpm) == (
        "sweep",
        0.0,
        7000.0,
        0.0,
    )
    assert (ru.speed_start_rpm, ru.speed_end_rpm) == (0.0, 7000.0)
    assert (noise.speed_start_rpm, noise.speed_end_rpm) == (0.0, 0.0)


SWEEP_ERRORS = [
    (SWEEP + "speed_end_rpm = 0\n", r"\(run cd-yz\): a sweep run needs speed_start_rpm"),
    (SWEEP + "speed_start_rpm = 7000\n", r"\(run cd-yz\): a sweep run needs speed_end_rpm"),
    (
        SWEEP + "speed_start_rpm = 3000\nspeed_end_rpm = 3000\n",
        r"\(run cd-yz\): a sweep run needs speed_start_rpm != speed_end_rpm \(both 3000\)",
    ),
    (
        SWEEP + "speed_start_rpm = 0\nspeed_end_rpm = 0\n",
        r"speed_start_rpm != speed_end_rpm \(both 0\)",
    ),
    (
        SWEEP + "speed_start_rpm = -10\nspeed_end_rpm = 3000\n",
        r"\(run cd-yz\): speed_start_rpm must be >= 0, got -10",
    ),
    (
        SWEEP + "speed_start_rpm = 7000\nspeed_end_rpm = 7e6\n",
        r"speed_end_rpm = 7e\+06 is not plausible",
    ),
    (
        SWEEP + "speed_rpm = 3000\nspeed_start_rpm = 7000\nspeed_end_rpm = 0\n",
        r"\(run cd-yz\): a sweep run has no single speed_rpm \(got 3000\)",
    ),
    (
        SWEEP.replace('"sweep"', '"spin"') + "speed_rpm = 3000\nspeed_start_rpm = 7000\n",
        r"\(run cd-yz\): speed_start_rpm is only for a sweep run \(this run's kind is 'spin'\)",
    ),
    (
        SWEEP.replace('"sweep"', '"noise"') + "speed_end_rpm = 0\n",
        r"campaign\.toml: \[\[runs\]\] #1 \(run cd-yz\): speed_end_rpm is only for a sweep run",
    ),
    (
        SWEEP + "speed_start_rpm = 'fast'\nspeed_end_rpm = 0\n",
        r"speed_start_rpm must be a number, got 'fast'",
    ),
]


@pytest.mark.parametrize(("body", "match"), SWEEP_ERRORS)
def test_sweep_errors(tmp_path, body, match):
    with pytest.raises(ManifestError, match=match):
        load_manifest(_write(tmp_path, body))


def test_a_sweep_table_row_error_names_the_row(tmp_path):
    (tmp_path / "runs.csv").write_text(
        "id,file,kind,system,speed_rpm,speed_start_rpm,speed_end_rpm\n"
        "s1,raw/noise-1.csv,spin,seismic,150,100,200\n"
    )
    path = _write(tmp_path, '\n[[run_tables]]\nfile = "runs.csv"\n')
    with pytest.raises(ManifestError, match=r"runs\.csv row 2 \(run s1\): speed_start_rpm is only"):
        load_manifest(path)


def _sweep_run(run_id="cd-yz", start=4500.0, end=2500.0, n=4096, fs=1024.0, tacho=None) -> Run:
    rng = np.random.default_rng(0)
    data = [rng.standard_normal(n) for _ in range(2)]
    chans = [
        ChannelInfo("a1", "acceleration", "m/s^2", "y"),
        ChannelInfo("a2", "acceleration", "m/s^2", "y"),
    ]
    if tacho is not None:
        data.append(tacho)
        chans.append(ChannelInfo("tacho", "tacho", "V"))
    meta = RunMeta(
        run_id=run_id,
        kind="sweep",
        system="seismic",
        plane="yz",
        configuration="flexible",
        speed_start_rpm=start,
        speed_end_rpm=end,
    )
    return Run(meta=meta, data=np.array(data), fs_hz=fs, channels=tuple(chans))


def test_the_store_keeps_a_sweeps_speeds_and_old_fields_keep_their_positions(tmp_path):
    # the summary columns of the first stores keep their positions; the sweep's come last
    assert SUMMARY_KEYS[:10] == store_mod._META_FIELDS_0
    assert SUMMARY_KEYS[10] == "fs_hz" and SUMMARY_KEYS[-2:] == ("speed_start_rpm", "speed_end_rpm")
    with Store.create_or_open(tmp_path / "st") as st:
        st.write_run(_sweep_run())
        back = st.read_run("cd-yz")
        summ = st.run_summaries()["cd-yz"]
    assert (back.meta.kind, back.meta.speed_start_rpm, back.meta.speed_end_rpm) == (
        "sweep",
        4500.0,
        2500.0,
    )
    assert list(summ) == list(SUMMARY_KEYS)
    assert (summ["speed_start_rpm"], summ["speed_end_rpm"], summ["n_samples"]) == (
        4500.0,
        2500.0,
        4096,
    )
    # read again through a fresh handle: the index line gives the same summary
    with Store.open(tmp_path / "st") as st:
        assert st.run_summaries()["cd-yz"] == summ


def test_a_non_sweep_runs_meta_hash_is_what_it_was_before_sweeps():
    # the hash of a run with the sweep speeds at 0 leaves them out: a store of older runs is
    # not re-ingested for fields it never had. Reference: the hash computed by hand as before.
    run = _sweep_run(start=0.0, end=0.0)
    run = Run(
        meta=RunMeta(run_id="n", kind="noise", system="seismic"),
        data=run.data,
        fs_hz=run.fs_hz,
        channels=run.channels,
    )
    old_fields = store_mod._META_FIELDS_0
    meta = {f: getattr(run.meta, f) for f in old_fields} | {"extra": {}}
    payload = {
        "meta": meta,
        "fs_hz": float(run.fs_hz),
        "channels": [store_mod._channel_dict(c) for c in run.channels],
        "warnings": [],
        "start_time": "",
        "source_sha256": "",
        "shape": list(run.data.shape),
    }
    assert meta_sha256(run) == store_mod._sha256_json(payload)
    assert meta_sha256(_sweep_run()) != meta_sha256(_sweep_run(end=2000.0))


def test_an_index_line_of_an_older_mvtest_reads_the_sweep_speeds_as_0(tmp_path):
    from test_store import make_run

    root = tmp_path / "st"
    with Store.create_or_open(root) as st:
        st.write_run(make_run("r1"))
        st.compact_index()
    lines = (root / "index.jsonl").read_text().splitlines()
    edited = [lines[0]]
    for line in lines[1:]:
        e = json.loads(line)
        for k in ("speed_start_rpm", "speed_end_rpm"):
            del e["run"][k]
        edited.append(json.dumps(e, sort_keys=True))
    (root / "index.jsonl").write_text("\n".join(edited) + "\n")
    with Store.open(root) as st:
        s = st.run_summaries()["r1"]
    assert (s["speed_start_rpm"], s["speed_end_rpm"]) == (0.0, 0.0)


def _tacho(fs, n, f0, rate, psi0=-0.3):
    t = np.arange(n) / fs
    psi = psi0 + 2 * math.pi * (f0 * t + 0.5 * rate * t**2)
    return 5.0 * (np.mod(psi, 2 * math.pi) < 1.5)  # 24 % duty: >= 3 samples high at 4500 rpm


def test_sweep_tacho_check_warns_only_when_the_ends_are_off():
    fs, n = 1024.0, 8192
    f0, f1 = 4500 / 60, 2500 / 60
    rate = (f1 - f0) / ((n - 1) / fs)
    good = _sweep_run(n=n, tacho=_tacho(fs, n, f0, rate))
    assert sweep_warnings(good.data, good.channels, fs, good.meta, tolerance=0.02) == []
    # a run-up recorded as a coast-down (the manifest's speeds swapped): both ends warned
    swapped = _sweep_run(start=2500.0, end=4500.0, n=n, tacho=_tacho(fs, n, f0, rate))
    got = sweep_warnings(swapped.data, swapped.channels, fs, swapped.meta, tolerance=0.02)
    assert len(got) == 2
    assert got[0].startswith("sweep tacho at the start reads 44") and "2500 -> 4500" in got[0]
    # the spin check has nothing to say about a sweep
    assert spin_warnings(good.data, good.channels, fs, good.meta, tolerance=0.02) == []
    # no tacho: nothing checked; a tacho of 2 pulses: said so
    bare = _sweep_run(n=n)
    assert sweep_warnings(bare.data, bare.channels, fs, bare.meta, tolerance=0.02) == []
    few = np.zeros(n)
    few[100:110] = few[4000:4010] = 5.0
    two = _sweep_run(n=n, tacho=few)
    (msg,) = sweep_warnings(two.data, two.channels, fs, two.meta, tolerance=0.02)
    assert "the tacho has 2 once-per-rev pulse(s), need at least 3" in msg


def test_init_drafts_a_sweep_row_from_its_file_name():
    row = _guess_run(FileInfo(path="raw/coastdown-flex-xz-4500-2500rpm-r1.tdms", fs_hz=1024.0))
    assert (row["kind"], row["speed_rpm"], row["speed_start_rpm"], row["speed_end_rpm"]) == (
        "sweep",
        "",
        4500.0,
        2500.0,
    )
    assert (row["plane"], row["repeat"], row["configuration"]) == ("xz", 1, "flex")
    vague = _guess_run(FileInfo(path="raw/runup-yz.tdms", fs_hz=1024.0))
    assert (vague["kind"], vague["speed_start_rpm"], vague["speed_end_rpm"]) == (
        "sweep",
        "TODO",
        "TODO",
    )
    spin = _guess_run(FileInfo(path="raw/flex-yz-1500rpm-r2.tdms", fs_hz=1024.0))
    assert (spin["kind"], spin["speed_rpm"], spin["speed_start_rpm"]) == ("spin", 1500.0, "")


@pytest.fixture(scope="module")
def sweep_store(tmp_path_factory: pytest.TempPathFactory):
    """A simulated coast-down and a spin run, ingested."""
    from mvtest.ingest import ingest_campaign
    from mvtest.simulate import simulate_campaign

    root = tmp_path_factory.mktemp("sweep")
    simulate_campaign(
        root / "c", seed=2, preset="small", only=["coastdown-flex-yz-r1", "flex-yz-3500-r1"]
    )
    res = ingest_campaign(root / "c" / "campaign.toml", root / "st")
    assert not res.failed
    return root / "st"


def test_ls_shows_a_sweeps_speeds_and_reduce_reduces_it(sweep_store, tmp_path):
    import shutil

    root = tmp_path / "st"
    shutil.copytree(sweep_store, root)
    res = runner.invoke(app, ["ls", str(root)])
    assert res.exit_code == 0, res.output
    assert "5000..2000" in res.stdout and "3500" in res.stdout
    assert "0 warnings" in res.stdout  # the simulated tacho agrees with the nominal speeds
    res = runner.invoke(app, ["ls", str(root), "--json"])
    rows = {r["run_id"]: r for r in json.loads(res.stdout)}
    cd = rows["coastdown-flex-yz-r1"]
    assert (cd["kind"], cd["speed_start_rpm"], cd["speed_end_rpm"]) == ("sweep", 5000.0, 2000.0)
    from mvtest.reduce import reduce_store

    summary = reduce_store(root)
    assert summary.failed == [] and summary.runs_reduced == len(rows)
    runs_csv = (root / "reduced" / "runs.csv").read_text()
    assert "flex-yz-3500-r1" in runs_csv and "coastdown-flex-yz-r1" in runs_csv
    tracks = (root / "reduced" / "order_tracks.csv").read_text().splitlines()
    assert len(tracks) > 1 and all("coastdown-flex-yz-r1" in t for t in tracks[1:])
    res = runner.invoke(app, ["reduce", str(root)])
    assert res.exit_code == 0, res.output
    assert "skipped" not in res.output
    got = json.loads(runner.invoke(app, ["reduce", str(root), "--json"]).stdout)
    assert "skipped" not in got and got["failed"] == []


@pytest.mark.parametrize("fmt", ["tdms", "uff", "mat", "csv"])
def test_every_reader_reads_a_sweep_length_record(tmp_path, fmt):
    """Readers know no kinds: a minute of a simulated coast-down reads back as written."""
    import datetime as dt

    from mvtest.io.readers import read_raw
    from mvtest.simulate import writers

    fs, n = 1024.0, 60 * 1024
    t = np.arange(n) / fs
    f = 75.0 - 0.5 * t  # a coast-down's 1×, Hz
    psi = 2 * math.pi * np.cumsum(f) / fs
    chans = {"a1": 0.1 * np.sin(psi), "a2": 0.05 * np.cos(psi), "tacho": 5.0 * (np.sin(psi) > 0.9)}
    units = dict.fromkeys(chans, "V")
    path = tmp_path / f"cd.{fmt}"
    start = dt.datetime(2024, 3, 4, 20, 0, 0)
    if fmt == "tdms":
        writers.write_tdms(path, "seismic", chans, units, fs, start, {"name": "cd"})
    elif fmt == "uff":
        writers.write_uff58(path, chans, units, dict.fromkeys(chans, "y"), fs, start, "cd", "t")
    elif fmt == "mat":
        writers.write_mat(path, chans, fs, {"run_id": "cd"})
    else:
        writers.write_csv(path, chans, units, fs, time_column=True, header_fs=False)
    raw = read_raw(path)
    names = {k.split("/")[-1]: k for k in raw.channels}
    for k, x in chans.items():
        got = np.asarray(raw.channels[names[k]])
        assert got.size == n
        # the writers store float32: 6e-8 relative of each channel's range
        assert np.max(np.abs(got - x)) <= 1e-6 * max(1.0, np.max(np.abs(x)))
