"""The swing foot's reference read ahead for a body that applies its commands late
(`GaitGenerator.swing_ahead`): `lead` ticks ahead it is the reference the gait gives that
many ticks later, across lift-off (double → single support) and touchdown, at the NAO's
12 ms as at 10 ms."""

from __future__ import annotations

import numpy as np
import pytest

from robot_agent.gait import GaitGenerator
from robot_agent.lip import LipState
from robot_agent.params import ControllerParams
from robot_agent.timeline import Footstep
from robot_agent.velocity import VelocityCommand

WALK = VelocityCommand(0.1, 0.1, 0.0, False)
STAND = VelocityCommand(0.0, 0.0, 0.0, False)


STOP_AT = 250


def ticks_of_a_walk(period: float, leads: tuple[int, ...], n: int = 300, stop_at: int = STOP_AT):
    """Per tick of a walk that starts, turns and stops: the lead-0 swing and progress, and
    those read `lead` ticks ahead, for each lead."""
    params = ControllerParams().at_period(period)
    gait = GaitGenerator(params, "pursuer", Footstep(0.0, 0.0625, 0.0, "left"), Footstep(0.0, -0.0625, 0.0, "right"))
    state = LipState.at_rest(np.zeros(2))
    rows = []
    for k in range(n):
        out = gait.tick(state, WALK if 5 <= k < stop_at else STAND, None)
        window, solution = out.window, out.solution
        rows.append({lead: gait.swing_ahead(window, solution, lead) for lead in (0, *leads)}
                    | {"window": window, "gait_swing": out.swing, "touchdown": out.touchdown})
        state = LipState(solution.com[0].copy(), solution.com_velocity[0].copy(), solution.zmp[0].copy())
    return params, rows


@pytest.mark.parametrize("period", [0.01, 0.012])
def test_the_swing_read_ahead_is_the_swing_of_that_later_tick(period):
    params, rows = ticks_of_a_walk(period, (1, 2))
    mp = params.mpc
    lifts = landings = 0
    for k, row in enumerate(rows):
        window = row["window"]
        swing, progress = row[0]
        # Lead 0 is the gait's own sample: the end of this tick in single support, at rest else.
        assert swing.position == pytest.approx(row["gait_swing"].position)
        if window.single_support:
            assert progress == pytest.approx(window.swing_progress + mp.delta / mp.single_support)
        else:
            assert progress is None
        for lead in (1, 2):
            if k + lead >= len(rows):
                continue
            later_swing, later_progress = rows[k + lead][0]
            ahead_swing, ahead_progress = row[lead]
            if later_progress is None:
                assert ahead_progress is None, (k, lead)
            else:
                assert ahead_progress == pytest.approx(later_progress), (k, lead)
                # The same swing, up to what the later ticks' plans change of its footstep
                # (not across the stop, which makes the footstep in flight the final one).
                if k + lead < STOP_AT:
                    assert ahead_swing.position == pytest.approx(later_swing.position, abs=2e-3), (k, lead)
            if lead == 1:
                lifts += ahead_progress is not None and not window.single_support
                landings += ahead_progress is None and window.single_support
    # The crossings were met: lift-offs read ahead from double support, landings from single.
    assert lifts >= 5 and landings >= 5


def test_a_swing_that_lands_within_the_lead_rests_at_its_footstep():
    _, rows = ticks_of_a_walk(0.012, (1,))
    for k, row in enumerate(rows[:-1]):
        swing, progress = row[1]
        if progress is None and row["window"].single_support:  # lands before the command acts
            landed = rows[k]["touchdown"]
            assert landed is not None  # landing at the end of this very tick
            assert swing.position == pytest.approx([landed.x, landed.y, 0.0])
            assert np.allclose(swing.velocity, 0.0) and swing.yaw == pytest.approx(landed.theta)
