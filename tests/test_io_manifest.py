"""The campaign manifest: the three run forms, the rig and channel sections, and every error."""

from __future__ import annotations

import hashlib
import textwrap

import pytest

from mvtest.errors import ManifestError
from mvtest.io.manifest import load_manifest

HEAD = """\
[campaign]
name = "t"
description = "test campaign"
min_resolution_hz = 0.5
spin_tolerance = 0.02

[rig.seismic]
Ms_kg = 31.2
Isxx_kg_m2 = 0.92
Isyy_kg_m2 = 0.92
Iszz_kg_m2 = 1.10
d1_m = 0.10
d2_m = 0.06
d3_m = 0.15

[rig.kistler]
type = "9253B12"
a_m = 0.1
b_m = 0.12
az0_m = -0.05

[channels.seismic]
a1 = { source = "A1", quantity = "acceleration", axis = "y", sensitivity = 1000.0, sensitivity_unit = "mV/g", raw_unit = "V" }
a2 = { source = "a2", quantity = "acceleration", axis = "y", sensitivity = 1000.0, sensitivity_unit = "mV/g", raw_unit = "V", sign = -1 }
tacho = { quantity = "tacho", sensitivity = 1.0, sensitivity_unit = "V/V", raw_unit = "V", optional = true }

[channels.kistler]
fx12 = { source = "Fx12", quantity = "force", axis = "x", amplifier_N_per_V = 50.0, raw_unit = "V" }
fx34 = { quantity = "force", axis = "x", amplifier_N_per_V = 50.0, raw_unit = "V" }
fy14 = { quantity = "force", axis = "y", amplifier_N_per_V = 50.0, raw_unit = "V" }
fy23 = { quantity = "force", axis = "y", amplifier_N_per_V = 50.0, raw_unit = "V" }
fz1 = { quantity = "force", axis = "z", amplifier_N_per_V = 50.0, raw_unit = "V" }
fz2 = { quantity = "force", axis = "z", amplifier_N_per_V = 50.0, raw_unit = "V" }
fz3 = { quantity = "force", axis = "z", amplifier_N_per_V = 50.0, raw_unit = "V" }
fz4 = { quantity = "force", axis = "z", amplifier_N_per_V = 50.0, raw_unit = "V" }
"""  # noqa: E501

RUN = """
[[runs]]
id = "noise-1"
file = "raw/noise-1.csv"
kind = "noise"
system = "seismic"
plane = "yz"
fs_hz = 2048
"""


def _write(tmp_path, body: str, files=("raw/noise-1.csv",), head: str = HEAD):
    for f in files:
        p = tmp_path / f
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text("a1\n0\n")
    path = tmp_path / "campaign.toml"
    path.write_text(head + textwrap.dedent(body))
    return path


