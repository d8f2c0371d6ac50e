import math
from pathlib import Path

import numpy as np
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


# --- the walking controller's settings, from the same file --------------------------------

WALKING_FILE = """
[mpc]
delta = 0.01
[walking]
sole_offset = 0.02
gyro_feedback = [0.04, 0.0]
swing_clearance = 0.002
[walking.correction]
gain = 0.0
deadband = [0.05, 0.03]
[walking.kinematics]
gain = 40.0
substeps = 2
[walking.kinematics.weights]
com = 50.0
[walking.kinematics.limits]
speed_fraction = 0.5
[walking.estimator]
tilt_time_constant = 0.25
contact_force = 4
"""


def test_every_walking_section_is_read_from_the_file(tmp_path):
    path = tmp_path / "controller.toml"
    path.write_text(WALKING_FILE)
    w = ControllerParams.from_toml(path).walking
    assert (w.sole_offset, w.gyro_feedback, w.swing_clearance) == (0.02, (0.04, 0.0), 0.002)
    assert (w.correction.gain, w.correction.deadband) == (0.0, (0.05, 0.03))
    assert w.correction.bias_time_constant == 2.0  # not named: its default
    assert (w.kinematics.gain, w.kinematics.substeps, w.kinematics.damping) == (40.0, 2, 1e-3)
    assert (w.kinematics.weights.com, w.kinematics.weights.support_foot) == (50.0, 1000.0)
    assert w.kinematics.limits.speed_fraction == 0.5
    assert (w.estimator.tilt_time_constant, w.estimator.contact_force) == (0.25, 4.0)
    # The walking controller's estimator does not detect the support itself (the timeline
    # announces it), unless a file says so.
    assert w.estimator.detect_support is False
    assert ControllerParams().walking.estimator.detect_support is False
    inline = ControllerParams.from_mapping({"walking": {"estimator": {"detect_support": True}}})
    assert inline.walking.estimator.detect_support is True


def test_the_overrides_reach_the_walking_controller_and_the_agents_controller(tmp_path):
    from messages.body import Proprioception
    from messages.robot import FSR_NAMES, N_JOINTS
    from robot_agent.joint_level import JointLevelController
    from robot_agent.walking import WalkingController

    path = tmp_path / "controller.toml"
    path.write_text(WALKING_FILE.replace("delta = 0.01", "delta = 0.02\nhorizon = 0.6\nzmp_block = 0.1\n"
                                         "single_support = 0.2\ndouble_support = 0.2\nstart_double_support = 0.4"))
    params = ControllerParams.from_toml(path)
    first = Proprioception(robot="red", tick=0, time=0.0, joint_position=np.zeros(N_JOINTS),
                           joint_velocity=np.zeros(N_JOINTS), torso_angles=np.zeros(2),
                           accelerometer=np.array([0.0, 0.0, 9.81]), gyroscope=np.zeros(3),
                           foot_force=np.zeros(len(FSR_NAMES)))
    for controller in (WalkingController(params), JointLevelController(params, "evader", first).controller):
        assert controller.settings is params.walking and controller.role in ("pursuer", "evader")
        assert controller.settings.correction.gain == 0.0
        assert controller.kinematics.settings.gain == 40.0 and controller.kinematics.settings.substeps == 2
        assert controller.kinematics.settings.weights.com == 50.0
        assert controller.estimator.settings.tilt_time_constant == 0.25
        # The time steps follow the control period: there is no second one to set.
        assert controller.kinematics.dt == controller.estimator.dt == 0.02
        speed = controller.kinematics.limits.speed
        assert np.allclose(speed, 0.5 * controller.robot.speed)


