"""`pursuit router`: the run's Zenoh router, until SIGINT or SIGTERM.

No zenoh router binary comes with the Python packages, but a Python session in mode
"router" is one: it forwards between its clients (world, agents, recorder), and it is
where authentication and access control are enforced, with a config that `pursuit
credentials` made (see deploy/zenoh/README.md); on any other it warns that it is open.

    pursuit router --config DIR/router.json5        # made by `pursuit credentials --out DIR`
    pursuit router                                  # deploy/zenoh/router.json5: OPEN, tcp/127.0.0.1:7447
    pursuit router --listen tcp/127.0.0.1:7500      # another port
    pursuit router --config DIR/router.json5 --listen tls/192.168.1.10:7447   # one interface only

Also runnable as `python -m deploy.commands.router`.
"""

from __future__ import annotations

import argparse
import json
import logging
import threading

import zenoh

from deploy.commands.common import add_zenoh_options, log_to_stderr
from deploy.errors import UsageError
from deploy.paths import ROUTER_CONFIG
from messages.runtime import stop_on_signals
from world_sim.zenoh_session import SessionConfigError, load_config, open_session

log = logging.getLogger("router")


def configure(parser: argparse.ArgumentParser) -> None:
    parser.description = "A zenoh session in router mode, running until SIGINT or SIGTERM."
    add_zenoh_options(parser, ROUTER_CONFIG, connect=False, listen=True, retry=False,
                      config_note=", e.g. DIR/router.json5 from `pursuit credentials` (the default is OPEN); "
                                  "its mode is forced to router")
    parser.set_defaults(run=run)


def enforces_access(config: zenoh.Config) -> bool:
    """Whether a router with this config checks who its clients are and what they may do."""
    def value(key: str) -> object:
        return json.loads(config.get_json(key))

    return value("access_control/enabled") is True and value("transport/auth/usrpwd/dictionary_file") is not None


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
            if not enforces_access(config):
                log.warning("router: OPEN: this config has no user/password authentication and no access control, "
                            "so whoever reaches %s reads every robot's sensors and commands them. Make a secure "
                            "one with `pursuit credentials` (deploy/zenoh/README.md).", config.get_json("listen/endpoints"))
            while not stop.wait(0.5):
                pass
            log.info("router: stopping")
        finally:
            session.close()
    return 0