def test_full_manifest(tmp_path):
    (tmp_path / "runs.csv").write_text(
        "id,file,kind,system,speed_rpm,plane,repeat,operator\n"
        "k-1,raw/k1.csv,spin,kistler,1200,xz,2,jz\n"
    )
    body = (
        RUN
        + """
    [[run_tables]]
    file = "runs.csv"

    [[run_patterns]]
    glob = "raw/flex-{plane}-{speed_rpm}rpm-r{repeat}.csv"
    kind = "spin"
    system = "seismic"
    configuration = "flexible"
    id = "flex-{plane}-{speed_rpm}-r{repeat}"

    [[run_patterns]]
    glob = "raw/std/{label}.csv"
    kind = "standstill"
    system = "seismic"
    plane = "yz"
    """
    )
    files = (
        "raw/noise-1.csv",
        "raw/k1.csv",
        "raw/flex-yz-3400rpm-r1.csv",
        "raw/flex-xz-600rpm-r2.csv",
        "raw/flex-yz-badname.csv",
        "raw/std/morning.csv",
    )
    path = _write(tmp_path, body, files)
    c = load_manifest(path)
    assert c.name == "t" and c.description == "test campaign"
    assert c.sha256 == hashlib.sha256(path.read_bytes()).hexdigest()
    assert c.min_resolution_hz == 0.5 and c.spin_tolerance == 0.02
    assert c.seismic.Ms_kg == 31.2 and c.seismic.body_mass_kg is None
    assert c.kistler.b_m == 0.12
    assert c.rig_dict() == {
        "seismic": {
            "Ms_kg": 31.2,
            "Isxx_kg_m2": 0.92,
            "Isyy_kg_m2": 0.92,
            "Iszz_kg_m2": 1.10,
            "d1_m": 0.10,
            "d2_m": 0.06,
            "d3_m": 0.15,
        },
        "kistler": {"type": "9253B12", "a_m": 0.1, "b_m": 0.12, "az0_m": -0.05},
    }
    assert list(c.channels["seismic"]) == ["a1", "a2", "tacho"]
    a2 = c.channels["seismic"]["a2"]
    assert (a2.source, a2.sign, a2.sensitivity, a2.sensitivity_unit) == ("a2", -1, 1000.0, "mV/g")
    assert c.channels["seismic"]["tacho"].source == "tacho"  # source defaults to the name
    assert c.channels["seismic"]["tacho"].optional
    assert c.channels["kistler"]["fx12"].amplifier_N_per_V == 50.0

    ids = [r.meta.run_id for r in c.runs]
    # blocks, then tables, then patterns (sorted matches); the bad name does not match.
    assert ids == ["noise-1", "k-1", "flex-xz-600-r2", "flex-yz-3400-r1", "morning"]
    by = {r.meta.run_id: r for r in c.runs}
    assert by["noise-1"].fs_hz == 2048.0 and by["noise-1"].path == tmp_path / "raw/noise-1.csv"
    assert by["noise-1"].path.is_absolute()
    k = by["k-1"].meta
    assert (k.kind, k.system, k.speed_rpm, k.plane, k.repeat) == (
        "spin",
        "kistler",
        1200.0,
        "xz",
        2,
    )
    assert dict(k.extra) == {"operator": "jz"}
    f = by["flex-yz-3400-r1"]
    assert (f.meta.speed_rpm, f.meta.plane, f.meta.repeat, f.meta.configuration) == (
        3400.0,
        "yz",
        1,
        "flexible",
    )
    assert f.meta.source == "raw/flex-yz-3400rpm-r1.csv" and f.fs_hz is None
    assert dict(by["morning"].meta.extra) == {"label": "morning"}
    assert c.run("k-1") is by["k-1"]
    with pytest.raises(ManifestError, match=r"no run 'k-2' \(did you mean 'k-1'\?\)"):
        c.run("k-2")


def test_seismic_body_keys_and_defaults(tmp_path):
    head = HEAD.replace(
        "d3_m = 0.15\n",
        "d3_m = 0.15\nbody_mass_kg = 30.0\nbody_Ixx_kg_m2 = 0.8\n"
        "body_cm_below_system_cm_m = -0.01\n",
    )
    c = load_manifest(_write(tmp_path, RUN, head=head))
    assert c.seismic.body_mass_kg == 30.0 and c.seismic.body_cm_below_system_cm_m == -0.01
    assert c.rig_dict()["seismic"]["body_mass_kg"] == 30.0
    assert "body_Iyy_kg_m2" not in c.rig_dict()["seismic"]  # optional: nothing reads it
    no_camp_opts = HEAD.replace("min_resolution_hz = 0.5\nspin_tolerance = 0.02\n", "")
    c = load_manifest(_write(tmp_path, RUN, head=no_camp_opts))
    assert c.min_resolution_hz is None and c.spin_tolerance == 0.05