@pytest.mark.parametrize(
    "text, message",
    [
        ("[walking]\nsole_offst = 0.02\n", "walking.sole_offst: unknown parameter"),
        ("[walking.correction]\ngainn = 0.1\n", "walking.correction.gainn: unknown parameter"),
        ("[walking.kinematics]\ndt = 0.01\n", "walking.kinematics.dt: unknown parameter"),
        ("[walking.kinematics.weights]\nfoot = 1.0\n", "walking.kinematics.weights.foot: unknown parameter"),
        ("[walking.kinematics.limits]\nspeed = 1.0\n", "walking.kinematics.limits.speed: unknown parameter"),
        ("[walking.estimator]\ndt = 0.01\n", "walking.estimator.dt: unknown parameter"),
        ("[walking.gait]\nx = 1\n", "walking.gait: unknown parameter"),
        ('[walking]\ncompliance = "on"\n', "walking.compliance: expected a number"),
        ("[walking]\ngyro_feedback = 0.05\n", "walking.gyro_feedback: expected an array of 2"),
        ("[walking]\ngyro_feedback = [0.05, 0.03, 0.0]\n", "walking.gyro_feedback: expected an array of 2"),
        ('[walking.correction]\ndeadband = [0.06, "wide"]\n', "walking.correction.deadband[1]: expected a number"),
        ("[walking.kinematics]\nsubsteps = 1.5\n", "walking.kinematics.substeps: expected an integer"),
        ("[walking.kinematics.weights]\ncom = true\n", "walking.kinematics.weights.com: expected a number"),
        ('[walking.kinematics.limits]\nspeed_fraction = "all"\n', "walking.kinematics.limits.speed_fraction: expected"),
        ("[walking.estimator]\ndetect_support = 1\n", "walking.estimator.detect_support: expected true or false"),
        ("walking = 3\n", "[walking] must be a table"),
        ("[walking]\ncorrection = 0.1\n", "[walking.correction] must be a table"),
        ("[walking]\nswing_lead = 2.0\n", "walking.swing_lead: must be in [0, 1]"),
        ("[walking]\nsole_offset = 0.2\n", "walking.sole_offset: must lie on the sole"),
        ("[walking]\ngyro_feedback = [0.05, -0.01]\n", "walking.gyro_feedback: must be two gains >= 0"),
        ("[walking.correction]\ngain = 1.5\n", "walking.correction.gain: must be in [0, 1]"),
        ("[walking.correction]\ndeadband = [0.06, 0.0]\n", "walking.correction.deadband: must be two lengths > 0"),
        ("[walking.kinematics]\ndamping = 0.0\n", "walking.kinematics.damping: must be > 0"),
        ("[walking.kinematics]\ngain = 200.0\n", "walking.kinematics.gain: gain * mpc.delta / substeps must be <= 1"),
        ("[walking.kinematics.weights]\nposture = -1.0\n", "walking.kinematics.weights.posture: must be finite"),
        ("[walking.kinematics.limits]\nspeed_fraction = 1.5\n", "walking.kinematics.limits.speed_fraction: must be in"),
        ("[walking.estimator]\nswitch_fraction = 0.5\n", "walking.estimator.switch_fraction: must be in (0.5, 1]"),
        ("[walking.estimator]\ncom_noise = 0\n", "walking.estimator.com_noise: must be > 0"),
    ],
)
def test_bad_walking_settings_name_the_file_and_the_field(tmp_path, text, message):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ParamsError) as err:
        ControllerParams.from_toml(path)
    assert str(err.value).startswith(f"{path}: ") and message in str(err.value), str(err.value)


def test_the_kinematic_gain_is_checked_against_the_control_period():
    # Allowed at 10 ms (K·δ = 0.8), not at 25 ms (K·δ = 2): the same gain, another period.
    fast = {"walking": {"kinematics": {"gain": 80.0}}}
    assert ControllerParams.from_mapping(fast).walking.kinematics.gain == 80.0
    slow = {"mpc": {"delta": 0.025, "horizon": 0.6, "single_support": 0.2, "double_support": 0.1,
                    "start_double_support": 0.3, "zmp_block": 0.025}, **fast}
    with pytest.raises(ParamsError, match="walking.kinematics.gain"):
        ControllerParams.from_mapping(slow, "slow.toml")
    # The same in code: a setting made by hand is checked as it is made.
    from robot_agent.params import DcmCorrection
    with pytest.raises(ParamsError, match=r"walking.correction.gain: must be in \[0, 1\]"):
        DcmCorrection(gain=-0.1)


