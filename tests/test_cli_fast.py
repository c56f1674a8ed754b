"""The typer-free fast start (mvtest.cli._fast) against typer, for every registered command.

* the option table the fast path derives from each command function equals the click command
  typer builds from it (names, flag pairs, defaults, required, multiplicity, ranges);
* for sample command lines of every command, both paths pass the command function the same
  keyword arguments (values and types), and with the libraries stubbed print the same lines
  and exit with the same code;
* plain `mvtest ls` / `mvtest reduce` lines start without typer, click or pydantic;
* everything unusual goes to typer; declarations the parser does not know make a command typer's.
"""

from __future__ import annotations

import enum
import functools
import json
import os
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace
from typing import Annotated, Any

import pytest
import typer
import typer.main
from typer.testing import CliRunner

import mvtest.cli as cli
from _campaign_factory import make_campaign
from mvtest.cli import _fast
from mvtest.errors import ManifestError, StoreError, StoreLockedError
from mvtest.ingest import ingest_campaign

PAPER = str(Path(__file__).resolve().parents[1] / "configs" / "paper-wheel.toml")
runner = CliRunner()


def _click_commands(app: Any) -> dict[tuple[str, ...], Any]:
    """Every leaf command typer builds: path -> click command."""
    out: dict[tuple[str, ...], Any] = {}

    def walk(cmd: Any, path: tuple[str, ...]) -> None:
        subs = getattr(cmd, "commands", None)
        if subs is None:
            out[path] = cmd
            return
        for name, sub in subs.items():
            walk(sub, (*path, name))

    walk(typer.main.get_command(app), ())
    return out


def test_the_fast_path_knows_every_registered_command_and_reads_each():
    assert set(_fast.commands()) == set(_click_commands(cli.app))
    for key, fn in _fast.commands().items():
        try:
            _fast.spec(fn)
        except _fast.Unsupported as exc:  # the command would always start through typer
            pytest.fail(f"{' '.join(key)}: {exc}")


@pytest.mark.parametrize("key", sorted(_click_commands(cli.app)), ids=" ".join)
def test_option_table_is_the_click_command_typer_builds(key):
    """No hand list: each derived parameter against the click parameter of the same name."""
    click_params = [p for p in _click_commands(cli.app)[key].params if p.name != "help"]
    sp = _fast.spec(_fast.commands()[key])
    assert [p.name for p in sp.params] == [p.name for p in click_params]
    for mine, theirs in zip(sp.params, click_params, strict=True):
        kind = theirs.param_type_name
        assert (mine.kind == "argument") == (kind == "argument"), mine.name
        assert mine.required == theirs.required, mine.name
        assert theirs.nargs == 1, mine.name
        if kind == "argument":
            continue
        assert list(mine.opts) == theirs.opts, mine.name
        assert list(mine.secondary) == theirs.secondary_opts, mine.name
        assert (mine.kind == "flag") == theirs.is_flag, mine.name
        assert (mine.kind == "multiple") == theirs.multiple, mine.name
        assert (mine.min, mine.max) == (theirs.min, theirs.max), mine.name
        if not mine.required:
            d = None if theirs.multiple and theirs.default in ((), None) else theirs.default
            assert (type(mine.default), mine.default) == (type(d), d), mine.name


