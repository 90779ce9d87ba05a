"""The sweep file: YAML -> validated :class:`Sweep`.

One model per YAML section, unknown keys rejected, every field documented where it is defined.
Errors name the file, the field path and the offending value (:class:`SpecError`); the command
line turns them into exit status 2 before anything runs.

Units: depths ``t`` in layers (top layer ``t = 0``) or, with ``unit: L2``, in units of ``L^2``;
weights in units of the grain weight ``w0``.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal, Union

import yaml
from pydantic import (BaseModel, ConfigDict, Field, ValidationError, field_validator,
                      model_validator)

from .errors import InputError, SpecError
from .inputs import read_text_file
from .scene_registry import scenes as registered_scenes
from .model.lattice import LATTICE_SHAPE
from .model.records import BLOCK_BYTES_PER_BEAD
from .model.continuum import GRID_LATTICES, NOISE_KINDS, Noise
from .model.qdist import PARAMETERS, Q_DISTS, QDist, parse_q_dist


MAX_SITES = 4_000_000  # beads per layer; beyond this a block of 32 realisations needs > ~10 GB
# (whether a smaller one fits this machine is the planner's to say: plan.check_blocks_fit)
MAX_POINTS = 10_000  # parameter points in one sweep; more is a typo or several sweeps


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


FiniteFloat = Annotated[float, Field(allow_inf_nan=False)]


class LatticeSpec(_Model):
    """A lattice by dimension, neighbours and geometry (alternative to its name)."""

    d: Literal[1, 2, 3, 4]
    N: int = Field(description="beads below each bead")
    geometry: Literal["box", "disk"] = "box"

    def name(self) -> str:
        for name, (d, N) in LATTICE_SHAPE.items():
            if (d, N) == (self.d, self.N) and (name == "disk") == (self.geometry == "disk"):
                return name
        have = sorted(f"d={d}, N={N}" + (" (disk)" if n == "disk" else "") for n, (d, N) in LATTICE_SHAPE.items())
        raise ValueError(f"no lattice has d = {self.d}, N = {self.N}, geometry = {self.geometry!r}; "
                         f"available: {'; '.join(have)}")


class QDistSpec(_Model):
    """A q-distribution with its parameter (``pipeline.model.qdist``): ``{name: dirichlet,
    alpha: 3}``, ``{name: weak, epsilon: 0.2}``, ``{name: two_valued, p: 0.8}``."""

    model: Literal["qmodel"] = "qmodel"
    name: Literal[Q_DISTS]  # type: ignore[valid-type]
    alpha: FiniteFloat | None = Field(None, description="Dirichlet parameter, > 0")
    epsilon: FiniteFloat | None = Field(None, description="weak disorder: q = (1 - e)/N + e u, 0 < e < 1")
    p: FiniteFloat | None = Field(None, description="two-valued: one neighbour gets p, the others share 1 - p")

    @model_validator(mode="after")
    def _check(self):
        wanted = PARAMETERS.get(self.name)
        given = [k for k in PARAMETERS.values() if getattr(self, k) is not None]
        extra = [k for k in given if k != wanted]
        if extra:
            raise ValueError(f"q_dist {self.name!r} takes {wanted or 'no parameter'}, not {', '.join(extra)}")
        try:
            self.to_qdist()
        except ValueError as e:
            raise ValueError(str(e)) from None
        return self

    def to_qdist(self) -> QDist:
        wanted = PARAMETERS.get(self.name)
        return QDist(self.name, getattr(self, wanted) if wanted else None)


class ContinuumSpec(_Model):
    """The continuum model of eq. 7 in place of a q-distribution (``pipeline/model/continuum.py``):
    ``{model: continuum, noise: frozen, sigma: 0.05}``; ``gamma``/``lambda`` default to the
    lattice's (``Gamma = 1/8, lambda = 1`` for the chain), ``t_c`` for ``ou`` only, ``step`` (layers)
    for the multiplicative noises only (default 1)."""

    model: Literal["continuum"]
    noise: Literal[NOISE_KINDS]  # type: ignore[valid-type]
    sigma: FiniteFloat = Field(description="noise strength, > 0")
    t_c: FiniteFloat | None = Field(None, description="correlation depth of ou noise, > 0")
    gamma: FiniteFloat | None = Field(None, description="Gamma of eq. 7; default: the lattice's")
    lam: FiniteFloat = Field(1.0, alias="lambda", description="lambda of eq. 7")
    step: FiniteFloat | None = Field(None, description="Euler step of multiplicative noise, layers")

    @model_validator(mode="after")
    def _check(self):
        try:
            self.to_noise()
        except ValueError as e:
            raise ValueError(str(e)) from None
        return self

    def to_noise(self) -> Noise:
        return Noise(self.noise, self.sigma, self.t_c, self.gamma, self.lam, self.step)


class Axes(_Model):
    """Axes of the sweep; the sweep is their cartesian product (see ``Sweep.zip``)."""

    lattice: list[Union[Literal["chain", "chain3", "box", "disk", "hcp", "box3", "box4"], LatticeSpec]] = Field(
        default_factory=lambda: ["chain"], min_length=1,
        description="chain (d=1,N=2), chain3 (d=1,N=3), box (d=2,N=4), disk (d=2,N=4), "
                    "hcp (d=2,N=3: close-packed triangular layers, a rhombic silo), "
                    "box3 (d=3,N=8) and box4 (d=4,N=16): the box's hypercubic silos")
    L: list[int] = Field(min_length=1, description="linear size in beads (disk: radius R), >= 3")
    boundary: list[Union[Literal["periodic", "absorbing"], list[Literal["periodic", "absorbing"]]]] = Field(
        default_factory=lambda: ["absorbing"], min_length=1,
        description="periodic or absorbing walls; d = 2: one per axis allowed (a channel)")
    q_dist: list[Union[Literal[Q_DISTS], QDistSpec, ContinuumSpec]] = Field(  # type: ignore[valid-type]
        default_factory=lambda: ["uniform"], min_length=1)
    w0: list[FiniteFloat] = Field(default_factory=lambda: [1.0], min_length=1,
                                  description="grain weight, > 0")

    @field_validator("L")
    @classmethod
    def _sizes(cls, v):
        for L in v:
            if L < 3:
                raise ValueError(f"L must be >= 3, got {L}")
        return v

    @field_validator("q_dist", mode="before")
    @classmethod
    def _q_dist_labels(cls, v):
        """``"weak(0.2)"`` (a label, as datasets show it) is ``{name: weak, epsilon: 0.2}``; a
        name that needs a parameter, given bare, is refused saying so."""
        if not isinstance(v, list):
            return v
        out = []
        for x in v:
            name = x.strip().partition("(")[0] if isinstance(x, str) else None
            if name in PARAMETERS:
                if "(" not in x:
                    raise ValueError(f"{name!r} needs its {PARAMETERS[name]}: write "
                                     f"{{name: {name}, {PARAMETERS[name]}: ...}} or '{name}(value)'")
                q = parse_q_dist(x)  # the label form: its ValueError names the label
                x = {"name": q.name, PARAMETERS[q.name]: q.param}
            out.append(x)
        return out

    @field_validator("w0")
    @classmethod
    def _w0(cls, v):
        for w in v:
            if not w > 0:
                raise ValueError(f"w0 must be > 0, got {w}")
        return v

    @field_validator("lattice", mode="after")
    @classmethod
    def _lattice_names(cls, v):
        return [x if isinstance(x, str) else x.name() for x in v]


class DepthSchedule(_Model):
    """Depths at which ``W(t)`` is recorded for every realisation."""

    max: FiniteFloat = Field(gt=0, description="deepest recorded depth, in `unit`")
    unit: Literal["layers", "L2"] = Field("L2", description="layers, or units of L^2")
    spacing: Literal["log", "linear"] = "log"
    points: int = Field(60, ge=2, le=20000, description="number of depths (before rounding)")


class Window(_Model):
    """The stationary depth window over which profiles, histograms and ``Delta W^2`` are averaged."""

    start: Union[FiniteFloat, Literal["auto"]] = Field(
        "auto", description="in `unit`; auto: where the slowest transient has decayed below "
                            "`transient_tolerance` (relative), from the lattice's relaxation depth")
    length: FiniteFloat = Field(2.0, gt=0, description="in `unit`")
    unit: Literal["layers", "L2"] = "L2"
    transient_tolerance: FiniteFloat = Field(1e-3, gt=0, lt=1)
    points: int = Field(20, ge=1, le=10000, description="depths inside the window at which W is recorded")
    stride: Union[int, Literal["auto"]] = Field(
        "auto", description="profile and histogram sample every stride-th window layer (made odd "
                            "so both layer parities are sampled); auto: about L/8, far below the "
                            "~L^2/10 layers over which the stationary state decorrelates")

    @field_validator("stride")
    @classmethod
    def _stride(cls, v):
        if v != "auto" and v < 1:
            raise ValueError(f"window stride must be >= 1, got {v}")
        return v

    @field_validator("start")
    @classmethod
    def _start(cls, v):
        if v != "auto" and v < 0:
            raise ValueError(f"window start must be >= 0, got {v}")
        return v


class HistogramSpec(_Model):
    """Bins of the normalised weight ``v`` (absorbing: ``w/(w0 L^2)``, periodic: ``w/(w0 (t+1))``)."""

    bins: int = Field(80, ge=2, le=100000)
    v_max: FiniteFloat = Field(4.0, gt=0, description="upper edge of the last bin, in units of v")




class SceneOptions(_Model):
    """Per-scene options (all optional)."""

    method: Literal["exact", "monte_carlo", "auto"] = Field(
        "auto", description="exact (noise-free moments), monte_carlo, or auto: exact wherever it "
                            "exists and is estimated to cost less than the Monte Carlo run")
    targets: dict[str, FiniteFloat] | None = Field(
        None, description="target standard errors, e.g. {zeta: 0.02}: realisations are added in "
                          "rounds until every one is met or the sweep's budget is spent")


class Budget(_Model):
    """What an accuracy-driven sweep may spend in all: CPU-seconds or site-updates (one of them)."""

    cpu_seconds: FiniteFloat | None = Field(None, gt=0)
    site_updates: FiniteFloat | None = Field(None, gt=0)
    max_rounds: int = Field(8, ge=1, le=100)

    @model_validator(mode="after")
    def _one(self):
        if (self.cpu_seconds is None) == (self.site_updates is None):
            raise ValueError("give exactly one of cpu_seconds and site_updates")
        return self


class Keep(_Model):
    """What ``dataset.nc`` stores beyond the moments; the task files keep everything, and
    ``pipeline.open_tasks`` reads every realisation from them whatever this says."""

    realisations: Union[Literal["auto"], bool] = Field(
        "auto", description="per-realisation arrays in dataset.nc: auto (those the sweep's analyses read: "
                            "W_r(t), the window's histogram and profile where recorded; not A_r(t)), true (all), "
                            "or false (none; refused where a Monte Carlo scene runs: its errors are bootstraps "
                            "over realisations)")


class Sweep(_Model):
    """A whole sweep file."""

    name: str = Field(pattern=r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$",
                      description="names the output folder: letters, digits, _ . - only")
    description: str = ""
    seed: int = Field(ge=0, lt=2**63, description="sweep seed; realisation r of a point always gets one stream")
    precision: Literal["float64", "float32"] = "float64"
    axes: Axes
    zip: list[list[Literal["lattice", "L", "boundary", "q_dist", "w0"]]] = Field(
        default_factory=list, description="groups of axes whose lists vary together")
    realisations: Union[int, dict[int, int]] = Field(
        description="per point, or a mapping L -> realisations covering every L")
    depths: DepthSchedule
    window: Window = Field(default_factory=Window)
    initial: Literal["auto", "empty", "stationary_mean"] = Field(
        "auto", description="Monte Carlo top layer: empty (w0 on every bead, the paper), "
                            "stationary_mean (the exact stationary mean profile: the window is reached "
                            "in about half the depth; absorbing points whose Monte Carlo scenes read the "
                            "window only), or auto (stationary_mean where it applies and is shorter)")
    histogram: HistogramSpec = Field(default_factory=HistogramSpec)
    scenes: dict[str, SceneOptions | None] = Field(min_length=1, description="scene name -> options "
                                                   "(pipeline.scene_registry.scenes())")
    task_seconds: FiniteFloat = Field(3.0, gt=0, description="target run time of one task")
    budget: Budget | None = Field(None, description="spending limit of an accuracy-driven sweep")
    keep: Keep = Field(default_factory=Keep, description="what dataset.nc stores beyond the moments")

    @model_validator(mode="after")
    def _check(self):
        R = self.realisations
        counts = R.values() if isinstance(R, dict) else [R]
        for c in counts:
            if c < 1:
                raise ValueError(f"realisations must be >= 1, got {c}")
        if isinstance(R, dict):
            missing = [L for L in self.axes.L if L not in R]
            if missing:
                raise ValueError(f"realisations gives no count for L = {missing}")
        seen = set()
        for group in self.zip:
            lens = {a: len(getattr(self.axes, a)) for a in group}
            if len(set(lens.values())) != 1:
                raise ValueError(f"zip group {group} has lists of different lengths {lens}")
            if seen & set(group):
                raise ValueError(f"axis in more than one zip group: {sorted(seen & set(group))}")
            seen |= set(group)
            combos = list(zip(*(map(repr, getattr(self.axes, a)) for a in group)))
            if len(set(combos)) != len(combos):
                again = sorted({c for c in combos if combos.count(c) > 1})[0]
                raise ValueError(f"zip group {group} repeats the combination ({', '.join(again)}): "
                                 f"every point must differ")
        for axis in Axes.model_fields:
            values = list(map(repr, getattr(self.axes, axis)))
            if axis not in seen and len(set(values)) != len(values):
                raise ValueError(f"axes.{axis}: values repeat ({', '.join(values)}); a value may repeat "
                                 f"only in a zip group, where it pairs with another axis")
        gridless = sorted({n for lat in self.axes.lattice
                           if (n := lat if isinstance(lat, str) else lat.name()) not in GRID_LATTICES})
        if gridless and any(isinstance(q, ContinuumSpec) for q in self.axes.q_dist):
            raise ValueError(f"axes.q_dist: the continuum model has no grid for lattice {', '.join(gridless)} "
                             f"({', '.join(GRID_LATTICES[:-1])} and {GRID_LATTICES[-1]} have one); sweep "
                             f"{', '.join(gridless)} with q-distributions only")
        # before the checks below walk every point
        n_points = self.n_points()
        if n_points > MAX_POINTS:
            raise ValueError(f"the sweep has {n_points} parameter points (limit {MAX_POINTS}); "
                             f"split it into several sweeps")
        seen_geometry = set()
        for c in self.combinations():
            lat, L, b = c["lattice"], c["L"], c["boundary"]
            if (lat, L, repr(b)) in seen_geometry:
                continue
            seen_geometry.add((lat, L, repr(b)))
            d = LATTICE_SHAPE[lat][0]
            if isinstance(b, list) and len(b) != d:
                raise ValueError(f"boundary {b} has {len(b)} entries but lattice {lat} has d = {d}")
            if lat == "disk" and "periodic" in (b if isinstance(b, list) else [b]):
                raise ValueError("the disk silo has an absorbing wall only; sweep it separately "
                                 "from periodic boundaries")
            sites = L**d if lat != "disk" else math.pi * L * L
            if sites > MAX_SITES:
                raise ValueError(
                    f"lattice {lat} with L = {L} has ~{sites:.3g} beads per layer (limit {MAX_SITES} beads; "
                    f"a block of 32 realisations would need ~{sites * BLOCK_BYTES_PER_BEAD / 2**30:.0f} GiB per worker)")
        known = registered_scenes()
        for scene in self.scenes:
            if scene not in known:
                raise ValueError(f"scenes.{scene}: unknown scene; known: {', '.join(known)}")
        for scene, opt in self.scenes.items():
            if opt is None or opt.targets is None:
                continue
            for key, value in opt.targets.items():
                if key not in known[scene].targets:
                    raise ValueError(f"scenes.{scene}.targets: unknown quantity {key!r}; this scene "
                                     f"reports {list(known[scene].targets)}")
                if not value > 0:
                    raise ValueError(f"scenes.{scene}.targets.{key} must be > 0, got {value}")
            if opt.method == "exact":
                raise ValueError(f"scenes.{scene}: targets need Monte Carlo (the exact method has no "
                                 f"statistical error)")
        if self.budget is not None and not self.targets():
            raise ValueError("budget is given but no scene has targets")
        return self

    def combinations(self) -> list[dict]:
        """The axis values of every parameter point, ``{axis: value}``: the cartesian product of
        the axes, each ``zip`` group varying together (zip groups first, then the other axes in
        the order of :class:`Axes`)."""
        names = list(Axes.model_fields)
        groups: list[list[str]] = [list(g) for g in self.zip]
        grouped = {a for g in groups for a in g}
        groups += [[a] for a in names if a not in grouped]
        factors = [[dict(zip(g, vals)) for vals in zip(*(getattr(self.axes, a) for a in g))] for g in groups]
        return [{k: v for part in combo for k, v in part.items()} for combo in itertools.product(*factors)]

    def targets(self) -> dict[str, dict[str, float]]:
        """``{scene: {quantity: target standard error}}`` of the scenes that set any."""
        return {s: dict(o.targets) for s, o in self.scenes.items() if o is not None and o.targets}

    def n_points(self) -> int:
        """Parameter points of the sweep: the product of the axes, a zip group counting once."""
        zipped = {a for g in self.zip for a in g}
        n = 1
        for name in Axes.model_fields:
            if name not in zipped:
                n *= len(getattr(self.axes, name))
        for g in self.zip:
            n *= len(getattr(self.axes, g[0]))
        return n

    def realisations_for(self, L: int) -> int:
        return self.realisations[L] if isinstance(self.realisations, dict) else self.realisations


SCHEMA_FILE = "sweep.schema.json"
"""The sweep files' JSON Schema, shipped in the package (``pipeline/sweep.schema.json``); every
shipped sweep names it on its first line for YAML editors (``# yaml-language-server: $schema=``)."""


def sweep_schema() -> dict:
    """The JSON Schema (draft 2020-12) of a sweep file, generated from the :class:`Sweep` model:
    every key with its type, default, bounds and description.  ``python -m pipeline schema``
    prints it; the shipped copy (:data:`SCHEMA_FILE`) is checked against it by the tests."""
    return {"$schema": "https://json-schema.org/draft/2020-12/schema",
            "title": "qmodel-pipeline sweep file", **Sweep.model_json_schema(by_alias=True)}


def sweep_reference() -> str:
    """Every key of a sweep file as a Markdown page (``docs/sweep-keys.md``), generated from
    :func:`sweep_schema`: per section, each key's type, default, bounds and description."""
    schema = sweep_schema()
    defs = schema.get("$defs", {})

    def kind(node) -> str:
        if "$ref" in node:
            return f"section `{node['$ref'].rsplit('/', 1)[1]}`"
        if "enum" in node:
            return " \\| ".join(f"`{v}`" for v in node["enum"])
        if "const" in node:
            return f"`{node['const']}`"
        for union in ("anyOf", "oneOf"):
            if union in node:
                return " or ".join(kind(n) for n in node[union])
        if node.get("type") == "array":
            return f"list of {kind(node.get('items', {}))}" if node.get("items") else "list"
        if node.get("type") == "object" and "additionalProperties" in node and isinstance(node["additionalProperties"], dict):
            return f"mapping to {kind(node['additionalProperties'])}"
        return str(node.get("type", "any"))

    def bounds(node) -> str:
        words = {"minimum": ">=", "exclusiveMinimum": ">", "maximum": "<=", "exclusiveMaximum": "<",
                 "minLength": "length >=", "maxLength": "length <=", "pattern": "matches"}
        return ", ".join(f"{w} `{node[k]}`" for k, w in words.items() if k in node)

    def table(title: str, node: dict) -> list[str]:
        required = set(node.get("required", []))
        out = [f"## {title}", "", node.get("description", "").strip().replace("\n", " "), "",
               "| key | type | default | bounds | description |", "|---|---|---|---|---|"]
        for key, prop in node.get("properties", {}).items():
            default = "required" if key in required else f"`{prop['default']}`" if "default" in prop else ""
            desc = prop.get("description", "").replace("|", "\\|").replace("\n", " ")
            out.append(f"| `{key}` | {kind(prop)} | {default} | {bounds(prop)} | {desc} |")
        return out + [""]

    lines = ["# Sweep file keys", "",
             "Generated from the spec models by `pipeline.spec.sweep_reference()` (the same source as "
             "`python -m pipeline schema`, the JSON Schema `pipeline/sweep.schema.json`); "
             "`tests/test_spec.py` checks that this page matches them. Unknown keys are errors.", ""]
    lines += table("Top level", schema)
    for name, node in defs.items():
        lines += table(f"Section `{name}`", node)
    return "\n".join(lines).rstrip() + "\n"


def _field_names() -> set[str]:
    """Every key any section of a sweep file takes (field names and aliases of the spec models)."""
    names: set[str] = set()

    def walk(node):
        if isinstance(node, dict):
            names.update(node.get("properties", {}))
            for v in node.values():
                walk(v)
        elif isinstance(node, list):
            for v in node:
                walk(v)

    walk(Sweep.model_json_schema(by_alias=True))
    return names


def _unknown_key(e: dict) -> str:
    """One line for a key no section takes, with the nearest valid one (``alfa`` -> ``alpha``)."""
    import difflib

    key = str(e["loc"][-1])
    where = ".".join(str(x) for x in e["loc"][:-1] if not str(x).startswith(("function-", "tagged-union")))
    near = difflib.get_close_matches(key, sorted(_field_names()), n=1, cutoff=0.6)
    hint = f"; did you mean {near[0]!r}?" if near else ""
    return f"  {where + '.' if where else ''}{key}: unknown key {key!r}{hint}"


def _format_validation(path: str, err: ValidationError) -> str:
    errors = err.errors()
    unknown = [e for e in errors if e["type"] == "extra_forbidden"]
    known = _field_names()
    misspelt = [e for e in unknown if str(e["loc"][-1]) not in known]
    if misspelt:  # a misspelt key: one line each, not one per alternative of a union (q_dist had seven)
        lines = list(dict.fromkeys(_unknown_key(e) for e in misspelt))
        return f"{path}: invalid sweep file: " + "; ".join(line.strip() for line in lines)
    # keys valid somewhere, called unknown by the other alternatives of a union: left out where
    # another error says what is wrong (a bad value of the alternative meant)
    errors = [e for e in errors if e not in unknown] or errors
    lines = [f"{path}: invalid sweep file ({len(errors)} error(s))"]
    for e in errors:
        loc = ".".join(str(x) for x in e["loc"]) or "(top level)"
        val = e.get("input")
        shown = repr(val) if not isinstance(val, dict) else "{...}"
        if len(shown) > 80:
            shown = shown[:77] + "..."
        msg = e["msg"].removeprefix("Value error, ")
        lines.append(f"  {loc}: {msg} (got {shown})")
    return "\n".join(lines)


class _UniqueKeyLoader(yaml.SafeLoader):
    """Safe loader (no object construction) that also rejects duplicate keys."""


def _construct_mapping(loader, node, deep=False):
    keys = set()
    for k, _ in node.value:
        key = loader.construct_object(k, deep=deep)
        if key in keys:
            raise yaml.constructor.ConstructorError(
                None, None, f"duplicate key {key!r}", k.start_mark)
        keys.add(key)
    return yaml.SafeLoader.construct_mapping(loader, node, deep=deep)


_UniqueKeyLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)


