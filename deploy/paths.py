"""Where the shipped files are: scenarios, Zenoh configs, and the checkout the launcher
starts its children in; and where a recording's counts go."""

from __future__ import annotations

from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DEPLOY_DIR = REPO / "deploy"
SCENARIO_DIR = DEPLOY_DIR / "scenarios"
ZENOH_DIR = DEPLOY_DIR / "zenoh"
# Every process of a local run a client of one router (the star) ...
ROUTER_CONFIG = ZENOH_DIR / "router.json5"
CLIENT_CONFIG = ZENOH_DIR / "local-client.json5"
# ... or peers that find each other through it and then talk directly.
PEER_ROUTER_CONFIG = ZENOH_DIR / "peer-router.json5"
PEER_CONFIG = ZENOH_DIR / "local-peer.json5"


def shown(path: Path) -> str:
    """``path`` as a help text shows it: relative to the checkout when inside it."""
    try:
        return str(path.relative_to(REPO))
    except ValueError:
        return str(path)


def counts_path(out: Path) -> Path:
    """A recording's counts, next to it: ``run.rrd`` → ``run.counts.json``."""
    return out.with_name(out.stem + ".counts.json") if out.suffix == ".rrd" else out.with_name(out.name + ".counts.json")
