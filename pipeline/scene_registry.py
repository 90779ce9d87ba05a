"""The scenes (the paper's figures and table, and ours): what each one reads, which boundaries
it needs simulated, what the exact method can give it, which quantities may have accuracy
targets, and its analysis.  Spec validation, the planner, the accuracy loop and the report all
read this one table; adding a scene is one :class:`Scene` and one analysis function
(:func:`register`, :func:`analysis`).

The analysis functions live in :mod:`pipeline.analysis.scenes` and are attached here when that
module is imported, so that the spec and the planner need not import the analysis.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace

OBSERVABLES = frozenset({"depths", "stationary", "profile", "histogram"})
"""What Monte Carlo can record for a scene: ``depths`` every realisation's W(t) on the depth
schedule; ``stationary`` W(t) at depths inside the window; ``profile`` the window-averaged profile;
``histogram`` P(v) over the window."""
EXACT_PARTS = frozenset({"means", "covariance", "stationary"})
"""What the exact method (``model/exact.py``) computes: ``means`` W(t) and the mean profile on the
depth schedule, ``covariance`` Delta W^2(t) on it (marching the covariance), ``stationary`` the
stationary state by direct solves."""
REFERENCES = frozenset({"means", "stationary", "covariance", "periodic_v"})
"""Exact values a Monte Carlo scene is compared with (``plan.reference_needs``)."""


@dataclass(frozen=True)
class Scene:
    """One scene.  ``exact``: what the exact method needs to serve it (``None``: it cannot, e.g.
    P(v)); ``targets``: quantities whose standard error an accuracy-driven sweep may target;
    ``references``: the exact values its Monte Carlo rows are judged against;
    ``window_in_schedule``: the depth schedule also samples the window (stationary fluctuations
    read from W(t)); ``exact_cost_to_window``: the exact method's cost runs to the window's end;
    ``no_exact_because``: why ``method: exact`` is refused when ``exact`` is ``None``."""

    name: str
    title: str
    observables: frozenset[str]
    boundaries: frozenset[str] = frozenset({"absorbing"})
    exact: frozenset[str] | None = None
    targets: tuple[str, ...] = ()
    references: frozenset[str] = frozenset()
    window_in_schedule: bool = False
    exact_cost_to_window: bool = False
    no_exact_because: str = "it needs Monte Carlo"
    analyse: Callable | None = field(default=None, compare=False, repr=False)

    def __post_init__(self):
        for name, values, allowed in (("observables", self.observables, OBSERVABLES),
                                      ("exact", self.exact or frozenset(), EXACT_PARTS),
                                      ("references", self.references, REFERENCES),
                                      ("boundaries", self.boundaries, {"absorbing", "periodic"})):
            if not set(values) <= allowed:
                raise ValueError(f"scene {self.name}: unknown {name} {sorted(set(values) - allowed)}")

    @property
    def depth_resolved(self) -> bool:
        return "depths" in self.observables


SCENES: dict[str, Scene] = {}


def register(scene: Scene) -> Scene:
    """Add ``scene`` to the registry (replacing one of the same name) and return it."""
    SCENES[scene.name] = scene
    return scene


def unregister(name: str) -> None:
    SCENES.pop(name, None)


def analysis(name: str):
    """Decorator: ``fn(dataset) -> SceneResult`` is the analysis of scene ``name``."""
    def attach(fn):
        SCENES[name] = replace(SCENES[name], analyse=fn)
        return fn
    return attach


def scene(name: str) -> Scene:
    return SCENES[name]


_f = frozenset
for _s in (
    Scene("fig1_mean_weight", "Mean weight W(t) against depth (periodic: linear; walls: saturation)",
          _f({"depths"}), exact=_f({"means"}), references=_f({"means"})),
    Scene("fig2_profile", "Stationary weight profile w/L_s^2 against x/L_s (eq. b6 / b7)",
          _f({"profile"}), exact=_f({"stationary"}), targets=("a", "b", "c"), references=_f({"stationary"})),
    Scene("fig3_transient", "Transient W(t)/L_s^2 against t/L_s^2, with Janssen fits",
          _f({"depths"}), exact=_f({"means"}), targets=("W_s", "t_s"), references=_f({"means"})),
    Scene("fig4_fluctuations", "Fluctuations Delta W^2 / L_s^(2 zeta) against t/L_s^2, and the width",
          _f({"depths", "stationary", "profile"}), exact=_f({"covariance", "stationary"}), targets=("zeta",),
          references=_f({"means", "stationary", "covariance"}), window_in_schedule=True),
    Scene("continuum_vs_qmodel", "The continuum hypotheses of eq. 7 against the q-model",
          _f({"stationary", "profile"}), targets=("zeta", "width_zeta"), references=_f({"stationary"}),
          no_exact_because="the continuum model is simulated"),
    Scene("fig5_distribution", "Distribution P(v) of the normalised weight",
          _f({"histogram"}), boundaries=_f({"absorbing", "periodic"}), targets=("tail_rate",),
          references=_f({"periodic_v"}), no_exact_because="P(v) needs Monte Carlo"),
    Scene("table_scaling", "Scaling of W_s, t_s, Delta W^2 and the width with L_s",
          _f({"depths", "stationary", "profile"}), exact=_f({"means", "stationary"}),
          targets=("zeta", "W_s", "t_s"), references=_f({"means", "stationary"}),
          window_in_schedule=True, exact_cost_to_window=True),
):
    register(_s)