def parse_sweep(data: Any, path: str = "<sweep>") -> Sweep:
    """Validate an already-parsed mapping."""
    if not isinstance(data, dict):
        raise SpecError(f"{path}: a sweep file must be a mapping of sections, got {type(data).__name__}")
    try:
        return Sweep.model_validate(data)
    except ValidationError as e:
        raise SpecError(_format_validation(path, e)) from None


def shipped_sweeps() -> dict[str, Path]:
    """The sweep files installed with the package (``pipeline/sweeps/*.yaml``), by name."""
    from importlib import resources

    folder = resources.files("pipeline") / "sweeps"
    return {f.name[:-5]: Path(str(f)) for f in folder.iterdir() if f.name.endswith(".yaml")}


def sweep_path(path: str | Path) -> Path:
    """``path`` itself if it exists; else, for a bare name (``smoke`` or ``smoke.yaml``), the
    shipped sweep file of that name; else ``path`` (whose reading then fails with its reason)."""
    p = Path(path)
    if p.exists() or p.is_symlink() or len(p.parts) != 1:
        return p
    name = p.name[:-5] if p.name.endswith(".yaml") else p.name
    return shipped_sweeps().get(name, p)


def load_sweep(path: str | Path) -> tuple[Sweep, str]:
    """Read and validate a sweep file; returns the model and the file's text (for provenance).
    A bare name (``"smoke"``) not found as a file names a shipped sweep (:func:`shipped_sweeps`)."""
    path = str(sweep_path(path))
    try:
        text = read_text_file(path, what="sweep file")
    except InputError as e:
        raise SpecError(str(e)) from None
    try:
        data = yaml.load(text, Loader=_UniqueKeyLoader)  # noqa: S506 - a SafeLoader subclass
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(e, "problem", None) or str(e)
        raise SpecError(f"{path}: YAML syntax error{where}: {problem}") from None
    except RecursionError:
        raise SpecError(f"{path}: YAML nested too deeply to be a sweep file") from None
    if _expanded_size(data) > MAX_NODES:
        raise SpecError(f"{path}: YAML aliases expand to more than {MAX_NODES} values; "
                        f"a sweep file is a page of settings") from None
    return parse_sweep(data, path), text