# Each case: (replacement in HEAD or body to apply, expected message regex).
RUN_ERRORS = [
    (
        RUN.replace('kind = "noise"', 'kind = "noise"\nspeed = 3'),
        r"campaign\.toml: \[\[runs\]\] #1 \(run noise-1\): unknown key 'speed' "
        r"\(did you mean 'speed_rpm'\?\)",
    ),
    (RUN.replace('kind = "noise"\n', ""), r"\(run noise-1\): missing key 'kind'"),
    (
        RUN.replace('"noise"', '"spinning"'),
        r"\(run noise-1\): unknown kind 'spinning' \(did you mean 'spin'\?\) "
        r"\(known: spin, noise, standstill, sweep\)",
    ),
    (
        RUN.replace('system = "seismic"', 'system = "seismik"'),
        r"\(run noise-1\): unknown system 'seismik'",
    ),
    (RUN.replace('"yz"', '"xy"'), r"\(run noise-1\): unknown plane 'xy'"),
    (
        RUN.replace('"raw/noise-1.csv"', '"raw/none.csv"'),
        r"\(run noise-1\): file raw/none.csv does not exist",
    ),
    (RUN.replace('"noise"', '"spin"'), r"\(run noise-1\): a spin run needs speed_rpm > 0"),
    (RUN.replace("fs_hz = 2048", "fs_hz = -1"), r"\(run noise-1\): fs_hz must be > 0"),
    (RUN.replace("fs_hz = 2048", 'fs_hz = "fast"'), r"fs_hz must be a number, got 'fast'"),
    (RUN.replace("fs_hz = 2048", "repeat = 1.5"), r"repeat must be a whole number"),
    (RUN.replace('"noise-1"', '"a/b"'), r"bad run id 'a/b'"),
    (
        RUN + RUN,
        r"\[\[runs\]\] #2 \(run noise-1\): duplicate run id 'noise-1' "
        r"\(first declared in \[\[runs\]\] #1",
    ),
    (
        RUN.replace('"seismic"', '"kistler"').replace('plane = "yz"\n', ""),
        None,
    ),  # kistler with a rig and a map: fine
    ("", r"campaign\.toml: declares no runs"),
    (
        '\n[[run_tables]]\nfile = "missing.csv"\n',
        r"\[\[run_tables\]\] #1: run table missing\.csv does not exist",
    ),
    (
        '\n[[run_tables]]\nfile = "runs.csv"\nsep = ";"\n',
        r"\[\[run_tables\]\] #1: unknown key 'sep'",
    ),
    (
        '\n[[run_patterns]]\nglob = "raw/x-{speed_rpm}.csv"\nkind = "spin"\nsystem = "seismic"\n',
        r"\[\[run_patterns\]\] #1 \(glob 'raw/x-\{speed_rpm\}\.csv'\): matches no file",
    ),
    (
        '\n[[run_patterns]]\nglob = "raw/{x}.csv"\nid = "r-{y}"\nkind = "noise"\n'
        'system = "seismic"\n',
        r"id template uses \{y\}, which the glob lacks",
    ),
    (
        '\n[[run_patterns]]\nglob = "raw/{kind}.csv"\nkind = "noise"\nsystem = "seismic"\n',
        r"'kind' is both a glob field and a default",
    ),
    (
        '\n[[run_patterns]]\nglob = "raw/{file}.csv"\nkind = "noise"\nsystem = "seismic"\n',
        r"\{file\} cannot be a glob field",
    ),
    (
        '\n[[run_patterns]]\nglob = "raw/{speed_rpm}.csv"\nkind = "spin"\nsystem = "seismic"\n',
        r"file raw/noise-1\.csv.*speed_rpm must be a number, got 'noise-1'",
    ),
]


@pytest.mark.parametrize(("body", "match"), RUN_ERRORS)
def test_run_errors(tmp_path, body, match):
    (tmp_path / "runs.csv").write_text("id,file,kind,system\n")
    path = _write(tmp_path, body)
    if match is None:
        assert load_manifest(path).runs[0].meta.system == "kistler"
        return
    with pytest.raises(ManifestError, match=match):
        load_manifest(path)


