"""``python -m pipeline ...``: the command line (:mod:`pipeline.cli`)."""

import gc
import sys

from .cli import main

if __name__ == "__main__":
    status = main()
    # The command is done: its objects are left out of the interpreter's last garbage collection
    # (with numba, xarray, distributed and matplotlib loaded, 0.3-0.5 s of every command's exit).
    # Every output file is closed by then; atexit handlers and thread joins still run.
    gc.freeze()
    sys.exit(status)
