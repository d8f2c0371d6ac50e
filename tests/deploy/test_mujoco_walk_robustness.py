"""Robustness of the MuJoCo walk (`deploy.mujoco_walker`): pushes on the torso while walking,
and a simulated robot whose masses differ from the controller's model.

Each push is walked three ways: the default controller (proprioceptive feedback into the MPC
through the DCM correction, and into the joint targets through servo sag compensation and
gyro damping), with the MPC open loop (DCM gain 0), and with no proprioceptive feedback at
all. All must survive, and the closed loops must walk at least as well as the open ones.

The pushes last 0.1 s and start at 4.0 s, at the beginning of a single support (the walk
starts at 1.0 s); the robot then walks 4 s more, which is when it has settled back into
its gait."""

from __future__ import annotations

import pytest

from deploy.mujoco_walker import MujocoWalker, Perturbation, Push, Segment, single_robot_scenario
from robot_agent.params import ControllerParams, DcmCorrection, WalkingSettings

WALK = (Segment(0.0, 0.0, 0.0), Segment(1.0, 0.1, 0.0))
MPC_OPEN_LOOP = ControllerParams(walking=WalkingSettings(correction=DcmCorrection(gain=0.0)))
NO_FEEDBACK = ControllerParams(walking=WalkingSettings(correction=DcmCorrection(gain=0.0), compliance=0.0,
                                                       gyro_feedback=(0.0, 0.0), tilt_feedback=(0.0, 0.0)))


def walk(duration, params=None, pushes=(), perturbation=Perturbation(), period=0.01, delay=0):
    params = (params or ControllerParams()).with_actuation_delay(delay)
    walker = MujocoWalker(single_robot_scenario(control_period_s=period), params=params, pushes=pushes,
                          perturbation=perturbation, actuation_delay=delay)
    walker.run(WALK, duration)
    return walker.summary()


@pytest.mark.parametrize("forward, left", [(0.0, 10.0), (0.0, -10.0), (15.0, 0.0), (-15.0, 0.0)],
                         ids=["10N-left", "10N-right", "15N-forward", "15N-backward"])
def test_a_push_while_walking_is_survived_closed_and_open_loop(forward, left):
    push = (Push(4.0, forward, left, 0.1),)
    closed = walk(8.0, pushes=push)
    mpc_open = walk(8.0, MPC_OPEN_LOOP, pushes=push)
    no_feedback = walk(8.0, NO_FEEDBACK, pushes=push)
    for summary in (closed, mpc_open, no_feedback):
        assert not summary["fell"], summary["fall_reason"]
    assert not closed["feet_touched"]
    assert closed["footsteps"] >= 20  # it kept walking after the push
    # How well it walked through it: the CoP off the sole's edges (tipping) in single support.
    assert closed["cop_inside_fraction"] >= mpc_open["cop_inside_fraction"] - 0.01
    assert closed["cop_inside_fraction"] >= no_feedback["cop_inside_fraction"]
    # The CoP leaves the sole's edge for a few ticks after the push, against 0.99+ in
    # undisturbed walks.
    assert closed["cop_inside_fraction"] >= 0.85


PUSHES = [(0.0, 10.0), (0.0, -10.0), (15.0, 0.0), (-15.0, 0.0)]
PUSH_IDS = ["10N-left", "10N-right", "15N-forward", "15N-backward"]


@pytest.mark.parametrize("period", [0.01, 0.012], ids=["10ms", "12ms"])
@pytest.mark.parametrize("forward, left", PUSHES, ids=PUSH_IDS)
def test_a_push_is_survived_by_a_body_one_tick_late(forward, left, period):
    """The body applies each command a tick late, as LoLA does, and the controller knows it
    (`walking.actuation_delay` = 1). The side pushes are recovered as without the delay;
    the 15 N forward push at 10 ms is the weakest case (the CoP inside 0.82 of single
    support)."""
    summary = walk(8.0, pushes=(Push(4.0, forward, left, 0.1),), period=period, delay=1)
    assert not summary["fell"], summary["fall_reason"]
    assert not summary["feet_touched"] and summary["footsteps"] >= 20
    assert summary["cop_inside_fraction"] >= (0.86 if left else 0.8)


@pytest.mark.parametrize("perturbation", [
    Perturbation(torso_com=(0.02, 0.0, 0.0), mass_scale=1.1),
    Perturbation(torso_com=(-0.02, 0.0, 0.0), mass_scale=0.9),
    Perturbation(torso_com=(0.0, 0.02, 0.0), mass_noise=0.1, seed=3),
], ids=["torso+2cm-x_masses+10%", "torso-2cm-x_masses-10%", "torso+2cm-y_masses±10%"])
def test_a_robot_unlike_its_model_still_walks(perturbation, request):
    duration = 61.0 if "x_masses" in request.node.callspec.id else 31.0
    summary = walk(duration, perturbation=perturbation)
    assert not summary["fell"], summary["fall_reason"]
    assert not summary["feet_touched"]
    assert summary["distance_m"] > 0.07 * (duration - 1.0)
    assert summary["cop_inside_fraction"] >= 0.9
