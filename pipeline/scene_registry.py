"""The scenes (the paper's figures and table, and ours): what each one reads, which boundaries
it needs simulated, what the exact method can give it, which quantities may have accuracy
targets, and its analysis.  Spec validation, the planner, the accuracy loop and the report all
read this one table (:func:`scenes`).  Each scene is one module of
:mod:`pipeline.analysis.scenes`: its :class:`Scene` declaration, with its analysis, registered by
:func:`register` when the module is imported; adding a scene is adding a module.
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
    """Every registered scene, by name: the scene modules of :mod:`pipeline.analysis.scenes` and
    those of the installed plug-ins (:data:`ENTRY_POINTS`) are imported on the first call (each
    registers itself), so that importing the spec or the planner does not import the analysis.
    A plug-in that fails to load raises ``ImportError`` naming its entry point."""
    import importlib

    global _PLUGINS_LOADED
    importlib.import_module("pipeline.analysis.scenes")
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
