"""Validation of sweep files: every error names the file, the field path and the value."""

from pathlib import Path

import pytest
import yaml

from pipeline.spec import SpecError, load_sweep, parse_sweep

BASE = yaml.safe_load((Path(__file__).parent / "data" / "tiny.yaml").read_text())


def with_(**changes):
    d = yaml.safe_load(yaml.safe_dump(BASE))
    for path, value in changes.items():
        keys = path.split("__")
        node = d
        for k in keys[:-1]:
            node = node[k]
        if value is None:
            node.pop(keys[-1])
        else:
            node[keys[-1]] = value
    return d


def test_the_shipped_sweeps_are_valid():
    for f in (Path(__file__).parents[1] / "sweeps").glob("*.yaml"):
        load_sweep(f)


@pytest.mark.parametrize("changes,fragment", [
    ({"axes__L": [8, 2]}, "axes.L: L must be >= 3, got 2"),
    ({"realisations": -5}, "realisations must be >= 1, got -5"),
    ({"axes__q_dist": [{"name": "dirichlet", "alpha": 0}]}, "alpha"),
    ({"axes__q_dist": [{"name": "dirichlet", "alpha": -1.0}]}, "alpha = -1.0"),
    ({"axes__lattice": [{"d": 1, "N": 4}]}, "no lattice has d = 1, N = 4"),
    ({"axes__boundary": ["reflecting"]}, "axes.boundary.0"),
    ({"scenes": {"fig9_unknown": {}}}, "scenes.fig9_unknown"),
    ({"colour": "blue"}, "colour: unknown key 'colour'"),
    ({"windw": {}}, "windw: unknown key 'windw'; did you mean 'window'?"),
    ({"axes__q_dist": [{"name": "dirichlet", "alfa": 3}]}, "axes.q_dist.0.alfa: unknown key 'alfa'; did you mean 'alpha'?"),
    ({"initial": "warm"}, "initial: Input should be 'auto', 'empty' or 'stationary_mean'"),
    ({"axes__w0": ["nan"]}, "axes.w0.0"),
    ({"axes__w0": [0.0]}, "w0 must be > 0"),
    ({"depths__max": "inf"}, "depths.max"),
    ({"name": "../escape"}, "name: String should match pattern"),
    ({"realisations": {8: 10}}, "realisations gives no count for L = [12]"),
    ({"axes__lattice": ["disk"], "axes__boundary": ["periodic"]}, "absorbing wall only"),
    ({"axes__lattice": ["hcp"], "axes__q_dist": [{"model": "continuum", "noise": "white", "sigma": 0.1}]},
     "no grid for lattice hcp"),
    ({"axes__lattice": [{"d": 3, "N": 8}], "axes__q_dist": [{"model": "continuum", "noise": "white", "sigma": 0.1}]},
     "no grid for lattice box3"),
    ({"axes__lattice": [{"d": 3, "N": 4}]}, "no lattice has d = 3, N = 4"),
    ({"axes__lattice": [{"d": 5, "N": 32}]}, "axes.lattice.0"),
    ({"seed": "abc"}, "seed"),
    ({"scenes": {}}, "scenes"),
    ({"zip": [["L", "w0"]]}, "different lengths"),
    ({"axes__L": [8, 12, 8]}, "axes.L: values repeat"),
    ({"axes__lattice": ["chain", "chain"], "axes__L": [8, 8], "zip": [["lattice", "L"]]},
     "repeats the combination ('chain', 8)"),
    ({"axes__lattice": ["chain", "box"], "axes__boundary": [["periodic", "absorbing"], "absorbing"],
      "zip": [["lattice", "boundary"]]}, "has 2 entries but lattice chain has d = 1"),
    ({"axes__q_dist": [{"model": "continuum", "noise": "ou", "sigma": 1.0}]}, "t_c is required for ou"),
    ({"axes__q_dist": [{"model": "continuum", "noise": "white", "sigma": 1.0, "step": 0.5}]},
     "integrated exactly"),
    ({"axes__q_dist": [{"model": "continuum", "noise": "pink", "sigma": 1.0}]}, "axes.q_dist.0"),
    ({"axes__q_dist": [{"model": "continuum", "noise": "white", "sigma": 0.0}]}, "sigma must be"),
])
def test_invalid_specs_are_refused_with_the_field_and_value(changes, fragment):
    with pytest.raises(SpecError) as e:
        parse_sweep(with_(**changes), "spec.yaml")
    msg = str(e.value)
    assert msg.startswith("spec.yaml: invalid sweep file")
    assert fragment in msg, msg


def test_yaml_syntax_error_gives_line_and_column(tmp_path):
    f = tmp_path / "bad.yaml"
    f.write_text("name: x\naxes: [1, 2\nseed: 3\n")
    with pytest.raises(SpecError, match=r"bad.yaml: YAML syntax error at line \d+, column \d+"):
        load_sweep(f)


def test_python_object_tags_are_refused(tmp_path):
    f = tmp_path / "evil.yaml"
    f.write_text("name: !!python/object/apply:os.system ['echo pwned']\n")
    with pytest.raises(SpecError, match="YAML syntax error"):
        load_sweep(f)


def test_duplicate_keys_are_refused(tmp_path):
    f = tmp_path / "dup.yaml"
    f.write_text("name: a\nname: b\n")
    with pytest.raises(SpecError, match="duplicate key 'name'"):
        load_sweep(f)


