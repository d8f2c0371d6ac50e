import math

from robot_agent.params import MpcParams
from robot_agent.timeline import Footstep, GaitTimeline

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
