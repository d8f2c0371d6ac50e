import math

import pytest

from robot_agent.params import MpcParams
from robot_agent.timeline import STAND, Footstep, GaitTimeline, Segment, Slot, other_side

P = MpcParams()


def make():
    return GaitTimeline(P, Footstep(0, 0.0625, 0, "left"), Footstep(0, -0.0625, 0, "right"))


def run(tl, ticks, step=0.03):
    landed = []
    for _ in range(ticks):
        win = tl.window(P.n_footsteps)
        nxt = win.support.xy + [step, 0.125 if win.sides[0] == "left" else -0.125]
        touched = tl.advance(Footstep(nxt[0], nxt[1], 0.0, win.sides[0]))
        if touched:
            landed.append(touched)
    return landed


def test_standing_never_schedules_a_footstep():
    tl = make()
    win = tl.window(P.n_footsteps)
    assert tl.state == "standing" and not win.single_support
    assert all(math.isinf(t) for t in win.landing)
    assert run(tl, 200) == []


def test_standing_start_then_alternating_steps():
    tl = make()
    tl.request(True, first_swing="left")
    win = tl.window(P.n_footsteps)
    assert win.support.side == "right" and win.previous.side == "left"
    assert win.landing[0] == P.start_double_support + P.single_support
    landed = run(tl, 300)  # 3 s: first step at 0.5 s, then one every 0.3 s
    assert len(landed) == 9
    assert [f.side for f in landed[:4]] == ["left", "right", "left", "right"]


def test_commit_window_freezes_only_the_end_of_the_swing():
    tl = make()
    tl.request(True)
    committed = []
    for _ in range(50):
        committed.append(tl.window(P.n_footsteps).committed)
        run(tl, 1)
    assert not any(committed[:47]) and all(committed[47:50])


def test_stop_lands_a_final_footstep_then_stands():
    tl = make()
    tl.request(True)
    run(tl, 100)
    tl.request(False)
    landed = run(tl, 100)
    assert len(landed) == 1  # the final footstep, beside the other foot
    assert tl.state == "standing"
    assert run(tl, 100) == []
    tl.request(True)
    assert len(run(tl, 100)) >= 2  # walks again


# --- the schedule the MPC sees, value by value ----------------------------------------------

DS, SS, START = P.double_support, P.single_support, P.start_double_support  # 0.1, 0.2, 0.3 s


def test_a_segment_ramps_alpha_over_its_span_and_holds_it_outside():
    ramp = Segment(start=0.1, end=0.3, a=-1, b=0, alpha0=0.5, alpha1=1.0)
    assert [ramp.alpha(t) for t in (0.0, 0.1, 0.2, 0.3, 0.5)] == pytest.approx([0.5, 0.5, 0.75, 1.0, 1.0])
    assert Segment(0.2, math.inf, 0, 1, 0.0, 0.5).alpha(0.3) == 0.5  # never ends: α1
    assert Segment(0.2, 0.2, 0, 1, 0.0, 0.5).alpha(0.2) == 0.5  # no span: α1


def test_the_window_of_a_standing_start_lists_every_phase_and_landing():
    """From standing, asked to walk with the left foot first: the weight shifts onto the
    right foot (α ½ → 1 over 0.3 s), the left swings 0.2 s and lands at 0.5 s, then each
    footstep a double support of 0.1 s (α 0 → 1) and a single support of 0.2 s."""
    tl = make()
    tl.request(True, first_swing="left")
    win = tl.window(2)
    assert (win.support.side, win.previous.side, win.sides) == ("right", "left", ("left", "right"))
    assert win.landing == pytest.approx((START + SS, START + SS + DS + SS))
    expected = [(0.0, START, -1, 0, 0.5, 1.0), (START, START + SS, -1, 0, 1.0, 1.0),
                (0.5, 0.5 + DS, 0, 1, 0.0, 1.0), (0.6, 0.6 + SS, 0, 1, 1.0, 1.0),
                (0.8, 0.8 + DS, 1, 2, 0.0, 1.0), (0.9, 0.9 + SS, 1, 2, 1.0, 1.0)]
    got = [(s.start, s.end, s.a, s.b, s.alpha0, s.alpha1) for s in win.segments]
    assert got == [pytest.approx(e) for e in expected]
    assert (win.final_index, win.committed, win.single_support, win.swing_progress) == (None, False, False, 0.0)
    assert tl.state == "walking"
    by_default = make()
    by_default.request(True)  # the left foot swings first unless asked otherwise
    assert by_default.window(2) == win