def test_missing_file():
    with pytest.raises(SpecError, match="cannot read sweep file"):
        load_sweep("/nonexistent/sweep.yaml")


def test_q_dist_labels_are_accepted_and_a_bare_parameterised_name_is_refused():
    from pipeline.spec import q_dist_of

    s = parse_sweep(with_(axes__q_dist=["uniform", "weak(0.2)", {"name": "two_valued", "p": 0.8}, "dirichlet(3)"]))
    assert [q_dist_of(q).label for q in s.axes.q_dist] == ["uniform", "weak(0.2)", "two_valued(0.8)", "dirichlet(3)"]
    for bad, fragment in ((["weak"], "'weak' needs its epsilon"), (["dirichlet"], "'dirichlet' needs its alpha"),
                          (["weak(2)"], "epsilon in \\(0, 1\\), got epsilon = 2.0"),
                          (["two_valued(x)"], "two_valued\\(x\\)"),
                          ([{"name": "weak", "alpha": 0.3}], "takes epsilon, not alpha")):
        with pytest.raises(SpecError, match=fragment):
            parse_sweep(with_(axes__q_dist=bad))


def test_a_lattice_by_dimension_and_neighbours():
    """``{d: 2, N: 3}`` is the close-packed hcp lattice, ``{d: 2, N: 4}`` the box, with its disk
    by geometry; ``{d: 3, N: 8}`` and ``{d: 4, N: 16}`` the hypercubic silos box3 and box4."""
    for spec, name in (({"d": 2, "N": 3}, "hcp"), ({"d": 2, "N": 4}, "box"),
                       ({"d": 2, "N": 4, "geometry": "disk"}, "disk"), ({"d": 1, "N": 3}, "chain3"),
                       ({"d": 3, "N": 8}, "box3"), ({"d": 4, "N": 16}, "box4")):
        assert parse_sweep(with_(axes__lattice=[spec], axes__boundary=["absorbing"])).axes.lattice == [name]


def test_a_zip_group_may_repeat_a_value_paired_with_another():
    """Families of different sizes in one sweep: lattice and L zipped, each L repeated across
    lattices (and the realisations mapping has one count per L)."""
    from pipeline.plan import expand_points

    s = parse_sweep(with_(axes__lattice=["chain", "chain", "box"], axes__L=[8, 12, 8], axes__boundary=["absorbing"],
                          zip=[["lattice", "L"]], realisations={8: 32, 12: 32}))
    assert [(p.lattice, p.L) for p in expand_points(s)] == [("chain", 8), ("chain", 12), ("box", 8)]
    # zipped with the boundary, a channel's two entries pair with the box only
    s = parse_sweep(with_(axes__lattice=["chain", "box"], axes__L=[8, 8], zip=[["lattice", "L", "boundary"]],
                          axes__boundary=["absorbing", ["periodic", "absorbing"]], realisations={8: 32, 12: 32}))
    assert [(p.lattice, p.boundary) for p in expand_points(s)] == [("chain", ("absorbing",)),
                                                                   ("box", ("periodic", "absorbing"))]


def test_the_shipped_schema_is_the_models_and_every_shipped_sweep_validates_against_it():
    """``pipeline/sweep.schema.json`` (what ``python -m pipeline schema`` prints, from the pydantic
    models) validates every shipped sweep with jsonschema, and refuses a misspelt key; each shipped
    sweep names it for YAML editors on its first line."""
    import json

    import jsonschema

    from pipeline.spec import SCHEMA_FILE, shipped_sweeps, sweep_schema

    root = Path(__file__).parents[1] / "pipeline"
    shipped = json.loads((root / SCHEMA_FILE).read_text())
    assert shipped == sweep_schema(), "regenerate it: python -m pipeline schema --out pipeline/sweep.schema.json"
    validator = jsonschema.Draft202012Validator(shipped)
    for name, f in shipped_sweeps().items():
        text = f.read_text()
        assert text.startswith(f"# yaml-language-server: $schema=../{SCHEMA_FILE}\n"), name
        errors = list(validator.iter_errors(yaml.safe_load(text)))
        assert not errors, (name, [e.message for e in errors[:3]])
    bad = with_(windw={"start": "auto"})
    assert any("windw" in e.message for e in validator.iter_errors(bad))
    typo = with_(axes__q_dist=[{"name": "dirichlet", "alfa": 3}])
    assert list(validator.iter_errors(typo))
    assert "description" in shipped["properties"]["seed"] or "default" in shipped["properties"]["seed"]


def test_the_schema_command_prints_the_schema(capsys):
    import json

    from pipeline.cli import main
    from pipeline.spec import sweep_schema

    assert main(["schema"]) == 0
    assert json.loads(capsys.readouterr().out) == sweep_schema()


def test_the_key_reference_page_is_generated_from_the_models():
    """``docs/sweep-keys.md`` lists every key of every section with its type, default, bounds and
    description, as the models say today (regenerate: python -m pipeline schema --format markdown
    --out docs/sweep-keys.md)."""
    from pipeline.spec import sweep_reference, sweep_schema

    page = (Path(__file__).parents[1] / "docs" / "sweep-keys.md").read_text()
    assert page == sweep_reference()
    schema = sweep_schema()
    for node in [schema, *schema["$defs"].values()]:
        for key in node.get("properties", {}):
            assert f"| `{key}` |" in page, key
