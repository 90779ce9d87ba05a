"""The one table of output variables (pipeline.variables): each dataset variable's attributes are
its entry's, under the CF names that xarray's plots and netCDF readers look for."""

import pytest

from pipeline.variables import VARIABLES, attrs_for


@pytest.mark.parametrize("name", sorted(VARIABLES))
def test_the_attributes_of_a_variable_are_its_entrys(name):
    v = VARIABLES[name]
    a = attrs_for(name)
    assert a["long_name"] == v.long_name and a["units"] == v.units
    assert a.get("symbol", "") == v.symbol and a.get("description", "") == v.description
    assert set(a) == {"long_name", "units"} | ({"symbol"} if v.symbol else set()) | (
        {"description"} if v.description else set())


def test_the_table_has_symbols_and_descriptions_to_carry():
    assert any(v.symbol for v in VARIABLES.values()) and any(v.description for v in VARIABLES.values())