TABLE_ERRORS = [
    ("id,file,kind\nr1,raw/noise-1.csv,noise\n", r"run table runs\.csv: missing column 'system'"),
    (
        "id,file,kind,system\nr1,raw/noise-1.csv,noise\n",
        r"run table runs\.csv row 2: has 3 fields, the header has 4",
    ),
    (
        "id,file,kind,system\nr1,raw/noise-1.csv,nois,seismic\n",
        r"run table runs\.csv row 2 \(run r1\): unknown kind 'nois'",
    ),
    (
        "id,file,kind,system\nnoise-1,raw/noise-1.csv,noise,seismic\n",
        r"run table runs\.csv row 2 \(run noise-1\): duplicate run id 'noise-1' "
        r"\(first declared in \[\[runs\]\] #1",
    ),
    (
        "id,file,kind,system\n,raw/noise-1.csv,noise,seismic\n",
        r"run table runs\.csv row 2: missing key 'id'",
    ),
    ("", r"run table runs\.csv: is empty"),
]


@pytest.mark.parametrize(("table", "match"), TABLE_ERRORS)
def test_run_table_errors(tmp_path, table, match):
    (tmp_path / "runs.csv").write_text(table)
    path = _write(tmp_path, RUN + '\n[[run_tables]]\nfile = "runs.csv"\n')
    with pytest.raises(ManifestError, match=match):
        load_manifest(path)


def test_duplicate_id_between_pattern_and_block(tmp_path):
    body = RUN + (
        '\n[[run_patterns]]\nglob = "raw/{label}.csv"\nkind = "noise"\nsystem = "seismic"\n'
    )
    with pytest.raises(ManifestError, match=r"file raw/noise-1\.csv: duplicate run id 'noise-1'"):
        load_manifest(_write(tmp_path, body))