# Sample plain command lines of every command: every option at least once, the short forms,
# "--opt=value", options before the argument, numbers in their canonical spellings.
SAMPLES: dict[str, list[list[str]]] = {
    "model summary": [[PAPER], [PAPER, "--json", "-q"], ["--quiet", PAPER]],
    "model campbell": [
        [PAPER],
        [PAPER, "--speeds", "0:100:10", "--grounded", "--out=o", "--orders", "1,2", "--plot"],
        ["--no-plot", PAPER, "--coupled", "-q"],
    ],
    "model response": [
        [PAPER, "--imbalance", "static", "--out", "o", "--speeds=1:2:1"],
        [PAPER, "--grounded", "--coupled", "--plot", "--quiet"],
    ],
    "model fit": [
        [PAPER, "--out", "f.toml", "--measured", "m.toml", "--free", "kt,kr", "--system", "x"],
        [PAPER, "--out", "f.toml", "--from-store", "s", "--configuration", "a", "--json"],
        [PAPER, "--out=f", "--configuration", "a", "--configuration=b", "-q"],
    ],
    "simulate": [
        ["camp"],
        ["camp", "--seed", "7", "--preset", "full", "--model", "m.toml", "--rig", "r.toml"],
        ["--seed=0", "camp", "-q", "--json"],
        ["camp", "--sweep", "run-up", "--sweep-rate-rpm-s", "250"],
        ["camp", "--sweep=none", "--sweep-rate-rpm-s=12.5"],
    ],
    "ingest": [
        ["m.toml", "--store", "s"],
        ["m.toml", "--store=s", "--replace", "-q", "--json", "-j", "2", "--compression", "lzf"],
        ["--store", "s", "m.toml", "--jobs", "1", "--allow-outside"],
    ],
    "init": [["d"], ["d", "--name", "wheel-7", "--force", "--json", "-q"], ["--quiet", "d"]],
    "ls": [["s"], ["s", "--json"], ["--json", "s"], ["s", "-q"], ["--quiet", "s", "--json"]],
    "reduce": [
        ["s"],
        ["s", "--out", "o", "--model", PAPER, "--orders", "0.5,1", "--inertia", "body"]
        + ["-j", "2", "--scheduler", "tcp://h:1", "--chunk-samples", "4096"]
        + ["--detect-snr-db", "12.5", "--detect-consecutive", "3", "--detect-method", "per-step"]
        + ["--model-configuration", "soft", "--model-configuration", "flexible"]
        + ["--band", "mid:50:150", "--compare-speed-rpm", "1e3", "--resolution-hz", ".25"]
        + ["--json", "--quiet"],
        ["s", "--detect-snr-db", "0", "--resolution-hz", "2.5E-1", "--jobs", "12", "-q"],
        ["s", "--compare-speed-rpm", "2400.0", "--chunk-samples", "0", "--band=a:1:2"],
    ],
    "report": [
        ["s", "--out", "r"],
        ["s", "--out", "r", "--model", "m", "--identified", "i", "--compare-speed-rpm", "1800"]
        + ["--formats", "png", "--reduced-dir", "d", "--thumbnails", "a, b"]
        + ["--thumbnails-dir", "t", "--thumbnail-width", "16", "--jobs", "1", "--quiet", "--json"]
        + ["--usable-band-hz", "300.5", "--detection-floors", "f.toml", "--interactive"]
        + ["--requirements", "req.toml", "--vector-pdf"],
        ["s", "--out", "r", "--raster-pdf"],
    ],
    "pipeline": [
        ["m.toml", "--store", "s", "--out", "r"],
        ["m.toml", "--store", "s", "--out", "r", "--model", "w", "--replace", "-j", "3"]
        + ["--compare-speed-rpm", "1800", "--no-identify", "--identified", "i"]
        + ["--orders", "1,2", "--inertia", "system", "--scheduler", "tcp://h:1"]
        + ["--chunk-samples", "4096", "--detect-snr-db", "12", "--detect-consecutive", "3"]
        + ["--detect-method", "per-step", "--model-configuration", "soft", "--band", "a:1:2"]
        + ["--band", "b:2:3", "--resolution-hz", "0.25", "--reduced-dir", "csv"]
        + ["--formats", "png,svg", "--thumbnails", "x", "--thumbnails-dir", "th"]
        + ["--thumbnail-width", "320", "--allow-outside", "--usable-band-hz", "400"]
        + ["--detection-floors", "f.toml", "--no-interactive", "--requirements", "r.toml"]
        + ["--json", "-q", "--vector-pdf"],
        ["m.toml", "--store", "s", "--out", "r", "--raster-pdf"],
    ],
}
SAMPLE_LINES = [cmd.split() + line for cmd, lines in SAMPLES.items() for line in lines]


def test_the_samples_cover_every_command_and_every_option():
    covered = {tuple(cmd.split()) for cmd in SAMPLES}
    assert covered == set(_fast.commands())
    for key in covered:
        sp = _fast.spec(_fast.commands()[key])
        used = {tok.partition("=")[0] for line in SAMPLES[" ".join(key)] for tok in line}
        for p in sp.params:
            if p.kind != "argument":
                assert used & {*p.opts, *p.secondary}, (key, p.name)


