"""Exit statuses of every ``python -m pipeline`` command (one table, also in the README).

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


class Terminated(BaseException):
    """SIGTERM, raised in the main thread like :class:`KeyboardInterrupt` is for SIGINT (a
    ``BaseException``, so that no ``except Exception`` swallows it)."""

    def __init__(self, signum: int = signal.SIGTERM):
        super().__init__(f"signal {signum}")
        self.signum = signum


def _raise_terminated(signum, frame):
    raise Terminated(signum)


def install_terminate_handler() -> None:
    """Turn SIGTERM into :class:`Terminated` in the main thread, so that a terminated command
    unwinds (closing its workers, removing temporary files) instead of dying mid-write."""
    signal.signal(signal.SIGTERM, _raise_terminated)