MAX_NODES = 100_000


def sweep_hash(sweep: "Sweep") -> str:
    """Hash of the validated sweep (defaults filled in; comments and layout of the file do not
    count): stored in the dataset, so that a report of ``X.yaml`` refuses a dataset made from
    another version of it."""
    import hashlib

    # a default ``keep`` leaves the hash of a file that does not name it as it was
    default_keep = sweep.keep == Keep()
    return hashlib.sha256(sweep.model_dump_json(exclude={"keep"} if default_keep else None).encode()).hexdigest()[:32]


def _expanded_size(data) -> int:
    """Number of values ``data`` has with every YAML alias expanded (counted without expanding:
    a "billion laughs" file is a few lines that alias lists of aliases)."""
    memo: dict[int, int] = {}

    def size(x) -> int:
        if not isinstance(x, (list, dict)):
            return 1
        if id(x) not in memo:
            memo[id(x)] = 0  # a recursive alias counts once
            items = list(x.items()) if isinstance(x, dict) else [(None, v) for v in x]
            memo[id(x)] = min(1 + sum(size(k) + size(v) for k, v in items), 10 * MAX_NODES)
        return memo[id(x)]

    try:
        return size(data)
    except RecursionError:
        return 10 * MAX_NODES


def q_dist_of(value) -> QDist | Noise:
    """The :class:`QDist` of an axis entry (a continuum entry: its :class:`Noise`)."""
    if isinstance(value, str):
        return QDist(value)
    if isinstance(value, ContinuumSpec):
        return value.to_noise()
    return value.to_qdist()