@pytest.fixture
def recorded(monkeypatch):
    """Every command function replaced by a recorder of its keyword arguments; a fresh app."""
    seen: list[dict[str, Any]] = []

    def recorder(fn):
        @functools.wraps(fn)  # the same signature and annotations for typer and _fast
        def record(**kwargs):
            seen.append(kwargs)

        return record

    for module in cli.command_modules():
        for name, fn in list(module.COMMANDS.items()):
            monkeypatch.setitem(module.COMMANDS, name, recorder(fn))
    return cli._build_app(), seen


def _typed(kwargs: dict[str, Any]) -> dict[str, Any]:
    """Values with their types (a Path is not its str, 1 is not 1.0)."""

    def t(v: Any) -> Any:
        if isinstance(v, list):
            return ("list", [t(x) for x in v])
        return (type(v).__name__, v)

    return {k: t(v) for k, v in kwargs.items()}


@pytest.mark.parametrize("argv", SAMPLE_LINES, ids=lambda a: " ".join(a)[:60])
def test_fast_path_and_typer_pass_the_same_keyword_arguments(recorded, argv):
    app, seen = recorded
    parsed = _fast.parse(argv)
    assert parsed is not None, "a plain line went to typer"
    fn, fast_kwargs = parsed
    assert _fast.run(argv) == 0 and seen.pop() == fast_kwargs
    res = runner.invoke(app, argv)
    assert res.exit_code == 0, res.output
    assert _typed(fast_kwargs) == _typed(seen.pop())


# ---- what the user sees: the same lines and exit codes, with the libraries stubbed ----------


def _runs(n: int) -> list[dict[str, Any]]:
    return [
        {
            "run_id": f"run-{i:02d}",
            "kind": "sweep" if i == 2 else "spin",
            "system": "seismic",
            "speed_rpm": 0.0 if i == 2 else 600.0 + 120 * i,
            "plane": "yz",
            "configuration": "flexible",
            "fs_hz": 2048.0,
            "duration_s": 2.0,
            "n_channels": 4,
            "warnings": ["clipped at 1 sample"] if i == 1 else [],
            "source_sha256": "ab" * 32,
            "speed_start_rpm": 5000.0 if i == 2 else 0.0,  # run-02: a coast-down
            "speed_end_rpm": 2000.0 if i == 2 else 0.0,
        }
        for i in range(n)
    ]


@pytest.fixture
def stubs(monkeypatch):
    """The libraries behind every command, stubbed: "bad" in a path raises, "fail" fails a run."""
    import mvtest.ingest
    import mvtest.model
    import mvtest.pipeline
    import mvtest.reduce
    import mvtest.report
    import mvtest.simulate

    def failed(path):
        return [("run-04", "run run-04: NaN in Fx"), ("run-05", "no samples")] * (
            "fail" in str(path)
        )

    def ingest_campaign(manifest, store, **kw):
        if "bad" in str(manifest):
            raise ManifestError(f"{manifest}: [campaign] table missing")
        f = failed(store)
        return SimpleNamespace(
            ingested=["run-01"],
            skipped=["run-02", "run-03"],
            failed=f,
            store=Path(store),
            to_dict=lambda: {"ingested": ["run-01"], "failed": f, "nan": float("nan")},
        )

    def list_runs(store, damaged=None):
        if "bad" in str(store):
            raise StoreError(f"{store}: not an mvtest store")
        return _runs(0 if "empty" in str(store) else 3)

    def reduce_store(store, **kw):
        if "locked" in str(store):
            raise StoreLockedError(f"{store}: locked by pid 12")
        f = failed(store)
        return SimpleNamespace(
            runs_reduced=2,
            runs_unchanged=1,
            failed=f,
            out=Path(store) / "reduced",
            tables_rebuilt="same" not in str(store),
            inertia_note="inertia: body (NOTES 15)" if kw["settings"].inertia == "auto" else "",
            to_json=lambda: {"runs_reduced": 2, "failed": f},
        )

    def build_report(store, out, **kw):
        fig = [SimpleNamespace(id="fig04", ok=True, status="ok")]
        fig += [SimpleNamespace(id="fig09", ok=False, status="skipped: no model")]
        return SimpleNamespace(
            figures=fig,
            tables=[SimpleNamespace(id="t1", ok=True, status="ok")],
            html=Path(out) / "report.html",
            pdf=Path(out) / "report_figures.pdf",
            document_pdf=Path(out) / "report.pdf",
            pdf_pages=9,
            summary={"verdict": "PASS", "runs": {"failed": [], "missing": [], "warned": []}},
            to_dict=lambda: {"html": str(Path(out) / "report.html")},
        )

    def run_pipeline(manifest, store, out, **kw):
        f = [("reduce", r, m) for r, m in failed(store)]
        return SimpleNamespace(
            ingest=SimpleNamespace(ingested=["a"], skipped=[], failed=[]),
            reduce=SimpleNamespace(runs_reduced=1, runs_unchanged=0, failed=[], inertia_note=""),
            identify={"status": "identified", "out": "w.toml"} if kw["identify"] else None,
            report=SimpleNamespace(html=Path(out) / "report.html"),
            failed=f,
            ok=not f,
            to_json=lambda: {"ok": not f},
        )

    def simulate_campaign(out_dir, **kw):
        return SimpleNamespace(
            out_dir=Path(out_dir),
            manifest=Path(out_dir) / "campaign.toml",
            truth=Path(out_dir) / "truth.json",
            n_runs=3,
            bytes_written=1234567,
            kinds={"spin": 3},
        )

    monkeypatch.setattr(mvtest.ingest, "ingest_campaign", ingest_campaign)
    monkeypatch.setattr(mvtest.ingest, "list_runs", list_runs)
    monkeypatch.setattr(mvtest.reduce, "reduce_store", reduce_store)
    monkeypatch.setattr(mvtest.report, "build_report", build_report)
    monkeypatch.setattr(mvtest.pipeline, "run_pipeline", run_pipeline)
    monkeypatch.setattr(mvtest.simulate, "simulate_campaign", simulate_campaign)
    assert mvtest.model  # model summary runs for real (no stub)


