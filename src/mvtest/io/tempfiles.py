"""Temporary files that no other process ever mistakes for stale, and their cleaning.

Every file mvtest writes goes to a temporary name next to its final one and is renamed into
place (:func:`os.replace`, atomic). The temporary name carries its writer's pid and a random
token: ``.<name>.tmp-<pid>-<token>``. A temporary file is *stale* only when the process whose
pid it names is gone, or a zombie, or dying (:func:`pid_alive`): then nobody will ever rename
it, and any command may delete it. A live writer's file is never touched, whoever cleans and
whichever lock they hold (an ingest cleaning ``runs/`` while a reduce writes ``reduced/``
cannot break the reduce). The token keeps two
writers of one process (threads, successive attempts) apart.

A pid reused by an unrelated process only keeps a stale file a little longer (it is removed
after that process ends). The pid test is local to the machine: a store shared by two hosts at
once is not supported (the ``flock`` locks are not reliable across NFS either).

Also the 0.1 spelling ``.<name>.tmp-<pid>`` is recognised (and cleaned the same way).

This module imports nothing but the standard library (the report uses it without h5py).
"""

from __future__ import annotations

import contextlib
import os
import re
import secrets
from pathlib import Path

__all__ = ["clean_stale", "is_temp", "pid_alive", "temp_name", "temp_owner"]

_TMP_RE = re.compile(r"^\..+\.tmp-(\d+)(?:-[0-9a-f]{1,32})?$")


def temp_name(final: str | os.PathLike[str]) -> Path:
    """The temporary path to write ``final`` through: ``.<name>.tmp-<pid>-<token>`` beside it."""
    p = Path(final)
    return p.with_name(f".{p.name}.tmp-{os.getpid()}-{secrets.token_hex(4)}")


def temp_owner(name: str) -> int | None:
    """The pid of the writer of temp file ``name`` (a file name), or None if it is no temp file."""
    m = _TMP_RE.match(name)
    return int(m.group(1)) if m else None


def is_temp(name: str) -> bool:
    """Whether ``name`` (a file name) is an mvtest temporary file (readers ignore those)."""
    return _TMP_RE.match(name) is not None


def pid_alive(pid: int) -> bool:
    """Whether a process ``pid`` exists on this machine and can still run (write, rename).

    A zombie, a process that is exiting, and one with a SIGKILL pending can never run its own
    code again, so they count as gone (Linux ``/proc``; elsewhere any existing pid is alive).
    They matter: the pool workers of a ``kill -9``'ed reduce are adopted by init, which may
    reap them only seconds later, and the re-run cleaning meanwhile must not keep their temp
    files forever.
    """
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process: alive (and /proc tells the same)
        pass
    except OSError:
        return True  # cannot tell: keep the file
    return not _dead_or_dying(pid)


#: ``PF_EXITING`` in the flags of ``/proc/PID/stat``: the task is in ``do_exit``.
_PF_EXITING = 0x4
_SIGKILL_BIT = 1 << (9 - 1)


def _proc_is_ours() -> bool:
    """Whether ``/proc`` numbers processes as this process sees them (its pid namespace)."""
    try:
        return os.readlink("/proc/self") == str(os.getpid())
    except OSError:
        return False


def _dead_or_dying(pid: int) -> bool:
    """Whether ``/proc`` shows ``pid`` with SIGKILL pending, or every thread a zombie or exiting."""
    try:
        with open(f"/proc/{pid}/status", encoding="ascii", errors="replace") as fh:
            status = dict(line.split(":", 1) for line in fh if ":" in line)
        pending = int(status["SigPnd"].strip(), 16) | int(status["ShdPnd"].strip(), 16)
        tasks = os.listdir(f"/proc/{pid}/task")
    except FileNotFoundError:
        return _proc_is_ours()  # /proc numbers our pids and lacks this one: it ended just now
    except (OSError, ValueError, KeyError):
        return False  # no /proc (not Linux) or unreadable: as os.kill said
    if not _proc_is_ours():
        return False  # a /proc of another pid namespace describes another process
    if pending & _SIGKILL_BIT:
        return True
    for task in tasks:  # one thread that may still run keeps the process alive
        try:
            with open(f"/proc/{pid}/task/{task}/stat", "rb") as fh:
                fields = fh.read().rsplit(b")", 1)[1].split()
            state, flags = fields[0], int(fields[6])
        except FileNotFoundError:
            continue  # that thread has just ended
        except (OSError, ValueError, IndexError):
            return False
        if state not in (b"Z", b"X") and not flags & _PF_EXITING:
            return False
    return True


def clean_stale(directory: str | os.PathLike[str], *, recursive: bool = False) -> list[Path]:
    """Delete the stale temporary files in ``directory`` (writer gone); the paths deleted.

    Files of live writers (this process included) are kept. Missing directories and files
    that vanish meanwhile are no error; nor is a file that cannot be deleted (read-only
    media): it stays, ignored by readers. A directory that lost a file is fsync'ed, so the
    cleaning survives a crash as the writes do.

    Parameters
    ----------
    directory : path-like
        Where to look.
    recursive : bool
        Also every sub-directory (not following symlinks).
    """
    root = Path(directory)
    removed: list[Path] = []
    dirs = [root]
    while dirs:
        d = dirs.pop()
        try:
            entries = list(os.scandir(d))
        except OSError:
            continue
        lost = False
        for de in entries:
            if recursive and de.is_dir(follow_symlinks=False):
                dirs.append(Path(de.path))
                continue
            owner = temp_owner(de.name)
            if owner is None or pid_alive(owner) or not de.is_file(follow_symlinks=False):
                continue
            with contextlib.suppress(OSError):
                os.unlink(de.path)
                removed.append(Path(de.path))
                lost = True
        if lost:
            with contextlib.suppress(OSError):
                fsync_dir(d)
    return sorted(removed)


def fsync_dir(path: Path | str) -> None:
    """Make a rename or unlink in ``path`` durable (the directory entry itself is data).

    Raises ``OSError`` as ``os.open``/``os.fsync`` do; callers for whom durability is a
    courtesy (a clean-up) suppress it.
    """
    fd = os.open(path, os.O_RDONLY | os.O_DIRECTORY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)
