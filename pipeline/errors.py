"""Every error a command or the Python API can raise, and the exit status each maps to.

=====  ======================================================================================
 0     success
 1     some tasks failed after their retries (the rest is stored; the dataset says which points
       are incomplete)
 2     invalid input: a command-line option, a sweep file, a dataset that is not a sweep's;
       one line on stderr names the field and value; nothing was written
 3     the output folder is locked by another sweep
 4     an output file could not be written (full disk, quota, permissions); nothing was left
       under a final name
 5     the Dask scheduler could not be reached, or was lost (or every worker was) mid-sweep;
       finished task files are kept, a rerun resumes
 130   interrupted by SIGINT (Ctrl-C); finished task files kept, a rerun resumes
 143   terminated by SIGTERM; likewise
=====  ======================================================================================
"""

from __future__ import annotations

import enum
import signal


class ExitStatus(enum.IntEnum):
    OK = 0
    TASKS_FAILED = 1
    INVALID = 2
    BUSY = 3
    IO = 4
    SCHEDULER = 5
    SIGINT = 128 + signal.SIGINT
    SIGTERM = 128 + signal.SIGTERM


class InputError(ValueError):
    """Bad input (an option, a sweep file, a dataset that is not a sweep's): the message names the
    file or option and the offending value.  Exit status 2."""


class SpecError(InputError):
    """An invalid sweep file; ``str()`` is the message shown to the user.  Exit status 2."""


class PlanError(InputError):
    """A sweep that validates but asks for something the planner cannot do.  Exit status 2."""


class SweepBusy(RuntimeError):
    """Another sweep holds the output folder's lock.  Exit status 3."""


class OutputWriteError(OSError):
    """A file could not be written (full disk, quota, permissions); nothing was left under its
    name.  Exit status 4."""


class SchedulerLost(RuntimeError):
    """The Dask scheduler could not be reached, or went away (or every worker did) mid-sweep.
    Exit status 5."""


class TaskFileInvalid(RuntimeError):
    """A task file that cannot be used (unreadable, corrupted, or another task's): recomputed,
    never merged (not an exit status of its own)."""


class Terminated(BaseException):
    """SIGTERM, raised in the main thread like :class:`KeyboardInterrupt` is for SIGINT (a
    ``BaseException``, so that no ``except Exception`` swallows it).  Exit status 143."""

    def __init__(self, signum: int = signal.SIGTERM):
        super().__init__(f"signal {signum}")
        self.signum = signum


class SweepInterrupted(BaseException):
    """SIGINT/SIGTERM during a sweep, after the workers were shut down: ``kept`` of ``total``
    task files are complete and stay; a rerun resumes from them.  Exit status 128 + signal."""

    def __init__(self, signum: int, kept: int, total: int):
        super().__init__(f"interrupted by signal {signum}: {kept} of {total} tasks kept")
        self.signum, self.kept, self.total = signum, kept, total


def exit_status(exc: BaseException) -> ExitStatus | int | None:
    """The exit status of an error the commands report in one line (``None``: a bug, let it
    raise with its traceback)."""
    if isinstance(exc, InputError):
        return ExitStatus.INVALID
    if isinstance(exc, SweepBusy):
        return ExitStatus.BUSY
    if isinstance(exc, SchedulerLost):
        return ExitStatus.SCHEDULER
    if isinstance(exc, (SweepInterrupted, Terminated)):
        return 128 + exc.signum
    if isinstance(exc, KeyboardInterrupt):
        return ExitStatus.SIGINT
    if isinstance(exc, OSError):
        return ExitStatus.IO
    return None


def _raise_terminated(signum, frame):
    raise Terminated(signum)


def install_terminate_handler() -> None:
    """Turn SIGTERM into :class:`Terminated` in the main thread, so that a terminated command
    unwinds (closing its workers, removing temporary files) instead of dying mid-write."""
    signal.signal(signal.SIGTERM, _raise_terminated)


def printable(text: str) -> str:
    """``text`` with every control character (ANSI escape sequences among them) but newline
    and tab written as a ``\\xNN`` escape: text read from a file (a dataset's history, an
    attribute) is shown on a terminal, never obeyed by it."""
    return "".join(c if c in "\n\t" or (c.isprintable() or c == " ") else c.encode("unicode_escape").decode("ascii")
                   for c in str(text))