OUTPUT_LINES = [
    ["model", "summary", PAPER],
    ["model", "summary", PAPER, "--json"],
    ["model", "summary", "missing.toml"],  # a ConfigError: one line, exit 2
    ["model", "fit", PAPER, "--out", "f.toml"],  # neither --measured nor --from-store
    ["simulate", "camp"],
    ["simulate", "camp", "--json"],
    ["ingest", "m.toml", "--store", "s"],
    ["ingest", "m.toml", "--store", "s-fail"],  # failed runs on stderr, exit 1
    ["ingest", "m.toml", "--store", "s-fail", "--json"],
    ["ingest", "bad.toml", "--store", "s"],  # ManifestError, exit 2
    ["ls", "s"],
    ["ls", "s", "--json"],
    ["ls", "s", "-q"],
    ["ls", "s-empty"],
    ["ls", "s-bad"],
    ["reduce", "s"],
    ["reduce", "s-same", "--inertia", "system"],
    ["reduce", "s-fail", "--json"],
    ["reduce", "s-locked"],  # StoreLockedError, exit 3
    ["reduce", "s", "--orders", "x"],  # a bad option value from the library, exit 2
    ["report", "s", "--out", "r"],
    ["report", "s", "--out", "r", "--json"],
    ["pipeline", "m.toml", "--store", "s", "--out", "r"],
    ["pipeline", "m.toml", "--store", "s-fail", "--out", "r", "--no-identify"],
]


@pytest.mark.parametrize("argv", OUTPUT_LINES, ids=lambda a: " ".join(a)[-50:])
def test_fast_path_and_typer_print_the_same_and_exit_alike(stubs, argv, capsys, tmp_path):
    argv = [str(tmp_path / a) if a in ("missing.toml", "f.toml") else a for a in argv]
    code = _fast.run(argv)
    assert code is not None, "a plain line went to typer"
    fast = capsys.readouterr()
    res = runner.invoke(cli.app, argv)
    assert (code, fast.out, fast.err) == (res.exit_code, res.stdout, res.stderr)
    if code:  # not vacuous: the failure is told (on stderr, or in the JSON on stdout)
        assert fast.err.startswith("mvtest: error: ") or "run-04" in fast.err + fast.out


# ---- the import path: no typer, no click, no pydantic on a plain line -----------------------

_PROBE = r"""
import json, sys
from mvtest.cli import main
sys.argv = ["mvtest", *json.loads(sys.argv[1])]
try:
    main()
except SystemExit as exc:
    code = exc.code
else:
    code = 0
print(json.dumps({"code": code, "modules": sorted(sys.modules)}))
"""


