"""`pursuit credentials`: the files it writes, the certificates, and what each participant
may do, checked against a real router on loopback (in this process) with the rules written
out here by hand from the access policy, not read from the code under test."""

from __future__ import annotations

import json
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest
import zenoh
from cryptography import x509
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from deploy.access.credentials import CredentialsError, make_credentials
from deploy.access.rules import Does, session_subjects
from deploy.access.table import access_table
from loopback import free_port
from messages.keys import PER_ROBOT_KINDS, SESSION_KINDS, Keys, Kind
from world_sim.zenoh_session import load_config, open_session

REPO = Path(__file__).resolve().parents[2]
REMOTE = zenoh.Locality.REMOTE
SETTLE_S = 0.5  # for declarations to reach the router and the other clients


def test_files_are_the_owner_s_only_and_never_committed(tmp_path):
    subprocess.run(["git", "init", "-q", str(tmp_path)], check=True)
    made = make_credentials(tmp_path / "c", "lab-1", ["red", "blue"], nao=["blue"])
    assert set(made.clients) == {"world", "agent-red", "agent-blue", "body-blue", "pose-blue", "recorder", "launcher"}
    assert stat.S_IMODE(made.directory.stat().st_mode) == 0o700
    files = [p for p in made.directory.rglob("*") if p.is_file()]
    assert {p.name for p in files} >= {"router.json5", "router.users", "access.md", ".gitignore", "agent-red.json5"}
    for path in files:
        assert stat.S_IMODE(path.stat().st_mode) == 0o600, path
    assert (made.directory / ".gitignore").read_text() == "*\n"
    subprocess.run(["git", "add", "-A"], cwd=tmp_path, check=True)  # a careless commit of everything here
    staged = subprocess.run(["git", "status", "--porcelain"], cwd=tmp_path, capture_output=True, text=True, check=True)
    assert staged.stdout == "", staged.stdout
    users = dict(line.split(":") for line in made.users.read_text().splitlines())
    assert set(users) == set(made.clients) and len(set(users.values())) == len(users)
    assert all(len(password) >= 32 for password in users.values())
    red = load_config(made.client("agent-red"))
    assert json.loads(red.get_json("transport/auth/usrpwd/password")) == users["agent-red"]
    assert json.loads(load_config(made.router).get_json("access_control/default_permission")) == "deny"


def test_an_existing_directory_is_replaced_only_when_asked_and_only_if_it_holds_credentials(tmp_path):
    first = make_credentials(tmp_path / "c", "lab-1", ["red"])
    old = first.users.read_text()
    with pytest.raises(CredentialsError, match="not empty"):
        make_credentials(tmp_path / "c", "lab-1", ["red"])
    second = make_credentials(tmp_path / "c", "lab-1", ["red"], replace=True)
    assert second.users.read_text() != old
    (tmp_path / "c" / "notes.txt").write_text("mine")
    with pytest.raises(CredentialsError, match="does not write"):
        make_credentials(tmp_path / "c", "lab-1", ["red"], replace=True)
    assert (tmp_path / "c" / "notes.txt").read_text() == "mine"
    with pytest.raises(CredentialsError, match="not robots of the scenario: green"):
        make_credentials(tmp_path / "d", "lab-1", ["red"], nao=["green"])
    with pytest.raises(CredentialsError, match="tls/ endpoints need"):
        make_credentials(tmp_path / "e", "lab-1", ["red"], listen=["tls/127.0.0.1:7447"])


def test_tls_certificates_name_each_participant_and_chain_to_the_session_s_authority(tmp_path):
    made = make_credentials(tmp_path / "c", "lab-1", ["red", "blue"], tls_hosts=["lab-pc.local", "10.0.0.5"])
    assert made.connect == ("tls/lab-pc.local:7447",) and made.listen == ("tls/0.0.0.0:7447",)
    authority = x509.load_pem_x509_certificate(made.certificates["authority"].read_bytes())
    for name, path in made.certificates.items():
        text = path.read_bytes()
        assert b"PRIVATE KEY" not in text, path  # keys live only inside their configs
        if name == "authority":
            continue
        certificate = x509.load_pem_x509_certificate(text)
        certificate.verify_directly_issued_by(authority)
        assert certificate.subject.get_attributes_for_oid(NameOID.COMMON_NAME)[0].value == name
        usage = certificate.extensions.get_extension_for_class(x509.ExtendedKeyUsage).value
        if name == "router":
            assert list(usage) == [ExtendedKeyUsageOID.SERVER_AUTH]
            names = certificate.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
            assert names.get_values_for_type(x509.DNSName) == ["lab-pc.local"]
            assert [str(a) for a in names.get_values_for_type(x509.IPAddress)] == ["10.0.0.5"]
        else:
            assert list(usage) == [ExtendedKeyUsageOID.CLIENT_AUTH]
    red = load_config(made.client("agent-red"))
    assert json.loads(red.get_json("transport/link/tls/enable_mtls")) is True
    subjects = {entry["id"]: entry for entry in json.loads(load_config(made.router).get_json("access_control/subjects"))}
    assert subjects["agent-red"]["usernames"] == subjects["agent-red"]["cert_common_names"] == ["agent-red"]


