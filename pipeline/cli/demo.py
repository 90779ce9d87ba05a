"""A one-screen demonstration of the engine: W(t) with and without walls."""

from __future__ import annotations

import sys

import numpy as np

from ..errors import ExitStatus
from ..inputs import InputError, positive_int
from ..model import Observables, QDist, make_lattice, simulate

MAX_L, MAX_REALISATIONS = 200, 10_000  # a look at the engine in seconds; larger runs are sweeps


def main(*, L: int = 50, realisations: int = 64) -> int:
    try:
        positive_int(L, "--L", MAX_L)
        positive_int(realisations, "--realisations", MAX_REALISATIONS)
        if L < 3:
            raise InputError(f"--L must be >= 3, got {L}")
    except InputError as e:
        print(f"error: {e} (the demo is a quick look; use a sweep file for more)", file=sys.stderr)
        return ExitStatus.INVALID
    depths = tuple(int(x) for x in np.unique(np.geomspace(1, 3 * L * L, 12).astype(int)))
    print(f"q-model, d = 1, N = 2, uniform q, w0 = 1, L = {L}, {realisations} realisations")
    print(f"{'t':>8} {'W periodic':>12} {'W absorbing':>12} {'+- s.e.':>9}")
    res = {}
    for b in ("periodic", "absorbing"):
        st = simulate(make_lattice("chain", L, b), QDist("uniform"), 1.0, Observables(depths=depths),
                      range(realisations), seed=1)
        res[b] = st.mean_weight
    for k, t in enumerate(depths):
        a = res["absorbing"][:, k]
        print(f"{t:8d} {res['periodic'][:, k].mean():12.2f} {a.mean():12.2f} "
              f"{a.std(ddof=1) / np.sqrt(len(a)):9.2f}")
    print(f"stationary prediction (eq. b6): W_s = 4 w0 <x (L + 1/2 - x)> = "
          f"{np.mean(4 * (np.arange(L) + 1.0) * (L + 0.5 - np.arange(L) - 1.0)):.1f}")
    return ExitStatus.OK
