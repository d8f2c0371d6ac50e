"""A session's credentials on disk: the router's config, its users file, one client config
per participant and, for mutual TLS, the certificates.

    DIR/router.json5        the router: listen endpoint, the users file, access control
                            (deploy.access.rules) and, with TLS, its certificate and key
    DIR/router.users        user:password per line (Zenoh's usrpwd dictionary)
    DIR/<participant>.json5 a client: the router's endpoint, its user and password and,
                            with TLS, the authority, its certificate and key inline, so that
                            one file is all a robot needs
    DIR/tls/*.pem           with TLS: the authority's and every participant's certificate
                            (public; for inspection, the configs hold their own copies)
    DIR/access.md           what each participant may do (no secret)
    DIR/.gitignore          ``*``: nothing of DIR is ever committed, wherever DIR is

The directory is made readable by its owner only (0700) and every file in it 0600. Passwords
are 32 random URL-safe characters (`secrets`), new at every call: making credentials again
replaces all of them.
"""

from __future__ import annotations

import base64
import json
import os
import secrets
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable

from deploy.access.certificates import DEFAULT_DAYS, Authority
from deploy.access.rules import Subject, access_control, session_subjects
from deploy.access.table import access_table
from messages.keys import Keys

DEFAULT_PORT = 7447
PASSWORD_BYTES = 24  # 32 characters
ROUTER = "router"
GITIGNORE = "*\n"
SCOUTING = {"multicast": {"enabled": False}, "gossip": {"enabled": False}}


class CredentialsError(ValueError):
    """Credentials cannot be made as asked; the text says why."""


@dataclass(frozen=True)
class Credentials:
    """Where one session's credentials were written."""

    directory: Path
    session: str
    router: Path
    users: Path
    clients: dict[str, Path]  # by participant name (world, agent-red, ...)
    subjects: tuple[Subject, ...]
    tls: bool
    listen: tuple[str, ...]
    connect: tuple[str, ...]
    certificates: dict[str, Path] = field(default_factory=dict)

    def client(self, name: str) -> Path:
        try:
            return self.clients[name]
        except KeyError:
            raise KeyError(f"no participant {name!r}; there are {', '.join(self.clients)}") from None


def default_endpoints(tls_hosts: Iterable[str], port: int) -> tuple[list[str], list[str]]:
    """Listen and connect endpoints: loopback TCP on one machine; with TLS, every interface
    and the first of the router's names."""
    hosts = list(tls_hosts)
    if hosts:
        return [f"tls/0.0.0.0:{port}"], [f"tls/{_endpoint_host(hosts[0])}:{port}"]
    return [f"tcp/127.0.0.1:{port}"], [f"tcp/127.0.0.1:{port}"]


def _endpoint_host(host: str) -> str:
    return f"[{host}]" if ":" in host else host


