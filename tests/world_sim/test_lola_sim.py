"""`pursuit lola-sim` from the client's side of a real Unix socket: documented packets, one
cycle of actuation delay, lockstep and real time, refused packets; and its simulated
sensors' imperfections, seeded."""

from __future__ import annotations

import json
import math
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import msgpack
import numpy as np
import pytest

from messages.lola import (
    SENSOR_KEYS, SENSOR_PACKET_BYTES, ActuatorPacket, Battery, LolaConfig, PacketStream, pack_actuators,
    sensors_from_map, wire_joints,
)
from messages.robot import JOINT_NAMES
from world_sim.lola_body import ENCODER_RESOLUTION, LolaBody, SensorNoise, lola_scenario
from loopback import router  # noqa: F401 - a fixture

REPO = Path(__file__).resolve().parents[2]
HEAD = JOINT_NAMES.index("HeadYaw")


def start_sim(tmp_path: Path, endpoint: str, *extra: str) -> tuple[subprocess.Popen, str]:
    path = str(tmp_path / "lola.sock")
    process = subprocess.Popen(
        [sys.executable, "-m", "deploy.cli", "lola-sim", "--robot", "red", "--session", "simtest", "--socket", path,
         "--connect", endpoint, "--trace", str(tmp_path / "trace.npz"), "--exit-when-client-leaves", *extra],
        cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    return process, path


def connect(path: str, process: subprocess.Popen) -> socket.socket:
    for _ in range(300):
        sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        try:
            sock.connect(path)
            return sock
        except OSError:
            sock.close()
            if process.poll() is not None:
                pytest.fail(f"lola-sim ended: {process.communicate()[1][-3000:]}")
            time.sleep(0.05)
    pytest.fail("lola-sim never listened")


class Client:
    """The client's end: whole sensor packets in, actuator packets out."""

    def __init__(self, sock: socket.socket) -> None:
        self.sock = sock
        self.stream = PacketStream("LolaSensorPacket")
        self.ready: list = []

    def read(self) -> tuple[dict, int]:
        """The next packet, as unpacked, and the number of bytes it took."""
        while not self.ready:
            data = self.sock.recv(65536)
            assert data, "lola-sim closed the socket"
            self.stream.feed(data)
            self.ready += list(self.stream.packets())
        raw = self.ready.pop(0)
        return raw, len(msgpack.packb(raw, use_bin_type=False, use_single_float=True))

    def answer(self, head_yaw: float) -> None:
        position = np.zeros(25)
        position[HEAD] = head_yaw
        self.sock.sendall(pack_actuators(ActuatorPacket(position=position, stiffness=np.ones(25))))


def finish(process: subprocess.Popen, sock: socket.socket) -> dict:
    sock.close()
    try:
        out, err = process.communicate(timeout=30)
    except subprocess.TimeoutExpired:
        os.killpg(process.pid, signal.SIGKILL)
        out, err = process.communicate()
        pytest.fail(f"lola-sim did not leave with its client: {err[-3000:]}")
    assert process.returncode == 0, err[-3000:]
    return json.loads(out.strip().splitlines()[-1])


def test_lockstep_packets_are_documented_and_each_answer_is_in_force_one_cycle_later(tmp_path, router):  # noqa: F811
    process, path = start_sim(tmp_path, router, "--lockstep")
    sock = connect(path, process)
    lola = Client(sock)
    try:
        for k in range(40):
            raw, size = lola.read()
            assert set(raw) == set(SENSOR_KEYS) and {key: len(v) for key, v in raw.items()} == SENSOR_KEYS
            assert size == SENSOR_PACKET_BYTES
            sensors_from_map(raw)  # every value of the documented type and range
            if k == 20:
                sock.sendall(b"\xc1 not a packet")  # refused; the previous targets stay
            else:
                lola.answer(0.01 * k)
    finally:
        summary = finish(process, sock)
    trace = np.load(tmp_path / "trace.npz")
    head = trace["target"][:, HEAD]
    for k in range(39):
        expected = 0.01 * (k - 1 if k == 20 else k)  # row k+1 runs on the answer to cycle k
        assert head[k + 1] == pytest.approx(expected, abs=1e-6), k
    assert summary["bad_packets"] == 1 and summary["cycles"] >= 40 and summary["clients"] == 1


def test_real_time_keeps_the_previous_targets_when_an_answer_does_not_come(tmp_path, router):  # noqa: F811
    process, path = start_sim(tmp_path, router)
    sock = connect(path, process)
    lola = Client(sock)
    try:
        for k in range(60):
            raw, _ = lola.read()
            if k % 3 != 2:  # every third cycle goes unanswered
                lola.answer(0.01 * (k + 1))
    finally:
        summary = finish(process, sock)
    trace = np.load(tmp_path / "trace.npz")
    head, answered = trace["target"][:, HEAD], trace["answered"]
    assert summary["missed"] >= 20  # at least the cycles never answered
    unanswered = [k for k in range(len(head) - 1) if not answered[k]]
    assert unanswered and all(head[k + 1] == head[k] for k in unanswered)
    changed = [k for k in range(len(head) - 1) if head[k + 1] != head[k]]
    assert changed and all(answered[k] for k in changed)


def test_the_simulated_sensors_are_quantised_noisy_biased_and_seeded():
    scenario = lola_scenario("red")

    def settled(body: LolaBody) -> LolaBody:
        for _ in range(40):
            body.cycle()
        return body

    ideal = settled(LolaBody("red", scenario, noise=SensorNoise.ideal()))
    exact = ideal.sensor_packet()
    true_position = ideal.joint_positions()
    np.testing.assert_allclose(wire_joints(exact.position), true_position, atol=1e-6)
    # The default config's signs: LoLA's x and z negated, so standing z reads about -9.81.
    assert exact.accelerometer[2] == pytest.approx(-9.81, abs=0.1)
    assert LolaConfig().battery(exact.battery).charge == pytest.approx(0.9, abs=1e-3)

    noisy = settled(LolaBody("red", scenario, seed=5))
    packet = noisy.sensor_packet()
    steps = wire_joints(packet.position) / ENCODER_RESOLUTION
    np.testing.assert_allclose(steps, np.round(steps), atol=1e-3)  # whole encoder steps (float32 aside)
    assert ENCODER_RESOLUTION == pytest.approx(2 * math.pi / 4096)
    again = settled(LolaBody("red", scenario, seed=5)).sensor_packet()
    np.testing.assert_array_equal(again.gyroscope, packet.gyroscope)  # seeded: the same run twice
    other = settled(LolaBody("red", scenario, seed=6))
    assert not np.array_equal(other.fsr_scale, noisy.fsr_scale)
    assert 0.5 <= noisy.fsr_scale.min() and noisy.fsr_scale.max() <= 1.5
    assert 0 < np.abs(packet.gyroscope - exact.gyroscope).max() < 0.1
    assert packet.fsr.min() >= 0.0  # an FSR cannot pull

    flipped = settled(LolaBody("red", scenario, config=LolaConfig(accelerometer_signs=(1, 1, 1),
                                                                 battery_order=("temperature", "current", "status",
                                                                                "charge")),
                               noise=SensorNoise.ideal()))
    p = flipped.sensor_packet()
    assert p.accelerometer[2] == pytest.approx(9.81, abs=0.1)
    assert LolaConfig(battery_order=("temperature", "current", "status", "charge")).battery(p.battery) == Battery(
        charge=pytest.approx(0.9, abs=1e-3), status=0.0, current=-1.5, temperature=32.0)
