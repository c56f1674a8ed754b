"""The package imports cleanly and keeps its layering."""

import ast
import pathlib

import mvtest

SRC = pathlib.Path(mvtest.__file__).parent


def _imports(path: pathlib.Path) -> set[str]:
    tree = ast.parse(path.read_text())
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
    return names


def test_version_is_set():
    assert mvtest.__version__ != ""


def test_dsp_and_model_import_nothing_of_mvtest_but_errors_units_and_toml():
    allowed = {"mvtest.errors", "mvtest.units", "mvtest.tomlfile"}
    for layer in ("dsp", "model"):
        for path in (SRC / layer).rglob("*.py"):
            bad = {
                m
                for m in _imports(path)
                if m.startswith("mvtest")
                and not m.startswith(f"mvtest.{layer}")
                and m not in allowed
            }
            assert not bad, f"{path.relative_to(SRC)} imports {bad}"


def test_only_the_store_imports_h5py_and_only_report_imports_matplotlib():
    for path in SRC.rglob("*.py"):
        rel = path.relative_to(SRC).as_posix()
        mods = _imports(path)
        if any(m == "h5py" or m.startswith("h5py.") for m in mods):
            assert rel.startswith("io/store"), f"{rel} imports h5py"
        if any(m == "matplotlib" or m.startswith("matplotlib.") for m in mods):
            assert rel.startswith("report/"), f"{rel} imports matplotlib"


def test_io_and_model_do_not_know_each_other():
    for a, b in (("io", "mvtest.model"), ("model", "mvtest.io")):
        for path in (SRC / a).rglob("*.py"):
            assert not any(m.startswith(b) for m in _imports(path)), f"{path} imports {b}"