def test_reading_the_parameters_needs_neither_pinocchio_nor_mujoco():
    """A robot that runs only the unicycle or lip layers checks a parameter file without the
    packages the walking controller itself needs."""
    import subprocess
    import sys

    probe = ("import sys; from robot_agent.params import ControllerParams; "
             "ControllerParams.from_mapping({'walking': {'correction': {'gain': 0.1}}}); "
             "print(sorted(m for m in ('pinocchio', 'mujoco', 'osqp') if m in sys.modules))")
    repo = Path(__file__).resolve().parents[2]
    done = subprocess.run([sys.executable, "-c", probe], cwd=repo, capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "[]"


def test_at_the_papers_10_ms_the_period_changes_nothing():
    params = ControllerParams()
    assert params.at_period(0.01) == params


def test_at_a_naos_12_ms_the_gait_is_whole_blocks_of_whole_ticks():
    params = ControllerParams().with_overrides({"walking": {"actuation_delay": 1}}).at_period(0.012)
    mp = params.mpc
    assert mp.delta == 0.012 and mp.block_samples == 4
    assert [mp.ticks(t) for t in (mp.single_support, mp.double_support, mp.start_double_support)] == [16, 8, 24]
    assert mp.step_duration == pytest.approx(0.288) and mp.horizon == pytest.approx(0.624)
    assert mp.n_samples == 52 and mp.n_footsteps == 3  # at least the 0.6 s asked for
    assert params.walking.actuation_delay == 1 and params.velocity == ControllerParams().velocity
    # Rounded to blocks: a longer block and support give whole blocks of the new period.
    slow = ControllerParams.from_mapping({"mpc": {"zmp_block": 0.1, "single_support": 0.4,
                                                  "double_support": 0.2, "start_double_support": 0.4,
                                                  "horizon": 1.2}}).at_period(0.012)
    assert slow.mpc.block_samples == 8 and slow.mpc.ticks(slow.mpc.single_support) == 32
    assert slow.mpc.ticks(slow.mpc.double_support) == 16 and slow.mpc.n_samples == 104  # 13 blocks ≥ 1.2 s


@pytest.mark.parametrize("period", [0.0, -0.01, math.nan, math.inf])
def test_a_bad_period_is_refused_naming_it(period):
    with pytest.raises(ParamsError, match="control period: must be a number > 0"):
        ControllerParams().at_period(period)


def test_the_actuation_delay_is_read_from_the_file_and_checked(tmp_path):
    path = tmp_path / "lola.toml"
    path.write_text("[walking]\nactuation_delay = 1\ntilt_feedback = [-0.3, 0.1]\n")
    params = ControllerParams.from_toml(path)
    assert params.walking.actuation_delay == 1 and params.walking.tilt_feedback == (-0.3, 0.1)
    assert ControllerParams().walking.actuation_delay == 0  # the world's bodies apply at once
    assert params.with_actuation_delay(0).walking.actuation_delay == 0
    for text, message in [("actuation_delay = 1.0", "walking.actuation_delay: expected an integer"),
                          ("actuation_delay = -1", "walking.actuation_delay: must be a whole number of ticks"),
                          ("actuation_delay = 6", "walking.actuation_delay: must be a whole number of ticks in [0, 5]"),
                          ("tilt_feedback = [0.1]", "walking.tilt_feedback: expected an array of 2")]:
        path.write_text(f"[walking]\n{text}\n")
        with pytest.raises(ParamsError) as err:
            ControllerParams.from_toml(path)
        assert str(err.value).startswith(f"{path}: ") and message in str(err.value), str(err.value)
    short = {"mpc": {"horizon": 0.05, "zmp_block": 0.01}, "walking": {"actuation_delay": 5}}
    with pytest.raises(ParamsError, match="walking.actuation_delay: must be shorter than the MPC's horizon"):
        ControllerParams.from_mapping(short)
