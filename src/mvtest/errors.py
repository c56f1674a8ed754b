"""The one domain exception family.

Every error that a lab engineer can cause (a bad config, a bad file, a locked store) is an
:class:`MvtestError`. The CLI turns it into a single line on stderr and a non-zero exit code;
anything else that escapes is a bug and keeps its traceback.
"""

from __future__ import annotations


class MvtestError(Exception):
    """Base class: a user-facing error whose message is one self-explaining line."""

    exit_code: int = 2


class ConfigError(MvtestError):
    """A model config (TOML) is missing keys, has unknown keys or unphysical values."""


class ManifestError(MvtestError):
    """A campaign manifest (or its run table) is malformed."""


class ReaderError(MvtestError):
    """A raw acquisition file cannot be read (unknown format, empty, truncated ...)."""


class ValidationError(MvtestError):
    """A run's data fails a validation check (NaN, clipping, wrong rate ...)."""


class StoreError(MvtestError):
    """The HDF5 store is missing, of a wrong version, or inconsistent with the request."""


class StoreLockedError(StoreError):
    """Another mvtest process holds the store's lock."""

    exit_code = 3


class ReduceError(MvtestError):
    """A reduction cannot be carried out on the given runs."""


class ReportError(MvtestError):
    """A report cannot be produced."""
