"""The scenes (the paper's figures and table, and ours): what each one reads, which boundaries
it needs simulated, what the exact method can give it, which quantities may have accuracy
targets.  Spec validation, the planner, the accuracy loop and the report all read this one table
(:func:`scenes`).  The shipped scenes are declared here (:data:`SHIPPED`: data, so that the spec
and the planner need nothing above them); each one's analysis is its module of
:mod:`pipeline.analysis.scenes`, which records it by name (``analysis_of``).  A plug-in scene
(:data:`ENTRY_POINTS`) brings its declaration and its analysis in one :class:`Scene`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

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


ENTRY_POINTS = "pipeline.scenes"
"""The entry-point group of plug-in scenes: a package names a module (which registers its scene
when imported, as the shipped scene modules do) or a :class:`Scene` object, e.g. in its
``pyproject.toml``::

    [project.entry-points."pipeline.scenes"]
    my_scene = "my_package.my_scene"

The command line, the planner and the report then know the scene by its name."""

_PLUGINS_LOADED = False


def scenes() -> dict[str, Scene]:
    """Every registered scene, by name: the shipped ones (:data:`SHIPPED`) and those of the
    installed plug-ins (:data:`ENTRY_POINTS`), whose modules are imported on the first call (each
    registers itself).  A plug-in that fails to load raises ``ImportError`` naming its entry point."""
    global _PLUGINS_LOADED
    if not _PLUGINS_LOADED:
        _PLUGINS_LOADED = True
        from importlib.metadata import entry_points

        for ep in entry_points(group=ENTRY_POINTS):
            try:
                obj = ep.load()
            except Exception as e:  # noqa: BLE001 - said once, naming the plug-in
                raise ImportError(f"plug-in scene {ep.name!r} ({ep.value}, entry point group {ENTRY_POINTS}) "
                                  f"failed to load: {type(e).__name__}: {e}") from e
            if isinstance(obj, Scene):
                register(obj)
    return SCENES


SHIPPED: tuple[Scene, ...] = (
    Scene(
    "continuum_vs_qmodel", "The continuum hypotheses of eq. 7 against the q-model",
    frozenset({"stationary", "profile"}), targets=("zeta", "width_zeta"), references=frozenset({"stationary"}),
    no_exact_because="the continuum model is simulated"),
    Scene(
    "fig1_mean_weight", "Mean weight W(t) against depth (periodic: linear; walls: saturation)",
    frozenset({"depths"}), exact=frozenset({"means"}), references=frozenset({"means"})),
    Scene(
    "fig2_profile", "Stationary weight profile w/L_s^2 against x/L_s (eq. b6 / b7)",
    frozenset({"profile"}), exact=frozenset({"stationary"}), targets=("a", "b", "c"), references=frozenset({"stationary"})),
    Scene(
    "fig3_transient", "Transient W(t)/L_s^2 against t/L_s^2, with Janssen fits",
    frozenset({"depths"}), exact=frozenset({"means"}), targets=("W_s", "t_s"), references=frozenset({"means"})),
    Scene(
    "fig4_fluctuations", "Fluctuations Delta W^2 / L_s^(2 zeta) against t/L_s^2, and the width",
    frozenset({"depths", "stationary", "profile"}), exact=frozenset({"covariance", "stationary"}), targets=("zeta",),
    references=frozenset({"means", "stationary", "covariance"}), window_in_schedule=True),
    Scene(
    "fig5_distribution", "Distribution P(v) of the normalised weight",
    frozenset({"histogram"}), boundaries=frozenset({"absorbing", "periodic"}), targets=("tail_rate",),
    references=frozenset({"periodic_v"}), no_exact_because="P(v) needs Monte Carlo"),
    Scene(
    "table_scaling", "Scaling of W_s, t_s, Delta W^2 and the width with L_s",
    frozenset({"depths", "stationary", "profile"}), exact=frozenset({"means", "stationary"}),
    targets=("zeta", "W_s", "t_s"), references=frozenset({"means", "stationary"}),
    window_in_schedule=True, exact_cost_to_window=True),
    Scene(
    "zeta_vs_d", "Finite-size analysis of zeta, the width exponent, W_s and t_s, in each dimension d of the sweep",
    frozenset({"depths", "stationary", "profile"}), exact=frozenset({"means", "stationary"}),
    targets=("zeta", "width_zeta", "W_s", "t_s"), references=frozenset({"means", "stationary"}),
    window_in_schedule=True, exact_cost_to_window=True),
)
"""The shipped scenes' declarations (their analyses: :mod:`pipeline.analysis.scenes`)."""

for _scene in SHIPPED:
    register(_scene)
