"""`pursuit credentials`: the router's config and one client config per participant of a
session, with user/password authentication, access control and, across machines, mutual
TLS (see deploy/access and deploy/zenoh/README.md).

    pursuit credentials --scenario open --session lab-1 --out ~/.pursuit/lab-1
    pursuit credentials --scenario open --session lab-1 --out ~/.pursuit/lab-1 \\
        --tls --hosts lab-desktop.local,192.168.1.10 --nao red

Then `pursuit router --config DIR/router.json5`, and each process with its own
`--config DIR/<participant>.json5`. Nothing it writes may be committed (DIR/.gitignore).
"""

from __future__ import annotations

import argparse

from deploy.access.certificates import DEFAULT_DAYS
from deploy.access.credentials import DEFAULT_PORT, CredentialsError, make_credentials
from deploy.commands.world import resolve_scenario
from deploy.errors import UsageError
from messages.names import name_problem


def configure(parser: argparse.ArgumentParser) -> None:
    parser.description = ("Make a session's credentials: a router config with user/password authentication and "
        "per-participant access control, and one client config per participant (world, agent-<robot>, recorder, "
        "launcher; body-<robot> and pose-<robot> for robots on a real body), readable by the owner only.")
    parser.add_argument("--scenario", required=True, metavar="NAME|PATH", help="whose robots take part")
    parser.add_argument("--session", required=True, metavar="NAME", help="the session name in every key")
    parser.add_argument("--out", required=True, metavar="DIR", help="where to write them (made 0700)")
    parser.add_argument("--nao", action="append", default=[], metavar="ROBOT",
                        help="a robot on a real body: its NAO bridge, not the world, publishes its sensors and "
                             "takes its commands, and a pose source publishes its pose (repeatable; the "
                             "scenario's robots marked external are such robots without it)")
    parser.add_argument("--tls", action="store_true",
                        help="mutual TLS: a certificate authority and a certificate per participant; every "
                             "endpoint tls/HOST:PORT (for processes on several machines)")
    parser.add_argument("--hosts", default="", metavar="H1,H2",
                        help="with --tls: the router machine's names and addresses, as clients reach it (its "
                             "certificate's); the first is the clients' connect address")
    parser.add_argument("--port", type=int, default=DEFAULT_PORT, metavar="N", help=f"the router's port ({DEFAULT_PORT})")
    parser.add_argument("--listen", action="append", default=[], metavar="ENDPOINT",
                        help="replace the router's listen endpoint (default tcp/127.0.0.1:PORT; "
                             "with --tls, tls/0.0.0.0:PORT)")
    parser.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                        help="replace the clients' connect endpoint (default the router's)")
    parser.add_argument("--days", type=int, default=DEFAULT_DAYS, metavar="N", help="with --tls: certificates' validity")
    parser.add_argument("--replace", action="store_true",
                        help="DIR holds earlier credentials: replace them (the old ones stop working)")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    problem = name_problem(args.session)
    if problem is not None:
        raise UsageError(f"--session: {problem}")
    hosts = [h.strip() for h in args.hosts.split(",") if h.strip()]
    if args.tls and not hosts:
        raise UsageError("--tls needs --hosts: the names or addresses the router is reached at")
    if hosts and not args.tls:
        raise UsageError("--hosts is for --tls")
    if not 0 < args.port < 65536:
        raise UsageError("--port must be 1-65535")
    scenario = resolve_scenario(args.scenario)
    try:
        # The scenario's external robots are on bodies of their own, --nao or not.
        nao = list(dict.fromkeys([*scenario.external_robots, *args.nao]))
        made = make_credentials(args.out, args.session, [r.name for r in scenario.robots], nao=nao,
                                tls_hosts=hosts, listen=args.listen, connect=args.connect, port=args.port,
                                days=args.days, replace=args.replace, scenario=scenario.name)
    except (CredentialsError, ValueError) as exc:
        raise UsageError(str(exc)) from None
    layout = "user/password + access control" + (" over mutual TLS" if made.tls else "")
    print(f"credentials of session {made.session} ({layout}) in {made.directory}, readable by you only:")
    print(f"  router   pursuit router --config {made.router}    (listens on {', '.join(made.listen)})")
    for name, path in made.clients.items():
        print(f"  {name:<{max(map(len, made.clients))}}  --config {path}")
    print(f"what each may do: {made.directory / 'access.md'}; copy a client's file only to the machine that runs it")
    return 0