def test_first_swing_right_swaps_the_feet_and_the_window_moves_with_the_clock():
    tl = make()
    tl.request(True, first_swing="right")
    assert tl.window(2).support.side == "left" and tl.window(2).sides == ("right", "left")
    for _ in range(40):  # 0.4 s: 0.1 s into the first single support
        assert tl.advance(None) is None
    win = tl.window(2)
    assert win.single_support and win.swing_progress == pytest.approx(0.5)
    assert win.segments[0].start == pytest.approx(-0.4) and win.landing[0] == pytest.approx(0.1)


def test_a_stop_schedules_a_final_footstep_and_a_resume_cancels_it():
    tl = make()
    tl.request(True)
    run(tl, 60)  # walking, mid-slot
    tl.request(False)
    win = tl.window(2)
    assert tl.state == "stopping" and win.final_index == 1
    assert math.isfinite(win.landing[0]) and win.landing[1] == math.inf  # nothing after the final one
    last = win.segments[-1]
    assert (last.end, last.alpha0, last.alpha1) == (math.inf, 0.5, 0.5)
    # The final footstep's double support: the weight moves from the support foot (α 0)
    # to halfway between the feet (α ½), from the landing on.
    shift = win.segments[-2]
    assert (shift.start, shift.a, shift.b, shift.alpha0, shift.alpha1) == (win.landing[0], 0, 1, 0.0, 0.5)
    assert shift.alpha(shift.start) == 0.0 and shift.alpha(shift.end) == 0.5
    tl.request(True)  # asked to walk again before the final footstep landed
    assert tl.state == "walking" and tl.window(2).final_index is None
    assert all(math.isfinite(t) for t in tl.window(2).landing)


def test_after_the_final_footstep_the_robot_stops_then_stands():
    tl = make()
    tl.request(True)
    run(tl, 60)
    tl.request(False)
    states = []
    for _ in range(60):
        states.append(tl.state)
        run(tl, 1)
    assert states[0] == "stopping" and tl.state == "standing" and "walking" not in states
    assert tl.slots[0] is STAND and tl.window(2).landing == (math.inf, math.inf)


def walking_to_a_landing() -> GaitTimeline:
    """A timeline one tick before the first footstep lands (no footstep asked of it yet)."""
    tl = make()
    tl.request(True)
    for _ in range(49):
        assert tl.advance(None) is None
    return tl


def test_a_footstep_landing_on_the_wrong_side_or_none_is_refused():
    tl = walking_to_a_landing()
    refused = "^next_footstep: the swing foot must land on its own side$"
    with pytest.raises(ValueError, match=refused):
        tl.advance(Footstep(0.0, 0.0, 0.0, other_side(tl.window(1).sides[0])))
    with pytest.raises(ValueError, match=refused):
        walking_to_a_landing().advance(None)


def test_feet_must_carry_their_own_sides_and_slots_know_their_length():
    with pytest.raises(ValueError, match="^left/right: footsteps must carry their own side$"):
        GaitTimeline(P, Footstep(0, 0.06, 0, "right"), Footstep(0, -0.06, 0, "right"))
    assert other_side("left") == "right" and other_side("right") == "left"
    assert Footstep(0.1, -0.2, 0.3, "left").xy.tolist() == [0.1, -0.2]
    assert Slot(10, 20, 0.0, 1.0).ticks == 30 and STAND.ticks == math.inf


def segments_of(win) -> list[tuple]:
    return [(s.start, s.end, s.a, s.b, s.alpha0, s.alpha1) for s in win.segments]


def stopped_after_walking() -> tuple[GaitTimeline, int]:
    """Walk 0.6 s, ask to stop, run until the final footstep lands: (timeline, ticks run)."""
    tl = make()
    tl.request(True)
    run(tl, 60)
    tl.request(False)
    for ticks in range(1, 100):
        if run(tl, 1):
            return tl, ticks
    raise AssertionError("the final footstep never landed")


