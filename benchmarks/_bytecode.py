"""Compiled bytecode for the measured processes, as an installed mvtest has it.

With ``PYTHONDONTWRITEBYTECODE`` set (as in some CI and sandbox shells) nothing under ``src/`` is
ever compiled to ``.pyc``: each measured mvtest process would compile every module it imports
(~0.1 s of CPU) while numpy, scipy, h5py and the format libraries, installed with their bytecode,
do not - an overhead of the benchmark's setup, not of mvtest. Every benchmark that times whole
mvtest processes calls :func:`use_bytecode_cache` first.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path


def bytecode_env(cache: Path, base: dict[str, str] | None = None) -> dict[str, str]:
    """``base`` (default ``os.environ``) with bytecode written to ``cache``, never into ``src/``."""
    env = {k: v for k, v in (os.environ if base is None else base).items()}
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    env["PYTHONPYCACHEPREFIX"] = str(cache)
    return env


def use_bytecode_cache(cache: Path, *sources: Path) -> None:
    """Set this process' environment (inherited by every measured child) and compile ``sources``.

    The compile is untimed, so the first timed repeat reads bytecode like the others.
    """
    os.environ.clear()
    os.environ.update(bytecode_env(cache))
    for src in sources:
        subprocess.run(
            [sys.executable, "-m", "compileall", "-q", str(src)],
            check=True,
            stdout=subprocess.DEVNULL,
        )
