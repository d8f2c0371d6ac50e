"""Real Zenoh on loopback for tests: free ports, an in-process router, client sessions; and
`rerun rrd verify` on the recordings they make."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import pytest
import zenoh

from deploy.launcher import free_port

REPO = Path(__file__).resolve().parents[1]
RERUN = Path(sys.executable).with_name("rerun")


def verify(path: Path) -> None:
    """`rerun rrd verify` passes on the recording at ``path``."""
    result = subprocess.run([str(RERUN), "rrd", "verify", str(path)], capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stdout + result.stderr


@pytest.fixture
def router():
    """A router session in this process, listening on a free loopback port."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    config = zenoh.Config()
    config.insert_json5("mode", json.dumps("router"))
    config.insert_json5("listen/endpoints", json.dumps([endpoint]))
    config.insert_json5("scouting/multicast/enabled", "false")
    session = zenoh.open(config)
    try:
        yield endpoint
    finally:
        session.close()


def client(endpoint: str, attempts: int = 75) -> zenoh.Session:
    """A client of the router at `endpoint`, from the shipped local config; retries while
    a router process may still be starting."""
    config = zenoh.Config.from_file(str(REPO / "deploy" / "zenoh" / "local-client.json5"))
    config.insert_json5("connect/endpoints", json.dumps([endpoint]))
    for attempt in range(attempts):
        try:
            return zenoh.open(config)
        except zenoh.ZError:
            if attempt == attempts - 1:
                raise
            time.sleep(0.2)
    raise AssertionError("unreachable")
