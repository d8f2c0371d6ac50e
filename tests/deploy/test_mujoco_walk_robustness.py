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

from deploy.mujoco_walker import MujocoWalker, Perturbation, Push, Segment
from robot_agent.params import ControllerParams, DcmCorrection, WalkingSettings

WALK = (Segment(0.0, 0.0, 0.0), Segment(1.0, 0.1, 0.0))
MPC_OPEN_LOOP = ControllerParams(walking=WalkingSettings(correction=DcmCorrection(gain=0.0)))
NO_FEEDBACK = ControllerParams(walking=WalkingSettings(correction=DcmCorrection(gain=0.0), compliance=0.0,
                                                       gyro_feedback=(0.0, 0.0)))


def walk(duration, params=None, pushes=(), perturbation=Perturbation()):
    walker = MujocoWalker(params=params, pushes=pushes, perturbation=perturbation)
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
    # The CoP leaves the sole's edge for a few ticks after the push: measured 0.86-0.97
    # across pushes and MPC variants (0.86-0.91 for the 10 N push to the left, which
    # the unblocked MPC met at 0.900), against 0.99+ in undisturbed walks.
    assert closed["cop_inside_fraction"] >= 0.85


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