def _probe(args: list[str]) -> tuple[int, set[str], str]:
    res = subprocess.run(
        [sys.executable, "-c", _PROBE, json.dumps(args)],
        capture_output=True,
        text=True,
        env=os.environ.copy(),
        check=True,
    )
    *lines, last = res.stdout.strip().splitlines()
    out = json.loads(last)
    return out["code"], set(out["modules"]), "\n".join(lines)


def _frameworks(modules: set[str]) -> list[str]:
    return sorted(m for m in modules if m.split(".")[0] in ("typer", "click", "pydantic"))


def test_plain_ls_and_reduce_start_without_typer_click_or_pydantic(tmp_path):
    manifest = make_campaign(tmp_path / "camp", n_runs=2, n_samples=2048)
    store = tmp_path / "store"
    assert not ingest_campaign(manifest, store).failed
    code, mods, out = _probe(["ls", str(store), "--json"])
    assert code == 0 and _frameworks(mods) == []
    assert [r["run_id"] for r in json.loads(out)] == ["run-00", "run-01"]
    code, mods, _ = _probe(["reduce", str(store), "-q"])
    assert code == 0 and _frameworks(mods) == []
    code, mods, out = _probe(["reduce", str(store)])  # unchanged: the cached path
    assert code == 0 and _frameworks(mods) == []
    assert "0 runs reduced, 2 unchanged, 0 failed" in out
    code, mods, _ = _probe(["ls", str(tmp_path / "nowhere")])  # an MvtestError: exit 2
    assert code == 2 and "pydantic" not in mods
    # the probe sees typer where it is used: help
    code, mods, _ = _probe(["reduce", "--help"])
    assert code == 0 and "typer" in mods


# ---- what goes to typer ---------------------------------------------------------------------

FALLBACK = [
    [],
    ["--help"],
    ["-h"],
    ["--version", "ls"],
    ["nope"],
    ["model"],
    ["model", "nope", PAPER],
    ["ls"],  # a missing argument
    ["ls", "a", "b"],  # one too many
    ["ls", "s", "--help"],
    ["ls", "s", "-h"],
    ["ls", "s", "--json", "--json"],  # repeated
    ["ls", "s", "--"],
    ["ls", "--", "s"],
    ["ls", "-"],
    ["ls", ""],
    ["ls", "s", "--jso"],  # no prefix matching
    ["ls", "s", "--json=1"],  # a flag takes no value
    ["ingest", "m.toml"],  # a missing required option
    ["ingest", "m.toml", "--store"],  # a missing value
    ["ingest", "m.toml", "--store", "--replace"],  # a value that looks like an option
    ["ingest", "m.toml", "--store="],
    ["ingest", "m.toml", "--store", "s", "-j", "0"],  # below min=1
    ["ingest", "m.toml", "--store", "s", "-j", "x"],
    ["ingest", "m.toml", "--store", "s", "-j", "2.0"],
    ["ingest", "m.toml", "--store", "s", "-j", "007"],
    ["ingest", "m.toml", "--store", "s", "-j", " 2"],
    ["ingest", "m.toml", "--store", "s", "-j2"],
    ["ingest", "m.toml", "--store", "s", "-j=2"],
    ["ingest", "m.toml", "--store", "s", "-qj", "2"],
    ["reduce", "s", "--detect-snr-db", "-3"],
    ["reduce", "s", "--detect-snr-db", "inf"],
    ["reduce", "s", "--detect-snr-db", "nan"],
    ["reduce", "s", "--detect-snr-db", "1_0"],
    ["reduce", "s", "--detect-snr-db", "1."],
    ["reduce", "s", "--chunk-samples", "1e3"],
    ["report", "s", "--out", "r", "--thumbnail-width", "15"],  # below min=16
    ["model", "campbell", PAPER, "--plot", "--no-plot"],
    ["model", "campbell", PAPER, "--plot=yes"],
    ["model", "campbell", PAPER, "--out", "-x"],
]


@pytest.mark.parametrize("argv", FALLBACK, ids=lambda a: " ".join(a)[-50:] or "nothing")
def test_anything_unusual_goes_to_typer(argv):
    assert _fast.parse(argv) is None
    assert _fast.run(argv) is None


def test_a_shell_completion_request_goes_to_typer(monkeypatch):
    assert _fast.parse(["ls", "s"]) is not None
    monkeypatch.setenv("_MVTEST_COMPLETE", "bash_complete")
    assert _fast.parse(["ls", "s"]) is None


