"""Hostile sweep files through the real command (issue: reliability): each is refused with exit
status 2, a message naming the file (and the field or line), and nothing written."""

import pytest
import yaml

from pipeline.cli.sweep import sweep_command
from pipeline.errors import ExitStatus
from tests.test_spec import BASE

TEXT = yaml.safe_dump(BASE)


def _with(**changes):
    d = yaml.safe_load(TEXT)
    for path, value in changes.items():
        node = d
        keys = path.split("__")
        for k in keys[:-1]:
            node = node[k]
        node[keys[-1]] = value
    return yaml.safe_dump(d)


HOSTILE = {
    "yaml_syntax": (TEXT.replace("realisations: 70", "realisations: [70"), "line"),
    "object_tag": (TEXT.replace("name: tiny", "name: !!python/object/apply:os.system ['touch pwned']"),
                   "python/object"),
    "wrong_type": (_with(realisations="many"), "realisations"),
    "unknown_key": (_with(colour="blue"), "colour"),
    "unknown_scene": (_with(scenes={"fig7_spectrum": {}}), "fig7_spectrum"),
    "empty_axis": (_with(axes__L=[]), "axes.L"),
    "huge_axis": (_with(axes__L=list(range(3, 20_003))), "parameter points"),
    "nan_string": (_with(axes__w0=["NaN"]), "axes.w0"),
    "inf_string": (_with(depths__max="inf"), "depths.max"),
    "absurd_size": (_with(axes__L=[10**9]), "GiB"),
    "negative": (_with(realisations=-3), "-3"),
    "escaping_name": (_with(name="../../outside"), "name"),
    "not_a_mapping": ("- just\n- a list\n", "mapping"),
    "empty_file": ("", "mapping"),
}


@pytest.mark.parametrize("case", sorted(HOSTILE))
def test_hostile_sweep_files_exit_2_and_write_nothing(tmp_path, capsys, case):
    text, fragment = HOSTILE[case]
    f = tmp_path / "hostile.yaml"
    f.write_text(text)
    out = tmp_path / "out"
    assert sweep_command(str(f), out=str(out), report=True, report_dir=str(tmp_path / "rep"),
                         progress=False) == ExitStatus.INVALID
    err = capsys.readouterr().err
    assert str(f) in err and fragment in err, err
    assert not out.exists() and not (tmp_path / "rep").exists()
    assert not (tmp_path.parent / "outside").exists()