def test_the_command_line_writes_them_and_explains_mistakes(tmp_path):
    cli = [sys.executable, "-m", "deploy.cli", "credentials", "--scenario", "open", "--session", "lab-1"]
    done = subprocess.run([*cli, "--out", str(tmp_path / "c")], cwd=REPO, capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert "agent-red" in done.stdout and (tmp_path / "c" / "agent-blue.json5").exists()
    refused = subprocess.run([*cli, "--out", str(tmp_path / "d"), "--tls"], cwd=REPO, capture_output=True, text=True,
                             timeout=60)
    assert refused.returncode == 2 and "--tls needs --hosts" in refused.stderr
    assert not (tmp_path / "d").exists()


def test_the_readme_s_table_is_the_one_the_rules_make():
    """deploy/zenoh/README.md shows the table of a two-robot session with blue on a NAO;
    regenerate it with: python -c 'from tests.deploy.test_credentials import readme_table; print(readme_table())'."""
    readme = (REPO / "deploy" / "zenoh" / "README.md").read_text()
    assert readme_table() in readme, "deploy/zenoh/README.md's access table differs from the rules: regenerate it"


def readme_table() -> str:
    keys = Keys("lab-1")
    return access_table(session_subjects(keys, ["red", "blue"], nao=["blue"]), keys)


def test_the_rules_give_each_session_wide_kind_to_exactly_its_route_s_participants():
    """The world's kinds (the ground truth, the progress, the events, the episode): only the
    participants their Route names publish and read them. The launcher reads the progress,
    never the ground truth."""
    keys = Keys("lab-1")
    subjects = session_subjects(keys, ["red", "blue"], nao=["blue"])
    for kind in SESSION_KINDS:
        if not kind.route.carries:
            continue
        key = zenoh.KeyExpr(keys.key(kind))
        granted = {does: {s.name for s in subjects for g in s.grants if g.does == does
                          and any(zenoh.KeyExpr(k).includes(key) for k in g.keys)}
                   for does in (Does.PUBLISH, Does.SUBSCRIBE)}
        assert granted == {Does.PUBLISH: set(kind.route.publishers), Does.SUBSCRIBE: set(kind.route.readers)}, kind
    assert "launcher" not in Kind.WORLD_STATE.route.readers and "launcher" in Kind.WORLD_PROGRESS.route.readers


def test_the_rules_give_each_robots_kinds_to_exactly_its_route_s_participants():
    """Each robot's kinds (sensors, command, plan, status, body, pose): only that robot's
    participants of the roles its Route names, and the session-wide ones it names, publish
    and read them; the world is the body of a robot it simulates. Blue on a NAO (its bridge
    `body-blue` and its pose source, the role `tracker`), red simulated."""
    keys = Keys("lab-1")
    subjects = session_subjects(keys, ["red", "blue"], nao=["blue"])

    def role(name: str, robot: str, kind: Kind) -> str:
        if name == "world" and kind in (Kind.SENSORS, Kind.COMMAND):
            return "body"
        for prefix, named in (("agent", "agent"), ("body", "body"), ("pose", "tracker")):
            if name == f"{prefix}-{robot}":
                return named
        assert "-" not in name, f"{name} holds a grant on {robot}'s {kind}"
        return name

    for robot in ("red", "blue"):
        for kind in PER_ROBOT_KINDS:
            if not kind.route.carries or (kind is Kind.BODY and robot == "red") or (kind is Kind.POSE and robot == "red"):
                continue  # a simulated robot has no bridge and no pose source
            key = zenoh.KeyExpr(keys.key(kind, robot))
            granted = {does: {role(s.name, robot, kind) for s in subjects for g in s.grants if g.does == does
                              and any(zenoh.KeyExpr(k).includes(key) for k in g.keys)}
                       for does in (Does.PUBLISH, Does.SUBSCRIBE)}
            absent = {"tracker"} if robot == "red" else set()  # no pose source reads a simulated robot's plan
            assert granted == {Does.PUBLISH: set(kind.route.publishers) - absent,
                               Does.SUBSCRIBE: set(kind.route.readers) - absent}, (robot, kind, granted)


# --- what each participant may do, on a real router ----------------------------------------------

# Red on a NAO (its bridge and pose source), blue simulated by the world.
PUBLISHERS = {  # key (under the prefix) -> who may publish it
    "sensors/red": {"body-red"}, "body/red": {"body-red"}, "pose/red": {"pose-red"},
    "command/red": {"agent-red"}, "plan/red": {"agent-red"}, "status/red": {"agent-red"},
    "sensors/blue": {"world"}, "command/blue": {"agent-blue"},
    "world/state": {"world"}, "world/progress": {"world"}, "world/events": {"world"}, "episode": {"world"},
}
READERS = {  # key -> who may subscribe to it (pose-red: an odometry relay reads the plan)
    "sensors/red": {"agent-red", "recorder"}, "body/red": {"recorder"}, "pose/red": {"world", "recorder"},
    "command/red": {"body-red", "recorder"}, "plan/red": {"recorder", "pose-red"}, "status/red": {"recorder", "launcher"},
    "sensors/blue": {"agent-blue", "recorder"}, "command/blue": {"world", "recorder"},
    # The launcher reads the progress, never the ground truth.
    "world/state": {"recorder"}, "world/progress": {"recorder", "launcher"}, "world/events": {"recorder", "launcher"},
    "episode": {"recorder"},
}
ASKERS = {"los/red": {"agent-red"}, "obstacle/red": {"agent-red"}, "los/blue": {"agent-blue"}, "episode": {"recorder"}}
PARTICIPANTS = ("world", "agent-red", "agent-blue", "body-red", "pose-red", "recorder", "launcher")


@pytest.fixture
def lab(tmp_path):
    """A router with the credentials of session lab-1 and one client session per participant
    (plus a second recorder session that watches), all in this process."""
    made = make_credentials(tmp_path / "c", "lab-1", ["red", "blue"], nao=["red"], port=free_port())
    router = zenoh.open(load_config(made.router))
    sessions = {}
    try:
        for name in (*PARTICIPANTS, "recorder"):
            key = name if name not in sessions else "observer"
            sessions[key] = open_session(load_config(made.client(name)), retry_s=10.0)
        yield Keys("lab-1"), sessions
    finally:
        for session in sessions.values():
            session.close()
        router.close()


def test_each_participant_publishes_only_its_own_keys(lab):
    keys, sessions = lab
    got: dict[str, set[str]] = {}

    def on_sample(sample: zenoh.Sample) -> None:
        got.setdefault(str(sample.key_expr), set()).add(sample.payload.to_string())

    observer = sessions["observer"].declare_subscriber(keys.everything(), on_sample, allowed_origin=REMOTE)  # noqa: F841
    time.sleep(SETTLE_S)
    for name in PARTICIPANTS:
        for key in PUBLISHERS:
            for _ in range(3):
                sessions[name].put(f"{keys.prefix}/{key}", name)
    time.sleep(SETTLE_S)
    for key, allowed in PUBLISHERS.items():
        assert got.get(f"{keys.prefix}/{key}", set()) == allowed, key


def test_each_participant_reads_only_what_it_may(lab):
    keys, sessions = lab
    got: set[tuple[str, str]] = set()

    def reader(name: str):
        return lambda sample: got.add((name, str(sample.key_expr)[len(keys.prefix) + 1:]))

    held = [sessions[name].declare_subscriber(f"{keys.prefix}/{key}", reader(name), allowed_origin=REMOTE)
            for name in PARTICIPANTS for key in READERS]
    held += [sessions[name].declare_subscriber(keys.everything(), reader(f"{name} **"), allowed_origin=REMOTE)
             for name in PARTICIPANTS]
    time.sleep(SETTLE_S)
    for key in READERS:
        (publisher,) = PUBLISHERS[key]
        for _ in range(3):
            sessions[publisher].put(f"{keys.prefix}/{key}", b"x")
    time.sleep(SETTLE_S)
    expected = {(name, key) for key, names in READERS.items() for name in names}
    expected |= {("recorder **", key) for key in READERS}  # only the recorder may subscribe to everything
    # A session hands what it receives to each of its own subscriptions that match: the
    # others' ** sees their own keys again, and nothing more.
    expected |= {(f"{name} **", key) for key, names in READERS.items() for name in names}
    assert got == expected
    assert len(held) == len(PARTICIPANTS) * (len(READERS) + 1)


def test_each_participant_asks_only_its_own_sensing_and_only_the_world_answers(lab):
    keys, sessions = lab
    answered_by: dict[str, str] = {}

    def answer(name: str):
        def on_query(query: zenoh.Query) -> None:
            query.reply(query.key_expr, name)
        return on_query

    held = [sessions[name].declare_queryable(f"{keys.prefix}/{kind}/*", answer(name), allowed_origin=REMOTE)
            for name in PARTICIPANTS for kind in ("los", "obstacle")]
    held += [sessions[name].declare_queryable(keys.episode(), answer(name), allowed_origin=REMOTE) for name in PARTICIPANTS]
    time.sleep(SETTLE_S)
    asked = set()
    for name in PARTICIPANTS:
        for key in ASKERS:
            for reply in sessions[name].get(f"{keys.prefix}/{key}", timeout=1.0, allowed_destination=REMOTE):
                if reply.ok is not None:
                    asked.add((name, key))
                    answered_by[key] = reply.ok.payload.to_string()
    assert asked == {(name, key) for key, names in ASKERS.items() for name in names if name != "world"}
    assert set(answered_by.values()) == {"world"}
    assert len(held) == 3 * len(PARTICIPANTS)


def test_with_tls_the_certificate_and_the_password_must_both_be_the_participant_s(tmp_path):
    """Blue's certificate with red's (right) password opens a session, which Zenoh then
    refuses everything: no ACL subject has both. No certificate: no session at all."""
    port = free_port()
    made = make_credentials(tmp_path / "c", "lab-1", ["red", "blue"], tls_hosts=["127.0.0.1"], port=port)
    keys = Keys("lab-1")
    router = zenoh.open(load_config(made.router))
    sessions = []
    try:
        world = open_session(load_config(made.client("world")), retry_s=10.0)
        red = open_session(load_config(made.client("agent-red")))
        sessions += [world, red]
        red_password = load_config(made.client("agent-red")).get_json("transport/auth/usrpwd/password")
        mixed_config = load_config(made.client("agent-blue"))
        mixed_config.insert_json5("transport/auth/usrpwd/user", json.dumps("agent-red"))
        mixed_config.insert_json5("transport/auth/usrpwd/password", red_password)
        mixed = open_session(mixed_config)
        sessions.append(mixed)
        got = {"red": 0, "mixed": 0}
        held = [red.declare_subscriber(keys.sensors("red"), lambda _: got.__setitem__("red", got["red"] + 1)),  # noqa: F841
                mixed.declare_subscriber(keys.sensors("red"), lambda _: got.__setitem__("mixed", got["mixed"] + 1))]
        time.sleep(SETTLE_S)
        for _ in range(5):
            world.put(keys.sensors("red"), b"x")
        time.sleep(SETTLE_S)
        assert got == {"red": 5, "mixed": 0}
        no_certificate = load_config(made.client("agent-red"))
        for key in ("connect_certificate_base64", "connect_private_key_base64"):
            no_certificate.insert_json5(f"transport/link/tls/{key}", "null")
        with pytest.raises(Exception, match="cannot open a zenoh session"):
            open_session(no_certificate)
    finally:
        for session in sessions:
            session.close()
        router.close()


def test_pursuit_run_makes_credentials_for_the_star_and_warns_that_the_others_are_open(tmp_path, caplog):
    from deploy.commands.router import enforces_access
    from deploy.launcher import Launcher, RunOptions
    from world_sim.scenario import load_scenario

    path = REPO / "deploy" / "scenarios" / "open.toml"
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    configs = {}
    for topology in ("star", "open-star", "peer"):
        options = RunOptions(scenario=load_scenario(path), scenario_path=path, fidelity="lip", out=tmp_path / topology,
                             topology=topology, progress=None)
        with caplog.at_level("WARNING", logger="launcher"):
            caplog.clear()
            router, clients = Launcher(options).zenoh_configs(endpoint)
        configs[topology] = (router, clients, [r.message for r in caplog.records])
    router, clients, warnings = configs["star"]
    assert warnings == [] and router.parent == tmp_path / "star" / "credentials"
    assert enforces_access(load_config(router))
    assert json.loads(load_config(router).get_json("listen/endpoints")) == [endpoint]
    assert set(clients) == {"world", "agent-red", "agent-blue", "recorder", "launcher"}
    users = {json.loads(load_config(p).get_json("transport/auth/usrpwd/user")) for p in clients.values()}
    assert users == set(clients)  # each process its own user
    for topology in ("open-star", "peer"):
        router, _, warnings = configs[topology]
        assert not enforces_access(load_config(router)) and len(warnings) == 1 and "OPEN" in warnings[0]
        assert not (tmp_path / topology / "credentials").exists()