HEAD_ERRORS = [
    ('name = "t"', 'nme = "t"', r"\[campaign\]: unknown key 'nme' \(did you mean 'name'\?\)"),
    ('name = "t"\n', "", r"\[campaign\]: missing key 'name'"),
    ("[campaign]", "[campain]", r"campaign\.toml: unknown key 'campain'"),
    ("spin_tolerance = 0.02", "spin_tolerance = 0", r"spin_tolerance must be > 0"),
    ("Ms_kg = 31.2\n", "", r"\[rig\.seismic\]: missing key 'Ms_kg'"),
    ("Ms_kg = 31.2", "Ms_kg = -1", r"\[rig\.seismic\]: Ms_kg must be > 0"),
    ("Ms_kg = 31.2", "Ms = 31.2", r"\[rig\.seismic\]: unknown key 'Ms' \(did you mean 'Ms_kg'"),
    ('type = "9253B12"\n', "", r"\[rig\.kistler\]: missing key 'type'"),
    ("[rig.kistler]", "[rig.kistlr]", r"\[rig\]: unknown key 'kistlr'"),
    ("[channels.kistler]", "[channels.kistlr]", r"\[channels\]: unknown system 'kistlr'"),
    ("a2 = {", "a5 = {", r"\[channels\.seismic\]: unknown sensor 'a5'"),
    ('source = "a2"', 'source = "A1"', r"source 'A1' is used by more than one sensor"),
    (
        '"mV/g", raw_unit = "V", sign',
        '"mV/furlong", raw_unit = "V", sign',
        r"channel seismic\.a2: unknown sensitivity_unit 'mV/furlong'",
    ),
    (
        'raw_unit = "V", sign',
        'raw_unit = "kV", sign',
        r"channel seismic\.a2: unknown raw_unit 'kV'",
    ),
    (
        'raw_unit = "V", sign',
        'raw_unit = "pC", sign',
        r"channel seismic\.a2: raw_unit 'pC' does not match the numerator of sensitivity_unit",
    ),
    (
        'quantity = "acceleration", axis = "y", sensitivity = 1000.0, sensitivity_unit = "mV/g", '
        'raw_unit = "V", sign',
        'quantity = "force", axis = "y", sensitivity = 1000.0, sensitivity_unit = "mV/g", '
        'raw_unit = "V", sign',
        r"channel seismic\.a2: sensitivity_unit 'mV/g' gives acceleration",
    ),
    ("sign = -1", "sign = 2", r"channel seismic\.a2: sign must be 1 or -1, got 2"),
    ("sign = -1", "gain = 2", r"channel seismic\.a2: unknown key 'gain'"),
    (
        'axis = "y", sensitivity = 1000.0, sensitivity_unit = "mV/g", raw_unit = "V", sign',
        'axis = "w", sensitivity = 1000.0, sensitivity_unit = "mV/g", raw_unit = "V", sign',
        r"channel seismic\.a2: axis must be x, y or z",
    ),
    ("sign = -1", 'optional = "yes"', r"optional must be true or false"),
    (
        'sensitivity = 1000.0, sensitivity_unit = "mV/g", raw_unit = "V", sign',
        'sensitivity_unit = "mV/g", raw_unit = "V", sign',
        r"channel seismic\.a2: missing key 'sensitivity'",
    ),
    (
        'sensitivity = 1000.0, sensitivity_unit = "mV/g", raw_unit = "V", sign',
        'sensitivity = 0.0, sensitivity_unit = "mV/g", raw_unit = "V", sign',
        r"channel seismic\.a2: sensitivity must not be 0",
    ),
    (
        "amplifier_N_per_V = 50.0,",
        "amplifier_N_per_V = 50.0, sensitivity = 1.0,",
        r"channel kistler\.fx12: give either amplifier_N_per_V or sensitivity",
    ),
    (
        'quantity = "force", axis = "x", amplifier',
        'quantity = "acceleration", axis = "x", amplifier',
        r"amplifier_N_per_V needs quantity 'force'",
    ),
    (
        'quantity = "tacho", sensitivity = 1.0, sensitivity_unit = "V/V"',
        'quantity = "speed", sensitivity = 1.0, sensitivity_unit = "V/V"',
        r"channel seismic\.tacho: unknown quantity 'speed'",
    ),
    (
        'quantity = "tacho", sensitivity = 1.0, sensitivity_unit = "V/V"',
        'quantity = "tacho", sensitivity = 1.0, sensitivity_unit = "V/V", x = 1',
        r"channel seismic\.tacho: unknown key 'x'",
    ),
]


@pytest.mark.parametrize(("old", "new", "match"), HEAD_ERRORS)
def test_head_errors(tmp_path, old, new, match):
    assert old in HEAD
    path = _write(tmp_path, RUN, head=HEAD.replace(old, new, 1))
    with pytest.raises(ManifestError, match=match):
        load_manifest(path)


def test_system_without_channel_map_or_rig(tmp_path):
    no_map = HEAD[: HEAD.index("[channels.kistler]")]
    body = RUN.replace('"seismic"', '"kistler"')
    with pytest.raises(
        ManifestError,
        match=r"\(run noise-1\): system 'kistler' has no channel "
        r"map \[channels\.kistler\]",
    ):
        load_manifest(_write(tmp_path, body, head=no_map))
    start, end = HEAD.index("[rig.kistler]"), HEAD.index("[channels.seismic]")
    no_rig = HEAD[:start] + HEAD[end:]
    with pytest.raises(
        ManifestError,
        match=r"\(run noise-1\): system 'kistler' is used but "
        r"there is no \[rig\.kistler\]",
    ):
        load_manifest(_write(tmp_path, body, head=no_rig))


