"""A real robot's keys in the recorder: body/<robot> (the bridge's BodyStatus) is counted and
its state changes and new interventions go to the text log; pose/<robot> is counted."""

from __future__ import annotations

import numpy as np
import rerun as rr

from deploy.recording.recorder import SessionLog
from messages.keys import Keys
from messages.safety import INTERVENTIONS, BodyStatus
from messages.tracking import TrackedPose


def status(tick: int, state: str, **counts: int) -> BodyStatus:
    return BodyStatus(robot="red", tick=tick, time=tick * 0.012, state=state, reason=f"{state} for a reason", ramp=1.0,
                      command_age=0, cycle_ms=0.3, **{**dict.fromkeys(INTERVENTIONS, 0), **counts},
                      hottest_joint="LKneePitch", hottest_temperature=45.0, worst_status_joint="HeadYaw",
                      worst_status=0, battery_charge=0.8)


def test_body_statuses_are_logged_by_change_and_poses_counted(tmp_path):
    rec = rr.RecordingStream("recorder-bodies-test")
    rec.save(tmp_path / "unit.rrd")
    book = SessionLog(rec, Keys("unit"))
    keys = Keys("unit")
    lines = []
    original = book.logs.body

    def body(message: BodyStatus) -> list[str]:
        lines.append(original(message))
        return lines[-1]

    book.logs.body = body
    for message in (status(0, "ramping_up"), status(10, "active", speed_clamps=2), status(20, "active", speed_clamps=2),
                    status(30, "holding", speed_clamps=2, late_cycles=3, holds=1)):
        book.sample(keys.body("red"), message.encode())
    book.sample(keys.pose("red"), TrackedPose(robot="red", time=0.1, base_pose=np.array([0, 0, 0.3, 1, 0, 0, 0.0]),
                                              source="lola-sim").encode())
    book.sample(keys.body("blue"), status(0, "active").encode())  # names another robot than its key
    assert lines == [
        ["red body: ramping_up: ramping_up for a reason"],
        ["red body: active: active for a reason", "red body at cycle 10: 2 speed clamps"],
        [],
        ["red body: holding: holding for a reason", "red body at cycle 30: 3 late cycles, 1 holds"],
    ]
    assert book.received == {keys.body("red"): 4, keys.pose("red"): 1, keys.body("blue"): 1}
    assert book.malformed == {keys.body("blue"): 1}
    book.flush()
    rec.flush()
    rec.disconnect()
