"""This machine's limits, in one place: the planner and the command line ask it what the machine
can hold (the model takes the numbers as arguments and knows nothing of the machine)."""

from __future__ import annotations

import os

MEMORY_FRACTION = 0.8
"""The share of the physical memory one solve or one dataset may plan to use."""


def machine_memory_bytes() -> int | None:
    """Physical memory of this machine, or None where the OS does not say."""
    try:
        return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        return None


def usable_memory_bytes() -> float | None:
    """:data:`MEMORY_FRACTION` of this machine's memory (None: unknown)."""
    ram = machine_memory_bytes()
    return None if ram is None else MEMORY_FRACTION * ram
