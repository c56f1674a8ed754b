"""mvtest.report — figures, tables and the HTML/PDF test report from reduced results.

Importing this package is light: matplotlib is loaded only when a report is built (the names
below are resolved on first use).

Examples
--------
>>> from mvtest.report import build_report            # doctest: +SKIP
>>> summary = build_report("store", "out", model_config="configs/paper-wheel.toml")
>>> summary.html                                       # out/report.html
"""

from __future__ import annotations

from typing import Any

__all__ = [
    "ReportSummary",
    "build_report",
    "check_output",
    "parse_formats",
    "write_thumbnails",
]


def __getattr__(name: str) -> Any:
    if name in __all__:
        from mvtest.report import build

        return getattr(build, name)
    raise AttributeError(f"module 'mvtest.report' has no attribute {name!r}")
