"""A study with [hbm] method = "multi_frequency": the torus branch, its NI sweeps compared point by
point, the figures, and the refusals of the schema."""
import pytest

from gearhbm.errors import ConfigError
from gearhbm.io import read_csv
from gearhbm.study.config import loads_study
from gearhbm.study.runner import run_study
from study_snippets import write

STUDY = """
[study]
name = "torus"

[model]
preset = "al-shyyab-kahraman-2005"

[hbm]
method = "multi_frequency"
harmonics = [4, 4]
time_points = [16, 16]
mesh_ratios = [1, 1.4142135623730951]

[continuation]
start = 1.3
stop = 1.6
ds = 0.02
ds_max = 0.05

[ni]
sweep = "up"
step = 0.1
transient_periods = 200

[figures]
kinds = ["rms"]
dpi = 40
"""
# The same study continued in kappa at Lambda = 0.8 ([ni] then needs its own Lambda range).
IN_LAMBDA = "start = 1.3\nstop = 1.6\nds = 0.02\nds_max = 0.05\n\n[ni]\n"
IN_KAPPA = 'parameter = "kappa"\nLambda = 0.8\nstart = 0.1\nstop = 0.3\nds = 0.02\nds_max = 0.05\n\n[ni]\nstart = 1.3\nstop = 1.6\n'


def test_a_multi_frequency_study_traces_the_torus_and_compares_it_with_ni(tmp_path):
    d = write(tmp_path / "s", STUDY)
    m = run_study(d, progress=False)
    assert m["status"] == "completed"
    assert m["stages"]["hbm"]["info"]["method"] == "multi_frequency"
    branch = read_csv(d / "results/branch.csv")
    assert min(branch["Lambda"]) == 1.3 and max(branch["Lambda"]) >= 1.6
    assert all(s == 1 for s in branch["stable"]) and max(branch["liouville_error"]) < 1e-6
    sweep = read_csv(d / "results/sweep_up.csv")
    assert list(sweep["Lambda"]) == [1.3, 1.4, 1.5, 1.6]
    assert all(p == 0 for p in sweep["period"]) and all(t == 1 for t in sweep["on_torus"])   # sqrt(2): a torus
    assert max(sweep["hb_max_rel_diff"]) < 1e-3          # HB from each NI record: the same motion
    assert all(s == 1 for s in sweep["hb_stable"])       # and stable, as NI, which settled on it
    assert (d / "figures/rms.png").stat().st_size > 0


@pytest.mark.parametrize("change, field", [
    (("method = \"multi_frequency\"\n", ""), "hbm.harmonics"),                       # a list needs the method
    (("harmonics = [4, 4]\ntime_points = [16, 16]", "harmonics = [4]\ntime_points = [16]"),
     "hbm.harmonics"),                                                              # two bases, one R
    (("time_points = [16, 16]", "time_points = [16, 8]"), "hbm.time_points"),       # Q_2 < 2 R_2 + 1
    (("mesh_ratios = [1, 1.4142135623730951]", "mesh_ratios = [1, 1.5]"), "hbm.mesh_ratios"),  # commensurate
    (("mesh_ratios = [1, 1.4142135623730951]", "mesh_ratios = [2, 1.4]"), "hbm.mesh_ratios"),  # n_1 != 1
    (("[figures]", "[[cases]]\nname = \"a\"\n\n[figures]"), "hbm.method"),          # single studies only
    ((IN_LAMBDA, IN_KAPPA.replace("kappa", "W12")), "continuation.parameter"),
    ((IN_LAMBDA, IN_KAPPA), "ni"),                                                 # NI sweeps are in Lambda
    ((IN_LAMBDA, IN_KAPPA.replace("stop = 0.3", "stop = 1.2").split("[ni]")[0] + "[xni]\n"),
     "continuation.stop"),                                                         # kappa 1.2: kappa(t) < 0
    (("time_points = [16, 16]", "time_points = [16, 16]\nlocked_harmonics = 40"),
     "hbm.locked_harmonics"),                                                      # sqrt(2): no common period
    (("time_points = [16, 16]", "time_points = [16, 16]\nlocked_time_points = 100"),
     "hbm.locked_time_points"),                                                    # Q without R
    (("time_points = [16, 16]", "time_points = [16, 16]\nlocked_harmonics = 40\nlocked_time_points = 60"),
     "hbm.locked_time_points"),                                                    # Q < 2 R + 1
    (("method = \"multi_frequency\"\nharmonics = [4, 4]\ntime_points = [16, 16]\nmesh_ratios = [1, 1.4142135623730951]",
      "locked_harmonics = 40"), "hbm.locked_harmonics"),                           # period-one studies
])
def test_bad_multi_frequency_studies_are_refused_naming_the_field(change, field):
    text = STUDY.replace(*change)
    if "[xni]" in text:                        # no [ni] at all
        text = text.split("[xni]")[0] + "[figures]" + text.split("[figures]")[1]
    with pytest.raises(ConfigError) as err:
        loads_study(text)
    assert err.value.field == field and len(str(err.value).splitlines()) == 1


def test_period_one_studies_keep_their_normalized_hbm_table():
    cfg = loads_study(STUDY.replace('method = "multi_frequency"\n', "").replace("[4, 4]", "4")
                      .replace("[16, 16]", "16").replace("mesh_ratios = [1, 1.4142135623730951]\n", ""))
    assert set(cfg.to_dict()["hbm"]) == {"harmonics", "time_points", "smoothing", "rms_harmonics", "period_multiple"}


def test_a_multi_frequency_branch_in_kappa_from_a_study_file(tmp_path):
    text = (STUDY.replace("start = 1.3\nstop = 1.6", 'parameter = "kappa"\nLambda = 0.8\nstart = 0.1\nstop = 0.3')
            .split("[ni]")[0] + "[stability]\nenabled = false\n[figures]\nkinds = [\"rms\"]\ndpi = 40\n")
    d = write(tmp_path / "k", text)
    m = run_study(d, progress=False)
    assert m["status"] == "completed"
    branch = read_csv(d / "results/branch.csv")
    assert min(branch["kappa"]) == 0.1 and max(branch["kappa"]) >= 0.3 and "Lambda" not in branch
    assert (d / "figures/rms.png").stat().st_size > 0
