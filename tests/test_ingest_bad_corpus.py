"""The bad-input corpus (tests/data/bad, cases.toml) through `mvtest ingest`.

Each case must give its one-line message and exit code (2: the manifest is bad, 1: its run
fails), and leave a pre-existing store with one good run of the same campaign exactly as it
was: every file byte-identical, no temp files.
"""

from __future__ import annotations

import hashlib
import tomllib
from pathlib import Path

import pytest
from typer.testing import CliRunner

from _campaign_factory import make_campaign
from mvtest.cli import app
from mvtest.ingest import ingest_campaign

BAD = Path(__file__).parent / "data" / "bad"
CASES = tomllib.loads((BAD / "cases.toml").read_text())
#: Errors found while loading the manifest stop the command; the others fail one run.
EXIT_CODES = {"ManifestError": 2, "ReaderError": 1, "ValidationError": 1}


def store_snapshot(store: Path) -> dict[str, str]:
    """Relative path → sha256 of every file in the store, except the lock file's pid."""
    return {
        p.relative_to(store).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(store.rglob("*"))
        if p.is_file() and p.name != ".lock"
    }


@pytest.fixture(scope="module")
def good_store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("good")
    manifest = make_campaign(root / "camp", 1, n_samples=1024, name="bad-corpus")
    summary = ingest_campaign(manifest, root / "store")
    assert summary.ingested == ["run-00"]
    return root / "store"


def test_the_corpus_has_cases_of_every_kind():
    assert {c["error"] for c in CASES.values()} == set(EXIT_CODES)
    assert all((BAD / name / "manifest.toml").is_file() for name in CASES)


@pytest.mark.parametrize("case", sorted(CASES))
def test_bad_case_gives_its_message_and_exit_code_and_leaves_the_store_alone(
    case: str, good_store: Path, tmp_path: Path
):
    store = tmp_path / "store"
    store.mkdir()
    for p in good_store.rglob("*"):  # a private byte copy of the good store
        if p.is_file():
            (store / p.relative_to(good_store)).parent.mkdir(parents=True, exist_ok=True)
            (store / p.relative_to(good_store)).write_bytes(p.read_bytes())
    before = store_snapshot(store)
    expected = CASES[case]
    res = CliRunner().invoke(
        app, ["ingest", str(BAD / case / "manifest.toml"), "--store", str(store)]
    )
    assert res.exit_code == EXIT_CODES[expected["error"]], res.output
    assert expected["substring"] in res.stderr
    if expected["error"] == "ManifestError":
        assert res.stderr.startswith("mvtest: error: ") and res.stderr.count("\n") == 1
    else:
        assert "0 runs ingested, 0 skipped (unchanged), 1 failed" in res.stdout
        (line,) = res.stderr.splitlines()  # one line per failed run
        assert line.startswith("run bad-1")
    assert store_snapshot(store) == before
    assert not [p for p in store.rglob("*") if ".tmp-" in p.name]


@pytest.mark.parametrize("case", sorted(CASES))
def test_the_library_prints_nothing_for_a_bad_case(case: str, tmp_path: Path, capfd):
    try:
        summary = ingest_campaign(BAD / case / "manifest.toml", tmp_path / "store")
    except Exception as exc:  # ManifestError: the whole command fails, as tested above
        assert type(exc).__name__ == CASES[case]["error"] == "ManifestError"
    else:
        assert [rid for rid, _ in summary.failed] == ["bad-1"]
    out, err = capfd.readouterr()
    assert out == "" and err == ""
