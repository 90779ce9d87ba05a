"""Mergeable sufficient statistics over realisations, bit-identical under any task grouping.

Floating-point addition is not associative, so a sum over realisations that is split into tasks
and merged would depend on the split.  :class:`DyadicSum` fixes the order instead: the sum over
realisations ``[0, R)`` is *defined* on the binary tree of aligned dyadic intervals
``[k 2^l, (k + 1) 2^l)``, each node the sum of its two children, the total the sum of the maximal
nodes left to right.  A task holding realisations ``[a, b)`` keeps only its maximal nodes
(``O(log R)`` arrays); merging tasks joins sibling nodes.  Any grouping of realisations into
contiguous tasks therefore yields the same nodes, and the same bits.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class DyadicSum:
    """Sum of per-realisation arrays of one ``shape``, as dyadic nodes ``{(level, k): array}``."""

    shape: tuple[int, ...]
    nodes: dict[tuple[int, int], np.ndarray] = field(default_factory=dict)

    def add_leaf(self, r: int, value: np.ndarray) -> None:
        """Add realisation ``r``'s array (realisations of a task must arrive in ascending order)."""
        self._insert(0, int(r), np.array(value, dtype=np.float64, copy=True))

    def _insert(self, level: int, k: int, value: np.ndarray) -> None:
        while True:
            sibling = (level, k ^ 1)
            if sibling not in self.nodes:
                self.nodes[(level, k)] = value
                return
            other = self.nodes.pop(sibling)
            value = other + value if k & 1 else value + other  # left child first, always
            level, k = level + 1, k >> 1

    def merge(self, other: "DyadicSum") -> "DyadicSum":
        """Union of two disjoint sets of realisations (returns a new object)."""
        if tuple(other.shape) != tuple(self.shape):
            raise ValueError(f"cannot merge sums of shapes {self.shape} and {other.shape}")
        out = DyadicSum(tuple(self.shape), dict(self.nodes))
        for (level, k), v in sorted(other.nodes.items()):
            if (level, k) in out.nodes or _covered(out.nodes, level, k):
                raise ValueError(f"realisations of node {(level, k)} are counted twice")
            out._insert(level, k, v)
        return out

    def total(self) -> np.ndarray:
        """The canonical sum: maximal nodes added left to right (zeros when empty)."""
        acc = np.zeros(self.shape)
        for key in sorted(self.nodes, key=lambda lk: lk[1] << lk[0]):
            acc = acc + self.nodes[key]
        return acc

    def as_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(levels, ks, values)`` for storage; :meth:`from_arrays` inverts it."""
        keys = sorted(self.nodes)
        levels = np.array([lk[0] for lk in keys], dtype=np.int64)
        ks = np.array([lk[1] for lk in keys], dtype=np.int64)
        values = np.stack([self.nodes[k] for k in keys]) if keys else np.zeros((0, *self.shape))
        return levels, ks, values

    @classmethod
    def from_arrays(cls, levels, ks, values, shape=None) -> "DyadicSum":
        shape = tuple(values.shape[1:]) if shape is None else tuple(shape)
        return cls(shape, {(int(a), int(b)): np.asarray(v, dtype=np.float64)
                           for a, b, v in zip(levels, ks, values)})


def _covered(nodes, level, k) -> bool:
    lo, hi = k << level, (k + 1) << level
    return any(max(lo, kk << ll) < min(hi, (kk + 1) << ll) for ll, kk in nodes)
