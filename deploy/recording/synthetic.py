"""A short, realistic session as the wire would carry it, for the recorder's tests and
benchmark: two robots walking towards and away from each other among the obstacles of an
episode, with every message type of a real run at its real rate (one world state, and per
robot one proprioception, command, plan and status, per tick; the world's progress every
`PROGRESS_EVERY` ticks)."""

from __future__ import annotations

import math
from typing import Iterator

import numpy as np

from messages import nao
from messages.body import JointCommand, Proprioception
from messages.keys import Keys
from messages.robot import FSR_NAMES, N_JOINTS
from messages.telemetry import Plan, Status
from messages.world import EpisodeEvent, EpisodeInfo, Obstacle, RobotEntry, RobotState, WorldProgress, WorldState
from world_sim.process import PROGRESS_EVERY, closest_distance

PERIOD = 0.01
ROBOTS = (("red", "pursuer", (-0.6, 0.1, 0.0)), ("blue", "evader", (0.9, 0.2, math.pi)))
STAND = np.array(nao.stand_pose())
N_FOOTSTEPS = 6
N_PREVIEW = 200


def _link_model() -> tuple[tuple[str, ...], np.ndarray]:
    """The NAO's link names and link poses standing at the origin (from its MJCF)."""
    import mujoco
    model = mujoco.MjModel.from_xml_path(str(nao.MODEL_PATH))
    data = mujoco.MjData(model)
    if model.nkey:
        mujoco.mj_resetDataKeyframe(model, data, 0)
    mujoco.mj_forward(model, data)
    names = tuple(model.body(b).name for b in range(1, model.nbody))
    poses = np.hstack([data.xpos[1:], data.xquat[1:]])
    return names, poses


def episode(link_names: tuple[str, ...]) -> EpisodeInfo:
    return EpisodeInfo(
        scenario="synthetic", seed=1, fidelity="mujoco", clock="lockstep", control_period=PERIOD,
        capture_radius=0.3, robots=tuple(RobotEntry(name=n, role=r) for n, r, _ in ROBOTS),
        obstacles=(Obstacle(kind="cylinder", pose=np.array([0.2, -0.5, 0.0]), half_extents=np.array([0.25, 0.25, 0.3])),
                   Obstacle(kind="box", pose=np.array([0.1, 0.8, 0.4]), half_extents=np.array([0.4, 0.1, 0.3]))),
        link_names=link_names)


def _quat_z(theta: float) -> np.ndarray:
    return np.array([math.cos(theta / 2), 0.0, 0.0, math.sin(theta / 2)])


def _moved(poses: np.ndarray, x: float, y: float, theta: float) -> np.ndarray:
    """Link poses of a robot standing at the origin, moved to planar pose (x, y, theta)."""
    from deploy.recording.geometry import quat_mul, quat_rotate
    q = _quat_z(theta)
    out = np.empty_like(poses)
    out[:, :3] = quat_rotate(np.broadcast_to(q, (len(poses), 4)), poses[:, :3]) + [x, y, 0.0]
    out[:, 3:] = quat_mul(np.broadcast_to(q, (len(poses), 4)), poses[:, 3:])
    out[:, 3:] /= np.linalg.norm(out[:, 3:], axis=1, keepdims=True)
    return out


def messages(session: str, ticks: int) -> Iterator[tuple[str, bytes]]:
    """(key, payload) in publication order: the episode, a start event, ``ticks`` ticks,
    an end event."""
    keys = Keys(session)
    names, standing = _link_model()
    info = episode(names)
    yield keys.episode(), info.encode()
    yield keys.world_events(), EpisodeEvent(kind="start", tick=0, time=0.0, detail="synthetic").encode()
    for tick in range(ticks):
        t = tick * PERIOD
        states, plans, statuses, sensed, commands = [], [], [], [], []
        for i, (name, role, (x0, y0, th0)) in enumerate(ROBOTS):
            # Walk 0.1 m/s along the heading while turning slowly; steps every 0.4 s.
            th = th0 + 0.1 * t * (1 if i == 0 else -1)
            x, y = x0 + 0.1 * t * math.cos(th), y0 + 0.1 * t * math.sin(th)
            links = _moved(standing, x, y, th)
            step = int(t / 0.4)
            sole = lambda side: np.array([x0 + 0.04 * step * math.cos(th) - side * 0.05 * math.sin(th),
                                          y0 + 0.04 * step * math.sin(th) + side * 0.05 * math.cos(th), th])
            states.append(RobotState(name=name, base_pose=links[0], com=links[0, :3] + [0.0, 0.0, -0.05],
                                     left_sole=sole(1), right_sole=sole(-1), link_poses=links))
            # Odometry frame: the robot's start pose (the recorder anchors it anyway).
            ox = 0.1 * t
            steps = np.array([[ox + 0.05 * (k + 1), 0.05 * (-1) ** k, 0.02 * k] for k in range(N_FOOTSTEPS)])
            preview = np.column_stack([ox + np.linspace(0, 0.2, N_PREVIEW), 0.02 * np.sin(np.linspace(0, 6, N_PREVIEW))])
            side = "left" if step % 2 == 0 else "right"
            support = np.array([0.04 * step, 0.05 if side == "left" else -0.05, 0.0])
            plans.append(Plan(robot=name, tick=tick, time=t, frame=f"odom-{name}", footsteps=steps,
                              support_foot=support, support_side=side, com_prediction=preview,
                              zmp_prediction=preview * [1.0, 2.0], com_estimate=np.array([ox, 0.0, 0.26]),
                              measured_zmp=np.array([ox + 0.01, 0.01]),
                              forbidden_half_plane=np.array([-1.0, 0.0, ox + 0.5, 0.0]),
                              support_region=np.array([[ox - 0.05, -0.1], [ox + 0.1, -0.1], [ox + 0.1, 0.1],
                                                       [ox - 0.05, 0.1]])))
            statuses.append(Status(robot=name, tick=tick, time=t, role=role, evading=role == "evader" and tick > ticks // 2,
                                   commanded_speed=0.1, commanded_turn_rate=0.1, heading_error=0.05 * math.sin(t),
                                   tick_ms=2.0, mpc_solve_ms=1.0, qp_fallbacks=tick // 25, late_ticks=0,
                                   missed_ticks=0, fell=False, state="walking"))
            force = np.full(len(FSR_NAMES), 5.0)
            sensed.append(Proprioception(robot=name, tick=tick, time=t, joint_position=STAND,
                                         joint_velocity=np.zeros(N_JOINTS), accelerometer=np.array([0, 0, 9.81]),
                                         gyroscope=np.zeros(3), torso_angles=np.zeros(2), foot_force=force))
            commands.append(JointCommand(robot=name, tick=tick, joint_position=STAND,
                                         joint_velocity=np.zeros(N_JOINTS), stiffness=np.ones(N_JOINTS)))
        state = WorldState(tick=tick, time=t, robots=tuple(states))
        yield keys.world_state(), state.encode()
        if tick % PROGRESS_EVERY == 0 or tick == ticks - 1:
            distance = closest_distance([("red", "blue")], state)
            yield keys.world_progress(), WorldProgress(tick=tick, time=t, distance=distance).encode()
        for (name, _, _), p in zip(ROBOTS, sensed):
            yield keys.sensors(name), p.encode()
        for (name, _, _), c, plan, status in zip(ROBOTS, commands, plans, statuses):
            yield keys.command(name), c.encode()
            yield keys.plan(name), plan.encode()
            yield keys.status(name), status.encode()
    yield keys.world_events(), EpisodeEvent(kind="end", tick=ticks, time=ticks * PERIOD, detail="duration").encode()
