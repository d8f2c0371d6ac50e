"""Live viewing: the recording streamed into a Rerun viewer while it is written.

    --view                   spawn a viewer here (or use the one already on port 9876)
    --view URL|PORT          stream to a viewer already open, e.g. rerun+http://10.0.0.7:9876/proxy

The recording stream then has two sinks, the file first, then a gRPC client of the
viewer; both get every row. Rerun closes sinks in that order, so the file is closed, with
its footer, whatever the viewer does: one that goes away makes its sink fail (said once,
at the end); one that stops reading leaves its sink's close hanging, which the stop leaves
behind after `CLOSE_WAIT_S` (and Rerun's exit handler with it). A viewer that cannot be
reached at the start is refused before anything runs: its sink would buffer the whole
session for nobody, and hold the file's close for seconds trying to connect.
"""

from __future__ import annotations

import argparse
import logging
import os
import shutil
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import TYPE_CHECKING
from urllib.parse import urlsplit

from deploy.errors import UsageError

if TYPE_CHECKING:  # imported where a recording is made: `--view` is parsed where Rerun is not installed
    import rerun as rr

log = logging.getLogger("recorder")

VIEWER_PORT = 9876  # Rerun's own default
SPAWN = "spawn"  # what a bare `--view` stands for
SCHEMES = ("rerun", "rerun+http", "rerun+https")
ANSWER_TIMEOUT_S = 2.0
SPAWN_WAIT_S = 30.0  # for a spawned viewer to listen (a software renderer starts slowly)
# A viewer listens before it opens its window, and exits if it cannot: it counts as up
# once it has listened this long.
SPAWN_SETTLE_S = 1.5
# With a live viewer, how long the stop waits for the sinks: a launcher sends SIGKILL 5 s
# after SIGTERM, the queue's drain included (the file's own flush and close are short:
# its rows were sent as they were logged).
FLUSH_WAIT_S = 1.0
CLOSE_WAIT_S = 2.0


def add_view_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--view", nargs="?", const=SPAWN, default=None, metavar="URL|PORT",
                        help="also stream the recording live into a Rerun viewer: alone, one spawned here (or the "
                             f"one already listening on port {VIEWER_PORT}); with a URL "
                             f"(rerun+http://HOST:{VIEWER_PORT}/proxy) or a port, a viewer already open there")


def has_display() -> bool:
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def rerun_command() -> list[str]:
    """The Rerun CLI: the binary the rerun-sdk package ships, else `rerun` on PATH."""
    try:
        import rerun_cli
        shipped = Path(rerun_cli.__file__).with_name("rerun")
        if shipped.is_file():
            return [str(shipped)]
    except ImportError:
        pass
    found = shutil.which("rerun")
    return [found] if found else [sys.executable, "-m", "rerun_cli"]


def viewer_url(value: str) -> str:
    """A viewer's gRPC URL as Rerun spells it, from a URL or a port on this machine."""
    if value.isdigit():
        value = f"rerun+http://127.0.0.1:{value}/proxy"
    parts = urlsplit(value)
    try:
        port = parts.port
    except ValueError:
        port = None
    if parts.scheme not in SCHEMES or not parts.hostname or port is None or parts.path != "/proxy":
        raise UsageError(f"--view {value}: not a Rerun viewer's URL; expected rerun+http://HOST:PORT/proxy "
                         f"(or rerun:// or rerun+https://), or a port on this machine")
    return value


def answers(url: str, timeout: float = ANSWER_TIMEOUT_S) -> bool:
    """Whether something listens at the URL's host and port."""
    parts = urlsplit(url)
    try:
        with socket.create_connection((parts.hostname, parts.port), timeout=timeout):
            return True
    except OSError:
        return False


def resolve_view(view: str | None, viewer_log: Path) -> str | None:
    """The URL of the viewer `--view` asks for (None: no live view), spawning one if it
    asks for that; the spawned viewer's output goes to ``viewer_log``."""
    if view is None:
        return None
    if view == SPAWN:
        return spawn_viewer(VIEWER_PORT, viewer_log)
    url = viewer_url(view)
    if not answers(url):
        raise UsageError(f"--view {view}: no Rerun viewer answers there; open one (`rerun`) and try again, "
                         f"or give --view alone to spawn one here")
    return url


def spawn_viewer(port: int, viewer_log: Path) -> str:
    """A native viewer listening on ``port`` of this machine (only on loopback), detached
    so that it stays open after the session; one already listening there is used."""
    url = f"rerun+http://127.0.0.1:{port}/proxy"
    if answers(url):
        log.info("live view: a viewer already listens on port %d, streaming into it", port)
        return url
    if not has_display():
        raise UsageError(f"--view: no display here (neither DISPLAY nor WAYLAND_DISPLAY is set) to open a viewer "
                         f"on; open one on a machine with a display (`rerun`) and give "
                         f"--view rerun+http://THAT_HOST:{VIEWER_PORT}/proxy")
    viewer_log.parent.mkdir(parents=True, exist_ok=True)
    with open(viewer_log, "w") as out:
        viewer = subprocess.Popen([*rerun_command(), "--bind", "127.0.0.1", "--port", str(port),
                                   "--hide-welcome-screen", "--expect-data-soon"],
                                  stdout=out, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                  start_new_session=True)
    give_up = time.monotonic() + SPAWN_WAIT_S
    listening_since = None
    while time.monotonic() < give_up:
        if viewer.poll() is not None:
            tail = " | ".join(viewer_log.read_text(errors="replace").strip().splitlines()[-2:])
            raise UsageError(f"--view: the Rerun viewer exited at its start (status {viewer.returncode}): {tail}")
        if answers(url, timeout=0.2):
            listening_since = listening_since or time.monotonic()
            if time.monotonic() - listening_since >= SPAWN_SETTLE_S:
                log.info("live view: viewer pid %d on port %d (its output: %s)", viewer.pid, port, viewer_log)
                return url
        time.sleep(0.1)
    viewer.terminate()
    raise UsageError(f"--view: the Rerun viewer did not listen on port {port} within {SPAWN_WAIT_S:g} s "
                     f"(its output: {viewer_log})")


def open_sinks(rec: rr.RecordingStream, out: Path, view: str | None, layout) -> None:
    """The file (first), and the live viewer at ``view`` if any; ``layout`` the default
    blueprint of both."""
    import rerun as rr

    sinks = [rr.FileSink(out)] + ([rr.GrpcSink(view)] if view is not None else [])
    rec.set_sinks(*sinks, default_blueprint=layout)


def close(rec: rr.RecordingStream, view: str | None) -> None:
    """Flush and close every sink, the file's for sure: a live viewer's sink that does not
    close in time is left behind."""
    if view is None:
        rec.flush()
        rec.disconnect()
        return
    try:
        rec.flush(timeout_sec=FLUSH_WAIT_S)
    except RuntimeError as exc:  # a sink that failed, or a flush that timed out: the viewer's
        log.warning("recorder: the live viewer at %s did not get the end of the recording (%s); the file has it",
                    view, exc)
    closing = threading.Thread(target=rec.disconnect, name="rerun-close", daemon=True)
    closing.start()
    closing.join(CLOSE_WAIT_S)
    if closing.is_alive():
        log.warning("recorder: the live viewer at %s does not take the end of the stream; left behind, the file "
                    "is closed", view)
        import rerun as rr

        rr.unregister_shutdown()  # Rerun's exit handler flushes every sink: it would wait for the viewer too
