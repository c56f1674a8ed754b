"""A report folder replaced as a whole: built in a staging folder, then swapped into place.

A report is many files (the HTML, two PDFs, summary.json, a PNG and a CSV per figure, a CSV
per table). Written one by one into ``OUT`` they could be seen, or left by a kill or a full
disk, half old and half new. So :func:`staged_output` builds the whole report in a staging
folder beside ``OUT`` (same parent, so the same file system and an atomic rename),
``.<name>.staging-<pid>-<token>``, and only when every file is written swaps it into place:

* where the OS can exchange two paths atomically (Linux ``renameat2(RENAME_EXCHANGE)``), the
  staging folder and ``OUT`` are exchanged in one step, so ``OUT`` is at every moment either
  the previous report or the new one, both complete; the previous one (now under the staging
  name) is then deleted;
* elsewhere ``OUT`` is renamed aside (``.<name>.old-<pid>-<token>``), the staging folder
  renamed to ``OUT``, the old one deleted; should the process die between the two renames,
  the next report puts the previous one back before anything else.

A failed report (a kill, a full disk, any error) leaves ``OUT`` as it was; the failing
process deletes its staging folder, and what a killed one left (its pid gone) is deleted by
the next report to the same ``OUT`` (:func:`clean_stale_staging`).

A report replaces its whole folder, so ``OUT`` must be new, empty, or a previous report
(only the names a report writes): :func:`check_replaceable` refuses a folder holding anything
else, rather than deleting a user's files.

This module imports nothing but the standard library and mvtest.errors.
"""

from __future__ import annotations

import contextlib
import errno
import os
import re
import secrets
import shutil
from collections.abc import Iterable, Iterator
from pathlib import Path

from mvtest.errors import ReportError
from mvtest.io.tempfiles import fsync_dir

#: The top-level names a report writes into ``OUT`` (``thumbnails`` only with --thumbnails).
REPORT_NAMES: frozenset[str] = frozenset(
    {
        "report.html",
        "report.pdf",
        "report_figures.pdf",
        "summary.json",
        "figures",
        "tables",
        "thumbnails",
    }
)

_RENAME_EXCHANGE = 2  # linux/fs.h


def _pattern(name: str) -> re.Pattern[str]:
    return re.compile(rf"^\.{re.escape(name)}\.(staging|old)-(\d+)-[0-9a-f]+$")


def staging_name(out: Path, kind: str = "staging") -> Path:
    """``OUT``'s sibling ``.<name>.<kind>-<pid>-<token>`` (kind ``staging`` or ``old``)."""
    return out.with_name(f".{out.name}.{kind}-{os.getpid()}-{secrets.token_hex(4)}")


def final_folder(out: Path | str) -> Path:
    """The folder the report really replaces: ``out`` made absolute, symlinks resolved.

    Resolving keeps a symlinked ``OUT`` a symlink (the folder it points to is swapped).

    Raises
    ------
    ReportError
        ``out`` is a file system root (a report cannot replace it).
    """
    real = Path(out).absolute().resolve()
    if real.parent == real or not real.name:
        raise ReportError(f"report output {out} is a file system root; give a folder for it")
    return real


def check_replaceable(out: Path, allowed: Iterable[str] = ()) -> None:
    """Refuse an existing ``out`` holding anything a report does not write.

    Parameters
    ----------
    out : Path
        The report folder (resolved, :func:`final_folder`).
    allowed : iterable of str
        More top-level names the report writes this time (a ``--thumbnails-dir`` inside
        ``OUT``). A folder holding only figure thumbnails (``fig*.png``) is a previous
        report's ``--thumbnails-dir`` and is allowed too, as are mvtest temp files
        (``.<name>.tmp-<pid>-<token>``, left by a killed writer of an earlier version).

    Raises
    ------
    ReportError
        ``out`` holds other files (named, at most three): they would be deleted with the
        previous report.
    """
    if not out.is_dir():
        return
    ok = REPORT_NAMES | set(allowed)
    try:
        names = sorted(os.listdir(out))
    except OSError:
        return  # unreadable: the write will say why
    from mvtest.io.tempfiles import is_temp

    foreign = [
        n for n in names if n not in ok and not is_temp(n) and not _thumbnail_folder(out / n)
    ]
    if foreign:
        shown = ", ".join(repr(n) for n in foreign[:3]) + (" ..." if len(foreign) > 3 else "")
        raise ReportError(
            f"report output {out} holds files a report does not write ({shown}); a report "
            "replaces its whole folder, so give a new or empty folder or a previous report's"
        )


