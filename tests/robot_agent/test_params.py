import math

import pytest

from robot_agent.params import ControllerParams, ParamsError


def test_defaults_are_the_papers_section_v():
    p = ControllerParams()
    assert (p.velocity.v_bar, p.velocity.k) == (0.1, 0.2)
    assert (p.footsteps.k_obs, p.footsteps.theta_max) == (0.05, math.pi / 16)
    m = p.mpc
    assert (m.k_vel_x, m.k_vel_y, m.delta, m.horizon) == (10.0, 10.0, 0.01, 0.6)
    assert (m.single_support, m.double_support) == (0.2, 0.1)
    assert (m.zmp_box_x, m.zmp_box_y, m.step_width, m.footstep_box_x, m.footstep_box_y) == (0.02, 0.02, 0.125, 0.05, 0.025)
    assert (m.n_samples, m.n_footsteps) == (60, 2)


def test_toml_overrides_only_what_it_names(tmp_path):
    path = tmp_path / "p.toml"
    path.write_text('[velocity]\nv_bar = 0.08\n[mpc]\ntail = "anticipative"\nhorizon = 0.9\n')
    p = ControllerParams.from_toml(path)
    assert p.velocity.v_bar == 0.08 and p.mpc.tail == "anticipative" and p.mpc.horizon == 0.9
    assert p.velocity.k == 0.2 and p.mpc.n_footsteps == 3


@pytest.mark.parametrize(
    "text, field",
    [
        ("[velocity]\nvbar = 0.1\n", "velocity.vbar"),
        ("[gait]\nx = 1\n", "[gait]"),
        ('[mpc]\ntail = "forever"\n', "mpc.tail"),
        ('[mpc]\nhorizon = "long"\n', "mpc.horizon"),
        ("[mpc]\nhorizon = 0.605\n", "mpc.horizon"),
        ("[velocity]\nk = -1.0\n", "velocity.k"),
        ("[mpc]\nfootstep_box_halved = 1\n", "mpc.footstep_box_halved"),
        ("[mpc]\nhorizon = nan\n", "mpc.horizon"),
        ("velocity = 3\n", "[velocity]"),
        ("[mpc\n", "not valid TOML"),
    ],
)
def test_bad_files_name_the_field(tmp_path, text, field):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ParamsError) as err:
        ControllerParams.from_toml(path)
    assert field in str(err.value)


def test_missing_file_is_a_params_error(tmp_path):
    with pytest.raises(ParamsError, match="cannot read"):
        ControllerParams.from_toml(tmp_path / "absent.toml")
