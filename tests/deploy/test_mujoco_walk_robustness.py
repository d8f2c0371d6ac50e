"""Robustness of the MuJoCo walk (`deploy.mujoco_walker`): pushes on the torso while walking,
and a simulated robot whose masses differ from the controller's model. Each push is also
walked with the MPC open loop (DCM correction gain 0): the closed loop must survive at
least what the open loop survives.

The pushes last 0.1 s and start at 4.0 s, at the beginning of a single support (the walk
starts at 1.0 s); the robot then walks 4 s more, which is when it has settled back into
its gait."""

from __future__ import annotations

import pytest

from deploy.mujoco_walker import MujocoWalker, Perturbation, Push, Segment
from robot_agent.walking import DcmCorrection, WalkingSettings

WALK = (Segment(0.0, 0.0, 0.0), Segment(1.0, 0.1, 0.0))
OPEN_LOOP = WalkingSettings(correction=DcmCorrection(gain=0.0))


def walk(duration, settings=None, pushes=(), perturbation=Perturbation()):
    walker = MujocoWalker(settings=settings, pushes=pushes, perturbation=perturbation)
    walker.run(WALK, duration)
    return walker.summary()


@pytest.mark.parametrize("forward, left", [(0.0, 10.0), (0.0, -10.0), (15.0, 0.0), (-15.0, 0.0)],
                         ids=["10N-left", "10N-right", "15N-forward", "15N-backward"])
def test_a_push_while_walking_is_survived_closed_and_open_loop(forward, left):
    push = (Push(4.0, forward, left, 0.1),)
    closed = walk(8.0, pushes=push)
    open_loop = walk(8.0, OPEN_LOOP, pushes=push)
    assert not open_loop["fell"], open_loop["fall_reason"]
    assert not closed["fell"], closed["fall_reason"]
    assert not closed["feet_touched"]
    assert closed["footsteps"] >= 20  # it kept walking after the push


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