def test_standing_is_one_endless_segment_whose_start_keeps_the_clock():
    """Standing: the ZMP between the feet for ever; the segment's start goes back a tick per
    tick, so the MPC's knot grid keeps its phase (blocking)."""
    tl = make()
    assert segments_of(tl.window(2)) == [(0.0, math.inf, -1, 0, 0.5, 0.5)]
    for _ in range(7):
        tl.advance(None)
    assert tl.window(2).segments[0].start == pytest.approx(-0.07)
    assert tl.state == "standing"


def test_the_default_first_swing_is_the_left_foot():
    tl = make()
    tl.request(True)
    assert tl.window(2).support.side == "right" and tl.window(2).sides[0] == "left"


def test_after_a_landing_the_slot_shifts_the_weight_onto_the_new_foot_then_single_support():
    tl = make()
    tl.request(True)
    landed = run(tl, 50)  # the first footstep lands at the end of tick 49
    assert len(landed) == 1
    win = tl.window(2)
    assert segments_of(win)[:2] == [pytest.approx((0.0, DS, -1, 0, 0.0, 1.0)), pytest.approx((DS, DS + SS, -1, 0, 1.0, 1.0))]
    assert win.support == landed[0] and not win.single_support
    run(tl, 9)
    assert not tl.window(2).single_support
    run(tl, 1)  # ds ticks after the landing: single support begins, at progress 0
    win = tl.window(2)
    assert win.single_support and win.swing_progress == 0.0


def test_repeated_requests_change_nothing():
    """The gait asks every tick: asking to walk while walking never stops, asking to stop
    while stopping never resumes."""
    tl = make()
    tl.request(True)
    for _ in range(100):
        tl.request(True)
        run(tl, 1)
        assert tl.window(2).final_index is None and tl.state == "walking"
    tl.request(False)
    for _ in range(5):
        tl.request(False)
        assert tl.window(2).final_index == 1 and tl.state == "stopping"


def test_the_final_footstep_shifts_the_weight_between_the_feet_for_one_double_support_then_stands():
    tl, _ = stopped_after_walking()
    win = tl.window(2)
    assert win.final_index is None and tl.state == "stopping"
    assert segments_of(win) == [pytest.approx((0.0, DS, -1, 0, 0.0, 0.5)), (DS, math.inf, -1, 0, 0.5, 0.5)]
    assert win.landing == (math.inf, math.inf)
    for _ in range(P.ticks(DS) - 1):
        run(tl, 1)
        assert tl.state == "stopping"
    run(tl, 1)
    assert tl.state == "standing" and tl.window(2).segments[0].start == 0.0


def test_asked_to_walk_during_the_final_weight_shift_it_starts_again_once_it_ends():
    tl, _ = stopped_after_walking()
    tl.request(True)
    assert tl.state == "stopping"
    run(tl, P.ticks(DS))
    assert tl.state == "walking"
    win = tl.window(2)
    assert win.segments[0].alpha0 == 0.5 and win.landing[0] == pytest.approx(START + SS)


def test_a_walk_restarted_from_standing_lands_its_first_footstep_on_time():
    tl, _ = stopped_after_walking()
    run(tl, 30)
    assert tl.state == "standing"
    tl.request(True)
    ticks = next(k for k in range(1, 200) if run(tl, 1))
    assert ticks == P.ticks(START + SS)


def test_a_one_tick_double_support_is_scheduled_as_a_segment():
    params = MpcParams(double_support=0.01, zmp_block=0.01)
    tl = GaitTimeline(params, Footstep(0, 0.0625, 0, "left"), Footstep(0, -0.0625, 0, "right"))
    tl.request(True)
    segments = segments_of(tl.window(2))
    assert segments[2] == pytest.approx((0.5, 0.51, 0, 1, 0.0, 1.0))


@pytest.mark.parametrize("first_swing", [None, "left", "right"])
def test_a_walk_restarted_from_standing_swings_the_asked_foot_first_whichever_foot_landed_last(first_swing):
    """After a stop either foot may have landed last; the first swing is the one asked
    for (the left by default), whichever it was."""
    tl, _ = stopped_after_walking()
    run(tl, 30)
    assert tl.state == "standing"
    # The right foot landed last: a left first swing needs no swap of the feet, a right one does.
    assert (tl.previous.side, tl.support.side) == ("left", "right")
    tl.request(True) if first_swing is None else tl.request(True, first_swing=first_swing)
    win = tl.window(2)
    swing = first_swing or "left"
    assert win.sides[0] == swing and win.previous.side == swing and win.support.side == other_side(swing)
