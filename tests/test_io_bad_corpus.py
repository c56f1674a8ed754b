"""The committed bad-input corpus: each case fails with its error class and message."""

from __future__ import annotations

import importlib.util
import re
import tomllib
from pathlib import Path

import pytest

from mvtest import errors
from mvtest.io.build import build_run
from mvtest.io.manifest import load_manifest

REPO = Path(__file__).resolve().parents[1]
BAD = REPO / "tests" / "data" / "bad"
CASES = tomllib.loads((BAD / "cases.toml").read_text())


@pytest.mark.parametrize("name", sorted(CASES))
def test_case(name):
    case = CASES[name]
    cls = getattr(errors, case["error"])
    path = BAD / name / "manifest.toml"
    with pytest.raises(cls, match=re.escape(case["substring"])) as info:
        campaign = load_manifest(path)
        assert cls is not errors.ManifestError, "the manifest should have failed to load"
        assert len(campaign.runs) == 1  # one run per case: its error is the case's error
        build_run(campaign, campaign.runs[0], provenance={})
    msg = str(info.value)
    assert "\n" not in msg  # one line
    # The message names the manifest, and a run error also names the run.
    assert "manifest.toml" in msg
    if cls is not errors.ManifestError:
        assert "run bad-1 in manifest.toml" in msg


def test_every_case_is_listed_and_documented():
    dirs = {p.name for p in BAD.iterdir() if p.is_dir()}
    assert dirs == set(CASES)
    readme = (BAD / "README.md").read_text()
    for name, case in CASES.items():
        assert f"| `{name}` | {case['error']} | `{case['substring']}` |" in readme


def test_committed_corpus_is_what_the_script_writes(tmp_path):
    spec = importlib.util.spec_from_file_location(
        "make_bad_corpus", REPO / "scripts" / "make_bad_corpus.py"
    )
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    mod.write(tmp_path)
    written = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*") if p.is_file())
    committed = sorted(p.relative_to(BAD) for p in BAD.rglob("*") if p.is_file())
    assert written == committed
    for rel in written:
        assert (tmp_path / rel).read_bytes() == (BAD / rel).read_bytes(), rel
