"""Distributions of the fractions ``q_ij`` a bead passes to its ``N`` lower neighbours (eq. 2).

Every entry is exchangeable over the ``N`` neighbours, so ``E[q_k] = 1/N`` and the first moments of
the weights evolve as in the ``fixed`` model.  The second moments of one bead's split are what the
exact-moment recursions need: ``E[q_k^2]`` and ``E[q_k q_l]`` (``k != l``); by the constraint of
eq. 2, ``E[q_k^2] + (N - 1) E[q_k q_l] = 1/N``.

============  ==================================  ======================  =====================
name          law of ``(q_1 .. q_N)``             ``E[q_k^2]``            ``E[q_k q_l]``
============  ==================================  ======================  =====================
uniform       uniform on the simplex, Dir(1..1)   ``2/(N(N+1))``          ``1/(N(N+1))``
dirichlet     symmetric Dirichlet(alpha)          ``(a+1)/(N(Na+1))``     ``a/(N(Na+1))``
fixed         ``q_k = 1/N`` (no disorder)         ``1/N^2``               ``1/N^2``
singular      all load to one neighbour (q0)      ``1/N``                 ``0``
============  ==================================  ======================  =====================

For ``N = 2`` ``uniform`` is ``q ~ U(0, 1)``.  Normalised independent ``U(0, 1)`` draws are *not*
uniform on the simplex for ``N >= 3``; the kernel uses spacings of sorted uniforms instead.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

UNIFORM, DIRICHLET, FIXED, SINGULAR = 0, 1, 2, 3
_CODES = {"uniform": UNIFORM, "dirichlet": DIRICHLET, "fixed": FIXED, "singular": SINGULAR}
Q_DISTS = tuple(_CODES)


@dataclass(frozen=True)
class QDist:
    """A q-distribution: ``name`` from :data:`Q_DISTS`, ``alpha`` for ``dirichlet`` only."""

    name: str
    alpha: float | None = None

    def __post_init__(self):
        if self.name not in _CODES:
            raise ValueError(f"unknown q_dist {self.name!r}; known: {list(Q_DISTS)}")
        if self.name == "dirichlet":
            a = self.alpha
            if a is None or not math.isfinite(a) or a <= 0:
                raise ValueError(f"dirichlet needs a finite alpha > 0, got alpha = {a!r}")
        elif self.alpha is not None:
            raise ValueError(f"q_dist {self.name!r} takes no alpha (got {self.alpha!r})")

    @property
    def code(self) -> int:
        """Integer code the kernel branches on."""
        return _CODES[self.name]

    @property
    def kernel_alpha(self) -> float:
        return float(self.alpha) if self.alpha is not None else 1.0

    @property
    def label(self) -> str:
        return f"dirichlet({self.alpha:g})" if self.name == "dirichlet" else self.name

    def second_moments(self, N: int) -> tuple[float, float]:
        """``(E[q_k^2], E[q_k q_l])`` for ``k != l`` of one bead's split among ``N`` beads."""
        if self.name in ("uniform", "dirichlet"):
            a = 1.0 if self.name == "uniform" else float(self.alpha)
            return (a + 1) / (N * (N * a + 1)), a / (N * (N * a + 1))
        if self.name == "fixed":
            return 1 / N**2, 1 / N**2
        return 1 / N, 0.0

    def stationary_gamma_shape(self, N: int) -> float | None:
        """Shape of the exact Gamma law of ``v = w/(w0 (t+1))`` (periodic, large ``t``), if known.

        For Dirichlet(alpha) fractions the weightless model has i.i.d. Gamma(``N alpha``) weights
        (beta-gamma algebra); with ``w0 > 0`` the same shape holds for ``v`` at large depth
        (Coppersmith et al. 1996: ``4 v exp(-2 v)`` for ``N = 2`` uniform).
        """
        if self.name == "uniform":
            return float(N)
        if self.name == "dirichlet":
            return N * float(self.alpha)
        return None


def parse_q_dist(value: str | dict | QDist) -> QDist:
    """``"uniform"``, ``{"name": "dirichlet", "alpha": 3}``, or ``"dirichlet(3)"`` -> :class:`QDist`."""
    if isinstance(value, QDist):
        return value
    if isinstance(value, dict):
        return QDist(value.get("name"), value.get("alpha"))
    s = str(value).strip()
    if s.startswith("dirichlet(") and s.endswith(")"):
        return QDist("dirichlet", float(s[len("dirichlet("):-1]))
    return QDist(s)