def make_credentials(out: Path, session: str, robots: Iterable[str], *, nao: Iterable[str] = (),
                     tls_hosts: Iterable[str] = (), listen: Iterable[str] = (), connect: Iterable[str] = (),
                     port: int = DEFAULT_PORT, days: int = DEFAULT_DAYS, replace: bool = False,
                     scenario: str = "") -> Credentials:
    """Write a session's credentials into ``out`` (see the module's docstring). ``tls_hosts``:
    the names and addresses the router is reached at (its certificate's); none, no TLS.
    ``listen`` / ``connect`` replace the default endpoints. An existing non-empty ``out`` is
    refused unless ``replace``."""
    keys = Keys(session)
    try:
        subjects = session_subjects(keys, robots, nao)
    except ValueError as exc:
        raise CredentialsError(str(exc)) from None
    hosts = list(tls_hosts)
    tls = bool(hosts)
    default_listen, default_connect = default_endpoints(hosts, port)
    listen = list(listen) or default_listen
    connect = list(connect) or default_connect
    for endpoint in (*listen, *connect):
        if endpoint.startswith("tls/") != tls:
            raise CredentialsError(f"endpoint {endpoint}: " + ("with TLS every endpoint is tls/HOST:PORT" if tls else
                                                                "tls/ endpoints need the router's names (--tls --hosts)"))
    out = _prepare(out, replace)
    users = out / f"{ROUTER}.users"
    passwords = {subject.name: secrets.token_urlsafe(PASSWORD_BYTES) for subject in subjects}
    _write(users, "".join(f"{name}:{password}\n" for name, password in passwords.items()))
    described = f"session {session}" + (f", scenario {scenario}" if scenario else "")
    router_tls: dict = {}
    client_tls: dict[str, dict] = {}
    certificates: dict[str, Path] = {}
    if tls:
        authority = Authority(f"pursuit {session} authority", days)
        (out / "tls").mkdir(mode=0o700, exist_ok=True)
        certificates["authority"] = _write(out / "tls" / "authority.pem", authority.certificate_pem)
        ca = _b64(authority.certificate_pem)
        issued = authority.issue(ROUTER, server_hosts=hosts)
        certificates[ROUTER] = _write(out / "tls" / f"{ROUTER}.pem", issued.certificate)
        router_tls = {"root_ca_certificate_base64": ca, "listen_certificate_base64": _b64(issued.certificate),
                      "listen_private_key_base64": _b64(issued.private_key), "enable_mtls": True}
        for subject in subjects:
            issued = authority.issue(subject.name)
            certificates[subject.name] = _write(out / "tls" / f"{subject.name}.pem", issued.certificate)
            client_tls[subject.name] = {
                "root_ca_certificate_base64": ca, "connect_certificate_base64": _b64(issued.certificate),
                "connect_private_key_base64": _b64(issued.private_key), "enable_mtls": True,
                "verify_name_on_connect": True}
    router_config = {
        "mode": "router", "listen": {"endpoints": listen}, "scouting": SCOUTING,
        "transport": {"auth": {"usrpwd": {"dictionary_file": str(users)}},
                      **({"link": {"tls": router_tls}} if tls else {})},
        "access_control": access_control(subjects, tls),
    }
    router = _write(out / f"{ROUTER}.json5", _json5(
        [f"The router of {described}, made by `pursuit credentials`: SECRET (do not commit or share).",
         "Every process is a client of it; it admits only the users of " + users.name + ("" if not tls else
         " holding a certificate of this session's authority") + ",",
         "and lets each do only what access_control below allows (access.md lists it).",
         f"Start it with: pursuit router --config {out / (ROUTER + '.json5')}"], router_config))
    clients = {}
    for subject in subjects:
        config = {
            "mode": "client", "connect": {"endpoints": connect}, "scouting": SCOUTING,
            "transport": {"auth": {"usrpwd": {"user": subject.name, "password": passwords[subject.name]}},
                          **({"link": {"tls": client_tls[subject.name]}} if tls else {})},
        }
        clients[subject.name] = _write(out / f"{subject.name}.json5", _json5(
            [f"{subject.name} of {described} ({subject.what}), made by `pursuit credentials`:",
             "SECRET: its password" + (" and private key" if tls else "") + " let anyone act as " + subject.name + ".",
             "Copy it only to the machine that runs " + subject.name + ", pass it with --config FILE."], config))
    _write(out / "access.md", f"# Access of {described}\n\nKeys under `{keys.prefix}/`.\n\n"
           + access_table(subjects, keys) + "\n")
    return Credentials(directory=out, session=session, router=router, users=users, clients=clients,
                       subjects=subjects, tls=tls, listen=tuple(listen), connect=tuple(connect),
                       certificates=certificates)


def _prepare(out: Path, replace: bool) -> Path:
    out = Path(out).resolve()
    if out.exists():
        if not out.is_dir():
            raise CredentialsError(f"{out} exists and is not a directory")
        present = [path for path in out.rglob("*") if path.is_file() or path.is_symlink()]
        if present and not replace:
            raise CredentialsError(f"{out} is not empty: pass --replace to make new credentials there "
                                   "(the old ones stop working)")
        foreign = [path for path in present if not _written_here(path.relative_to(out))]
        if foreign:
            raise CredentialsError(f"{out} holds files that `pursuit credentials` does not write "
                                   f"({', '.join(str(p.relative_to(out)) for p in foreign[:3])}): not replacing it")
        for path in present:
            path.unlink()
        out.chmod(0o700)
    else:
        out.mkdir(mode=0o700, parents=True)
    _write(out / ".gitignore", GITIGNORE)
    return out


def _written_here(relative: Path) -> bool:
    """Whether a file of a credentials directory is one this module writes."""
    parts = relative.parts
    if len(parts) == 1:
        return parts[0] in (".gitignore", "access.md", f"{ROUTER}.users") or relative.suffix == ".json5"
    return len(parts) == 2 and parts[0] == "tls" and relative.suffix == ".pem"


def _write(path: Path, content: str | bytes) -> Path:
    """A new file readable by its owner only (created 0600, never first readable by others)."""
    data = content.encode() if isinstance(content, str) else content
    descriptor = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(descriptor, "wb") as file:
        file.write(data)
    return path


def _b64(pem: bytes) -> str:
    return base64.b64encode(pem).decode()


def _json5(comment: list[str], config: dict) -> str:
    return "".join(f"// {line}\n" for line in comment) + json.dumps(config, indent=2) + "\n"