def q_dist_label(value) -> str:
    return q_dist_of(value).label


def boundary_label(value) -> str:
    """A boundary as the dataset labels it: ``absorbing``, or per axis where the axes differ
    (``absorbing+periodic``: a channel)."""
    return value if isinstance(value, str) else "+".join(value) if len(set(value)) > 1 else value[0]


@dataclass(frozen=True)
class SweepSource:
    """A validated sweep with the text it was read from (what a dataset stores) and its hash
    (:func:`sweep_hash`), made once by :func:`resolve_source` and handed on from there."""

    sweep: Sweep
    text: str
    hash: str


def resolve_source(spec) -> SweepSource:
    """The :class:`SweepSource` of ``spec``: a validated :class:`Sweep`, a mapping with a sweep
    file's content, the path (or shipped name, e.g. ``"smoke"``) of a sweep file, or a
    :class:`SweepSource` (returned as is).  Raises :class:`~pipeline.errors.SpecError` naming the
    field and value."""
    if isinstance(spec, SweepSource):
        return spec
    if isinstance(spec, Sweep):
        sweep, text = spec, yaml.safe_dump(spec.model_dump(mode="json", exclude_none=True), sort_keys=False)
    elif isinstance(spec, Mapping):
        sweep, text = parse_sweep(dict(spec), "<mapping>"), yaml.safe_dump(dict(spec), sort_keys=False)
    elif isinstance(spec, (str, Path)):
        sweep, text = load_sweep(spec)
    else:
        raise SpecError(f"spec: a path, a shipped sweep's name, a mapping or a Sweep, got {type(spec).__name__}")
    return SweepSource(sweep, text, sweep_hash(sweep))


def resolve_sweep(spec) -> tuple[Sweep, str]:
    """``(Sweep, YAML text)`` of ``spec`` (:func:`resolve_source`)."""
    source = resolve_source(spec)
    return source.sweep, source.text