def test_usage_errors_are_typers_in_the_mvtest_style():
    """Through the console entry point: typer's message, exit code 2, ``mvtest: error:``."""
    res = subprocess.run(
        [sys.executable, "-m", "mvtest", "ingest", "m.toml", "-j", "0", "--store", "s"],
        capture_output=True,
        text=True,
        env=os.environ.copy(),
    )
    typer_res = runner.invoke(cli.app, ["ingest", "m.toml", "-j", "0", "--store", "s"])
    assert res.returncode == typer_res.exit_code == 2
    assert "Invalid value for '--jobs' / '-j'" in res.stderr
    # the usage line names the program as started ("python -m mvtest" here): compare the rest
    assert res.stderr.splitlines()[-2:] == typer_res.stderr.splitlines()[-2:]
    assert res.stderr.splitlines()[-1].startswith("mvtest: error: Invalid value for '--jobs'")


# ---- declarations the parser does not know: the command is typer's ---------------------------


class Colour(enum.Enum):
    red = "red"


def _cb(value: str) -> str:
    return value


def with_callback(x: Annotated[str, typer.Option("--x", callback=_cb)] = "a") -> None: ...
def with_envvar(x: Annotated[str, typer.Option("--x", envvar="X")] = "a") -> None: ...
def with_enum(x: Annotated[Colour, typer.Option("--x")] = Colour.red) -> None: ...
def with_exists(x: Annotated[Path, typer.Argument(exists=True)]) -> None: ...
def with_int_list(x: Annotated[list[int] | None, typer.Option("--x")] = None) -> None: ...
def with_arg_default(x: Annotated[str, typer.Argument()] = "a") -> None: ...
def with_plain(x: str = "a") -> None: ...
def with_parser(x: Annotated[str, typer.Option("--x", parser=str.upper)] = "a") -> None: ...
def with_float_default(x: Annotated[float, typer.Option("--x")] = 1) -> None: ...
def with_args(*x: str) -> None: ...


@pytest.mark.parametrize(
    ("fn", "why"),
    [
        (with_callback, r"callback"),
        (with_envvar, r"envvar"),
        (with_enum, r"type <enum 'Colour'>"),
        (with_exists, r"exists"),
        (with_int_list, r"a list other than list\[str\]"),
        (with_arg_default, r"an argument other than one required value"),
        (with_plain, r"no typer.Option/Argument annotation"),
        (with_parser, r"parser"),
        (with_float_default, r"default 1 is not a float"),
        (with_args, r"parameter x"),
    ],
)
def test_a_declaration_the_parser_does_not_know_makes_the_command_typers(fn, why):
    with pytest.raises(_fast.Unsupported, match=why):
        _fast.spec(fn)


def test_an_unsupported_command_runs_under_typer(monkeypatch):
    from mvtest.cli import ingest_cmd

    monkeypatch.setitem(ingest_cmd.COMMANDS, "ls", with_enum)
    assert _fast.parse(["ls", "--x", "red"]) is None


# ---- exceptions out of a command: the same exit codes and messages as under typer ----------


def _raising(exc: BaseException):
    def ls(store: Annotated[Path, typer.Argument(help="Store directory.")]) -> None:
        print(f"before {store}")
        raise exc

    return ls


@pytest.mark.parametrize(
    "exc",
    [
        typer.Exit(code=4),
        typer.Exit(),
        typer.BadParameter("wrong shape"),
        typer.Abort(),
        KeyboardInterrupt(),
        EOFError(),
    ],
    ids=lambda e: type(e).__name__,
)
def test_exceptions_map_to_typers_exit_codes_and_messages(monkeypatch, capsys, exc):
    from mvtest.cli import ingest_cmd

    monkeypatch.setitem(ingest_cmd.COMMANDS, "ls", _raising(exc))
    code = _fast.run(["ls", "s"])
    fast = capsys.readouterr()
    res = runner.invoke(cli._build_app(), ["ls", "s"])
    assert (code, fast.out, fast.err) == (res.exit_code, res.stdout, res.stderr)


def test_a_bug_keeps_its_traceback(monkeypatch):
    from mvtest.cli import ingest_cmd

    monkeypatch.setitem(ingest_cmd.COMMANDS, "ls", _raising(ZeroDivisionError("bug")))
    with pytest.raises(ZeroDivisionError, match="bug"):
        _fast.run(["ls", "s"])
