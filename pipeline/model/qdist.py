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
weak          ``(1 - e)/N + e u``, ``u`` uniform  ``1/N^2 + e^2 (N-1)``   ``1/N^2 - e^2``
              on the simplex, ``0 < e < 1``       ``/(N^2 (N+1))``        ``/(N^2 (N+1))``
two_valued    one neighbour, uniformly chosen,    ``p^2/N + (1-p)^2``     ``(1-p)(2p + (N-2)``
              gets ``p``, the others              ``/(N (N-1))``          ``(1-p)/(N-1))``
              ``(1 - p)/(N - 1)``, ``0 <= p <= 1``                         ``/(N (N-1))``
============  ==================================  ======================  =====================

For ``N = 2`` ``uniform`` is ``q ~ U(0, 1)``, ``weak`` is ``q`` uniform on ``[(1 - e)/2, (1 + e)/2]``
(weak disorder about the ordered split: eq. 7's small-noise limit), and ``two_valued`` is ``q = p``
or ``1 - p`` with probability 1/2 each (``p = 1``: ``singular``, ``p = 1/N``: ``fixed``).
Normalised independent ``U(0, 1)`` draws are *not* uniform on the simplex for ``N >= 3``; the
kernel uses spacings of sorted uniforms instead.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar, Protocol

UNIFORM, DIRICHLET, FIXED, SINGULAR, WEAK, TWO_VALUED = 0, 1, 2, 3, 4, 5
_CODES = {"uniform": UNIFORM, "dirichlet": DIRICHLET, "fixed": FIXED, "singular": SINGULAR,
          "weak": WEAK, "two_valued": TWO_VALUED}
Q_DISTS = tuple(_CODES)
PARAMETERS = {"dirichlet": "alpha", "weak": "epsilon", "two_valued": "p"}
"""The one parameter of each distribution that has one (the others take none)."""
_RANGES = {"alpha": ("> 0", lambda x: x > 0), "epsilon": ("in (0, 1)", lambda x: 0 < x < 1),
           "p": ("in [0, 1]", lambda x: 0 <= x <= 1)}


class AxisEntry(Protocol):
    """What an entry of a sweep's ``q_dist`` axis is to the planner, the streams and the dataset:
    the q-model's :class:`QDist` or the continuum model's ``continuum.Noise``."""

    model: ClassVar[str]  # "qmodel" (eqs. 1-2) or "continuum" (eq. 7)

    @property
    def label(self) -> str:
        """The ``q_dist`` coordinate of its points (reads back as the entry, exactly)."""

    def identity(self) -> tuple:
        """Everything that defines the model, for task identities and random streams."""


def exact_number(x: float) -> str:
    """``x`` as a label writes it: ``%g`` (``3``, ``0.2``) where that is ``x`` exactly, else the
    shortest text that reads back as ``x`` (``3.1415926``).  Two parameters that differ give two
    labels: with ``%g`` alone, Dirichlet 3.1415926 and 3.1415927 were one ``q_dist`` coordinate."""
    short = f"{x:g}"
    return short if float(short) == float(x) else repr(float(x))


@dataclass(frozen=True)
class QDist:
    """A q-distribution: ``name`` from :data:`Q_DISTS` and, for those in :data:`PARAMETERS`, its
    parameter ``param`` (Dirichlet ``alpha``, weak ``epsilon``, two-valued ``p``)."""

    name: str
    param: float | None = None
    model: ClassVar[str] = "qmodel"

    def __post_init__(self):
        if self.name not in _CODES:
            raise ValueError(f"unknown q_dist {self.name!r}; known: {list(Q_DISTS)}")
        pname = PARAMETERS.get(self.name)
        if pname is not None:
            words, ok = _RANGES[pname]
            x = self.param
            if x is None or isinstance(x, bool) or not math.isfinite(x) or not ok(x):
                raise ValueError(f"{self.name} needs a finite {pname} {words}, got {pname} = {x!r}")
        elif self.param is not None:
            raise ValueError(f"q_dist {self.name!r} takes no parameter (got {self.param!r})")

    @property
    def code(self) -> int:
        """Integer code the kernel branches on."""
        return _CODES[self.name]

    def identity(self) -> tuple:
        return (self.name, self.param)

    @property
    def alpha(self) -> float | None:
        """The Dirichlet parameter (``None`` for every other distribution)."""
        return self.param if self.name == "dirichlet" else None

    @property
    def kernel_alpha(self) -> float:
        """The parameter as the kernel takes it (1.0 where there is none)."""
        return float(self.param) if self.param is not None else 1.0

    @property
    def label(self) -> str:
        return f"{self.name}({exact_number(self.param)})" if self.name in PARAMETERS else self.name

    def second_moments(self, N: int) -> tuple[float, float]:
        """``(E[q_k^2], E[q_k q_l])`` for ``k != l`` of one bead's split among ``N`` beads."""
        if self.name in ("uniform", "dirichlet"):
            a = 1.0 if self.name == "uniform" else float(self.param)
            return (a + 1) / (N * (N * a + 1)), a / (N * (N * a + 1))
        if self.name == "fixed":
            return 1 / N**2, 1 / N**2
        if self.name == "weak":
            e2 = float(self.param) ** 2
            return 1 / N**2 + e2 * (N - 1) / (N**2 * (N + 1)), 1 / N**2 - e2 / (N**2 * (N + 1))
        if self.name == "two_valued":
            p, r = float(self.param), (1 - float(self.param)) / (N - 1)
            return p * p / N + (N - 1) * r * r / N, (2 * p * r + (N - 2) * r * r) / N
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
    """``"uniform"``, ``{"name": "dirichlet", "alpha": 3}``, ``"dirichlet(3)"``, ``"weak(0.2)"``,
    ``"two_valued(0.8)"`` -> :class:`QDist`."""
    if isinstance(value, QDist):
        return value
    if isinstance(value, dict):
        name = value.get("name")
        return QDist(name, value.get(PARAMETERS.get(name, "alpha")))
    s = str(value).strip()
    for name in PARAMETERS:
        if s.startswith(f"{name}(") and s.endswith(")"):
            try:
                return QDist(name, float(s[len(name) + 1:-1]))
            except ValueError as e:
                raise ValueError(f"q_dist {s!r}: {e}") from None
    return QDist(s)
