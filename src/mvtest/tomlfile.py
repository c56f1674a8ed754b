"""Reading a TOML config file with the one-line errors every config reader gives."""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

from mvtest.errors import ConfigError, MvtestError


def read_toml(
    path: str | Path, what: str, error: type[MvtestError] = ConfigError
) -> dict[str, Any]:
    """Parse a TOML file, or raise ``error`` naming the file and what it should have been.

    Parameters
    ----------
    path : str or Path
        The file.
    what : str
        What the file is, for the message ("wheel config", "rig description" ...).
    error : type of MvtestError
        The exception raised (default :class:`~mvtest.errors.ConfigError`).

    Raises
    ------
    MvtestError
        ``"<path>: <what> not found"``, ``"<path>: <what> is not UTF-8 text"`` or
        ``"<path>: not valid TOML (<parser's reason>)"``.
    """
    path = Path(path)
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise error(f"{path}: {what} not found") from None
    except UnicodeDecodeError:
        raise error(f"{path}: {what} is not UTF-8 text") from None
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{path}: not valid TOML ({exc})") from None
