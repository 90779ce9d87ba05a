"""Units of the stored variables: pint (and UDUNITS-style) strings over the model's own units.

The q-model measures depth in layers, positions in bead spacings and weights in the unit its grain
weight ``w0`` is given in; none of these is an SI unit, so they are defined in ``units.txt``
(shipped with the package) as base units of dimensions of their own:

- ``layer``: depth ``t`` (the paper's vertical coordinate),
- ``bead_spacing``: positions ``x`` and sizes ``L``,
- ``weight_unit``: weights ``w``, ``W``, ``w0`` (stored weights are absolute, not ``w / w0``).

Every ``units`` attribute a dataset carries parses with :func:`registry`, so
``ds.pint.quantify(unit_registry=pipeline.units.registry())`` (pint-xarray) gives quantities whose
dimensions check (``weight_variance`` is ``weight_unit**2``, ``v_scale * weight`` is dimensionless).
CF's standard-name table has no entry for any of these quantities (granular force chains are not
in it), so no variable carries ``standard_name``; and because UDUNITS knows none of the model's
units, the files do not claim the CF conventions (a CF checker rejects such units).
"""

from __future__ import annotations

from functools import lru_cache
from importlib import resources

DEPTH = "layer"
LENGTH = "bead_spacing"
WEIGHT = "weight_unit"
DIMENSIONLESS = "1"


def power(unit: str, n: int) -> str:
    """``unit`` to the ``n``-th power, as pint and UDUNITS write it (``weight_unit^2``)."""
    return unit if n == 1 else f"{unit}^{n}"


def definitions_path():
    """The shipped pint definitions (a :class:`importlib.resources` traversable)."""
    return resources.files("pipeline") / "units.txt"


@lru_cache(maxsize=1)
def registry():
    """A :class:`pint.UnitRegistry` with the model's units defined (one per process)."""
    import pint

    ureg = pint.UnitRegistry(force_ndarray_like=True)  # as pint-xarray needs
    with resources.as_file(definitions_path()) as path:
        ureg.load_definitions(str(path))
    return ureg