def test_unreadable_manifests(tmp_path):
    with pytest.raises(ManifestError, match=r"nope\.toml: manifest does not exist"):
        load_manifest(tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[campaign\nname = 1\n")
    with pytest.raises(ManifestError, match=r"bad\.toml: not valid TOML"):
        load_manifest(bad)
    bad.write_bytes(b"\xff\xfe[campaign]")
    with pytest.raises(ManifestError, match=r"bad\.toml: manifest is not UTF-8"):
        load_manifest(bad)


# --- issue 8 item 4: what reduce needs is checked here (mvtest.io.systems) -------------------
MINIMAL_SEISMIC = """\
[campaign]
name = "t"

[rig.seismic]
Ms_kg = 31.2
Isxx_kg_m2 = 0.92
d1_m = 0.10
d2_m = 0.06

[channels.seismic]
a1 = { quantity = "acceleration", axis = "y", raw_unit = "m/s^2" }
a2 = { quantity = "acceleration", axis = "y", raw_unit = "m/s^2" }
"""


def test_a1_a2_and_the_eq28_keys_are_enough(tmp_path):
    # no a3/a4, no d3_m, no Isyy/Iszz: Eq. 28 needs none of them
    c = load_manifest(_write(tmp_path, RUN, head=MINIMAL_SEISMIC))
    assert c.rig_dict() == {
        "seismic": {"Ms_kg": 31.2, "Isxx_kg_m2": 0.92, "d1_m": 0.10, "d2_m": 0.06}
    }
    assert c.seismic.d3_m is None and c.seismic.Isyy_kg_m2 is None
    assert list(c.channels["seismic"]) == ["a1", "a2"]


NEEDS_ERRORS = [
    # (head edit old -> new, run edit old -> new, expected message)
    (
        ("a2 = {", "# a2 = {"),
        None,
        r"campaign\.toml: \[\[runs\]\] #1 \(run noise-1\): \[channels\.seismic\] has no a2, "
        r"which every seismic run needs \(required: a1, a2\)",
    ),
    (
        ('a1 = { quantity = "acceleration",', 'a1 = { optional = true, quantity = "acceleration",'),
        None,
        r"campaign\.toml: channel seismic\.a1: cannot be optional: every seismic run needs it",
    ),
    (
        None,
        ('plane = "yz"\n', ""),
        r"\(run noise-1\): a seismic run needs plane = xz or yz",
    ),
    (
        (
            "[channels.seismic]\n",
            '[channels.seismic]\na3 = { quantity = "acceleration", '
            'axis = "z", raw_unit = "m/s^2" }\n',
        ),
        None,
        r"\[rig\.seismic\]: missing key 'd3_m' \(the channel map has a3: the Eq\. 27 "
        r"cross-check needs",
    ),
    (
        ("d2_m = 0.06\n", "d2_m = 0.06\nbody_mass_kg = 25.0\n"),
        None,
        r"\[rig\.seismic\]: the seismic body needs body_mass_kg, body_Ixx_kg_m2, "
        r"body_cm_below_system_cm_m together: body_mass_kg given, body_Ixx_kg_m2, "
        r"body_cm_below_system_cm_m missing",
    ),
    (
        ("d2_m = 0.06\n", ""),
        None,
        r"\[rig\.seismic\]: missing key 'd2_m'",
    ),
]


@pytest.mark.parametrize(("head_edit", "run_edit", "match"), NEEDS_ERRORS)
def test_what_reduce_needs_is_refused_at_load(tmp_path, head_edit, run_edit, match):
    head = MINIMAL_SEISMIC if head_edit is None else MINIMAL_SEISMIC.replace(*head_edit)
    body = RUN if run_edit is None else RUN.replace(*run_edit)
    assert head != MINIMAL_SEISMIC or body != RUN  # the edit applied
    with pytest.raises(ManifestError, match=match):
        load_manifest(_write(tmp_path, body, head=head))


def test_kistler_runs_need_all_eight_channels(tmp_path):
    head = HEAD.replace(
        'fx34 = { quantity = "force", axis = "x", amplifier_N_per_V = 50.0, raw_unit = "V" }\n', ""
    )
    body = RUN.replace('"seismic"', '"kistler"')
    with pytest.raises(ManifestError, match=r"\[channels\.kistler\] has no fx34, which every"):
        load_manifest(_write(tmp_path, body, head=head))
