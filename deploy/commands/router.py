"""`pursuit router`: the run's Zenoh router, until SIGINT or SIGTERM.

No zenoh router binary comes with the Python packages, but a Python session in mode
"router" is one: it forwards between its clients (world, agents, recorder), and it is
where access control, when configured, is enforced.

    pursuit router                                  # deploy/zenoh/router.json5: tcp/127.0.0.1:7447
    pursuit router --listen tcp/127.0.0.1:7500      # another port
    pursuit router --config deploy/zenoh/multi-host-router.json5

Also runnable as `python -m deploy.commands.router`.
"""

from __future__ import annotations

import argparse
import logging
import threading

from deploy.commands.common import add_zenoh_options, log_to_stderr
from deploy.errors import UsageError
from deploy.paths import ROUTER_CONFIG
from messages.runtime import stop_on_signals
from world_sim.zenoh_session import SessionConfigError, load_config, open_session

log = logging.getLogger("router")


def configure(parser: argparse.ArgumentParser) -> None:
    parser.description = "A zenoh session in router mode, running until SIGINT or SIGTERM."
    add_zenoh_options(parser, ROUTER_CONFIG, connect=False, listen=True, retry=False,
                      config_note="; its mode is forced to router")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace, stop: threading.Event | None = None) -> int:
    log_to_stderr()
    stop = stop or threading.Event()
    # Handlers first: a client may connect, and a launcher send SIGTERM, as soon as the
    # router listens, which is before `open_session` returns.
    with stop_on_signals(stop):
        try:
            config = load_config(args.config, mode="router", listen=tuple(args.listen))
            session = open_session(config)
        except SessionConfigError as exc:
            raise UsageError(str(exc)) from None
        try:
            log.info("router: up, listening on %s (zid %s)", config.get_json("listen/endpoints"), session.zid())
            while not stop.wait(0.5):
                pass
            log.info("router: stopping")
        finally:
            session.close()
    return 0
