"""Property-based hostile input: whatever a sweep file holds, validation either accepts it or
raises SpecError (never another exception), before anything is written."""

import math
from pathlib import Path

import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pipeline.spec import SpecError, load_sweep, parse_sweep
from tests.test_spec import BASE

FIELDS = [("axes", "L"), ("axes", "w0"), ("axes", "q_dist"), ("axes", "boundary"), ("axes", "lattice"),
          ("realisations",), ("seed",), ("depths", "max"), ("depths", "points"), ("window", "start"),
          ("window", "length"), ("histogram", "bins"), ("scenes",), ("name",), ("precision",), ("zip",)]

hostile = st.one_of(
    st.none(), st.booleans(), st.integers(-10**12, 10**12), st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from(["nan", "inf", "-inf", "../../etc", "", "!!python/object", "1e400", "dirichlet(-1)"]),
    st.text(max_size=20), st.lists(st.integers(-5, 10**7), max_size=4),
    st.dictionaries(st.text(max_size=5), st.integers(), max_size=3),
)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(field=st.sampled_from(FIELDS), value=hostile)
def test_any_single_field_value_is_accepted_or_refused_cleanly(field, value):
    d = yaml.safe_load(yaml.safe_dump(BASE))
    node = d
    for k in field[:-1]:
        node = node[k]
    node[field[-1]] = value
    try:
        s = parse_sweep(d, "hostile.yaml")
    except SpecError as e:
        msg = str(e)
        assert msg.startswith("hostile.yaml:")
        assert field[0] in msg or "(top level)" in msg
        return
    # accepted: then it really is a valid sweep
    for L in s.axes.L:
        assert L >= 3
    assert all(math.isfinite(w) and w > 0 for w in s.axes.w0)


@settings(max_examples=200, deadline=None)
@given(text=st.text(max_size=200))
def test_arbitrary_text_is_refused_with_a_spec_error(tmp_path_factory, text):
    """Any short text is not a sweep (required sections are missing): a SpecError naming the
    file, never another exception and never an accepted sweep."""
    f = Path(tmp_path_factory.mktemp("y")) / "x.yaml"
    f.write_text(text)
    try:
        load_sweep(f)
    except SpecError as e:
        assert str(e).startswith(str(f)), str(e)
    else:
        raise AssertionError(f"accepted as a sweep: {text!r}")


def test_huge_systems_are_refused_with_the_memory_estimate():
    d = yaml.safe_load(yaml.safe_dump(BASE))
    d["axes"]["lattice"] = ["box"]
    d["axes"]["L"] = [100_000]
    try:
        parse_sweep(d, "big.yaml")
    except SpecError as e:
        assert "GiB" in str(e) and "100000" in str(e)
    else:
        raise AssertionError("a 10^10-bead layer was accepted")
