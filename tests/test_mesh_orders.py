"""Real tooth counts handled honestly (issue 11 item 4): a basis without the first harmonic of a
mesh frequency is refused before computing, naming the R it needs; one short of the third harmonic
is accepted with a warning."""
import pytest

from gearhbm.errors import ConfigError
from gearhbm.model.parameter_sets import load_parameter_set
from gearhbm.study.config import loads_study
from study_snippets import TWO_MESH_MODEL


def study(ratio: str, harmonics: int, time_points: int = 512) -> str:
    return TWO_MESH_MODEL + f"""mesh_ratio = {ratio}

[hbm]
harmonics = {harmonics}
time_points = {time_points}

[continuation]
start = 0.5
stop = 1.5
"""


def test_the_mesh_orders_of_the_basis():
    p = load_parameter_set("al-shyyab-kahraman-2005").replace(mesh_ratio="37/23")
    assert p.common_denominator == 23 and p.mesh_orders() == {0: 23, 1: 37}
    assert p.mesh_orders(period_multiple=2) == {0: 46, 1: 74}


def test_37_over_23_at_R_3_is_refused_naming_the_R_it_needs():
    with pytest.raises(ConfigError) as err:
        loads_study(study("[37, 23]", 3))
    e = err.value
    assert e.field == "hbm.harmonics" and ">= 37" in str(e) and "R >= 111" in str(e)
    assert "multi_frequency" in str(e)                  # the method for a tiny common fundamental
    assert len(str(e).splitlines()) == 1


def test_a_basis_short_of_third_harmonics_is_accepted_with_a_warning():
    cfg = loads_study(study("[37, 23]", 40, 1024))
    (warning,) = cfg.basis_warnings()
    assert "mesh(es) 1, 2" in warning and "R >= 111" in warning
    assert loads_study(study("[37, 23]", 111, 1024)).basis_warnings() == []
    assert loads_study(study("1", 3)).basis_warnings() == []            # the paper's n = 1 at R = 3
    assert loads_study(study("1", 2, 64)).basis_warnings() == []        # R = 2 on the mesh frequency: a choice
    (w2,) = loads_study(study("2", 3)).basis_warnings()                 # Fig. 10's n = 2 at R = 3
    assert "mesh(es) 2" in w2 and "R >= 6" in w2


def test_the_warning_reaches_stderr_and_the_manifest(tmp_path, capsys):
    from gearhbm.study.runner import run_study
    from study_snippets import write
    text = study("2", 3).replace("start = 0.5\nstop = 1.5", "start = 0.5\nstop = 0.6") + "\n[stability]\nenabled = false\n"
    d = write(tmp_path / "s", text + "\n[figures]\nenabled = false\n")
    m = run_study(d, progress=False)
    assert m["warnings"] and "mesh(es) 2" in m["warnings"][0]
    assert "gearhbm: warning: hbm.harmonics = 3 holds fewer than three harmonics" in capsys.readouterr().err