def _thumbnail_folder(d: Path) -> bool:
    """Whether ``d`` is a folder of figure thumbnails only (a ``--thumbnails-dir`` in OUT)."""
    if d.is_symlink() or not d.is_dir():
        return False
    try:
        names = os.listdir(d)
    except OSError:
        return False
    return bool(names) and all(
        re.fullmatch(r"fig[\w.-]*\.png", n) and (d / n).is_file() for n in names
    )


def _pid_alive(pid: int) -> bool:
    from mvtest.io.tempfiles import pid_alive

    return pid_alive(pid)


def clean_stale_staging(out: Path) -> list[Path]:
    """Put back or delete what killed reports to ``out`` left beside it; the paths handled.

    A previous report renamed aside (``.<name>.old-...``) by a process that died before the
    new one took its place is renamed back to ``out``; every other leftover of a dead process
    is deleted. Live processes' folders are never touched.
    """
    pat = _pattern(out.name)
    done: list[Path] = []
    try:
        entries = sorted(os.scandir(out.parent), key=lambda e: e.name)
    except OSError:
        return done
    stale = []
    for de in entries:
        m = pat.match(de.name)
        if m and not _pid_alive(int(m.group(2))) and de.is_dir(follow_symlinks=False):
            stale.append((m.group(1), Path(de.path)))
    for kind, path in stale:
        if kind == "old" and not os.path.lexists(out):
            with contextlib.suppress(OSError):
                os.rename(path, out)
                done.append(path)
                continue
        shutil.rmtree(path, ignore_errors=True)
        done.append(path)
    return done


def _exchange(a: Path, b: Path) -> bool:
    """Atomically exchange paths ``a`` and ``b`` (both exist); False if the OS cannot."""
    try:
        import ctypes
        import ctypes.util

        libc = ctypes.CDLL(ctypes.util.find_library("c") or None, use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError):
        return False
    at_fdcwd = -100
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    rc = fn(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), _RENAME_EXCHANGE)
    if rc == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.EINVAL, errno.ENOSYS, errno.ENOTSUP, errno.EOPNOTSUPP):
        return False  # a file system without the exchange: the two-rename scheme
    raise OSError(err, os.strerror(err), str(b))


def _fsync_dir(d: Path) -> None:
    with contextlib.suppress(OSError):
        fsync_dir(d)


def swap_into_place(stage: Path, out: Path) -> None:
    """Make the complete folder ``stage`` be ``out``; the previous ``out`` is deleted."""
    if not os.path.lexists(out):
        os.rename(stage, out)
    elif _exchange(stage, out):
        shutil.rmtree(stage, ignore_errors=True)  # now the previous report
    else:
        old = staging_name(out, "old")
        os.rename(out, old)
        try:
            os.rename(stage, out)
        except BaseException:
            os.rename(old, out)  # the previous report back in place
            raise
        shutil.rmtree(old, ignore_errors=True)
    _fsync_dir(out.parent)


@contextlib.contextmanager
def staged_output(out: Path) -> Iterator[Path]:
    """Yield a fresh staging folder beside ``out``; on success swap it into place.

    On any exception (or a kill) ``out`` is left as it was; the staging folder is deleted on
    an exception (a kill leaves it to :func:`clean_stale_staging`).
    """
    from mvtest.errors import ENVIRONMENT_ERRNOS

    stage = staging_name(out)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        stage.mkdir()
    except OSError as exc:
        if exc.errno in ENVIRONMENT_ERRNOS:
            raise
        raise ReportError(f"cannot create report directory {out}: {exc.strerror}") from None
    try:
        yield stage
        swap_into_place(stage, out)
    except BaseException:
        shutil.rmtree(stage, ignore_errors=True)
        raise
