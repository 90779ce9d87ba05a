"""What a scene returns: display rows and curves beside structured quantities (``Row.key``), and the flag rule."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ...scene_registry import SCENES, Scene



BOOTSTRAP = 200


SEED = 12345


FLAG_SIGMAS = 3.0


def resamples(B: int | None) -> int:
    return BOOTSTRAP if B is None else B


@dataclass
class Curve:
    label: str
    x: np.ndarray
    y: np.ndarray
    err: np.ndarray | None = None
    L: int | None = None
    style: str = "data"  # data | fit | theory
    group: str | None = None  # colour key where not L (e.g. the model of a comparison)


@dataclass
class Row:
    """A table row: ``quantity``, measured value +- error and what it is compared with.

    ``prediction``: the exact value at the point's own size, depths, window and fit protocol (the
    exact-moment method or a closed form at finite size); the deviation and the flag compare with
    it alone.  ``asymptotic``: the law as L -> infinity (a finite-size gap to it is a reading,
    never a flag).  ``paper``: the paper's number.  ``systematic``: a protocol systematic (e.g.
    the spread of a fit over windows), shown beside the statistical error.  ``flaggable``: False
    where the error is known to be a lower bound.  ``key``: the quantity's name for accuracy
    targets (``b``, ``zeta``, ``tail_rate``, ...).  ``variance``: the quantity is a variance
    (Delta W^2, width^2): positive, its estimate skewed and its error proportional to it, so the
    deviation takes the error the estimate would have if the prediction held, ``error *
    prediction / value`` (a score test): a low estimate, whose error is low with it, is then not
    over-flagged (at R = 128 the plain ratio put 2.5 % of exact values beyond 3 sigma).  ``L``: the
    one system size the row is measured at (None: a fit or collapse over several sizes), by which an
    accuracy-driven sweep adds realisations only where a target is missed.  ``family``: the
    ``(lattice, boundary, q_dist, w0)`` the row belongs to; ``size``: for a row between two sizes (a
    local exponent), the larger, which with ``family`` and ``key`` tells it from the others
    (:mod:`pipeline.analysis.table`).  ``method``: ``exact`` or ``monte_carlo`` for a row that no
    scene's method decides (the point estimates); empty: the scene's method at the row's points.
    """

    quantity: str
    value: float
    error: float
    prediction: float | None = None
    paper: str = ""
    note: str = ""
    asymptotic: float | None = None
    systematic: float | None = None
    flaggable: bool = True
    key: str = ""
    variance: bool = False
    L: int | None = None
    family: tuple | None = None  # (lattice, boundary, q_dist, w0) of the row, as PointData gives them
    size: int | None = None  # where L is None: the size that tells the row from its family's others
    method: str = ""

    @property
    def deviation(self) -> float | None:
        return deviation_sigma(self.value, self.error, self.prediction, variance=self.variance)

    @property
    def flagged(self) -> bool:
        return is_flagged(self.deviation, flaggable=self.flaggable)


def deviation_sigma(value: float, error: float, prediction: float | None, *, variance: bool = False) -> float | None:
    """``(value - prediction) / error`` in standard errors; for a variance (positive, its error
    proportional to it) the score form ``(value - prediction) / (error * prediction / value)``.
    None where there is nothing to compare: no finite prediction or value, or no positive error."""
    if prediction is None or not math.isfinite(prediction) or not (error > 0) or not math.isfinite(value):
        return None
    if variance and value > 0 and prediction > 0:
        return (value - prediction) / (error * prediction / value)
    return (value - prediction) / error


def is_flagged(deviation: float | None, *, flaggable: bool = True) -> bool:
    """The flag rule: more than :data:`FLAG_SIGMAS` standard errors from the exact value, either
    side, where the error is not a known lower bound."""
    return flaggable and deviation is not None and abs(deviation) > FLAG_SIGMAS


@dataclass
class SceneResult:
    name: str
    title: str
    missing: str | None = None
    panels: list[dict] = field(default_factory=list)  # {"title", "xlabel", "ylabel", "xscale", "yscale", "curves"}
    rows: list[Row] = field(default_factory=list)
    reading: str = ""
    notes: list[str] = field(default_factory=list)
    per_L: list[dict] = field(default_factory=list)  # a table of per-size values (table_scaling)


ANALYSES: dict[str, Callable[..., SceneResult]] = {}
"""The analysis of each shipped scene, by name (its declaration is in
:data:`pipeline.scene_registry.SHIPPED`; a plug-in's :class:`~pipeline.scene_registry.Scene`
carries its own ``analyse``)."""


def analysis_of(name: str, analyse: Callable[..., SceneResult]) -> Scene:
    """Record ``analyse`` (dataset -> :class:`SceneResult`) as the analysis of the shipped scene
    ``name`` and return that scene's declaration."""
    if name not in SCENES:
        raise ValueError(f"scene {name!r} has no declaration in pipeline.scene_registry.SHIPPED")
    ANALYSES[name] = analyse
    return SCENES[name]
