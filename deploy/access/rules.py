"""Who may do what on one session's keys: the rules the router enforces.

Every process of a run is a client of one router (the star), and the router checks every
message that passes through it against Zenoh's access control: a message is let through
only if a rule allows it (`default_permission: "deny"`), and each rule names the message
kinds, the direction (``ingress``: from that participant into the router; ``egress``: from
the router to it) and key expressions that must *include* the message's key. So a
participant holds exactly the grants below, one `Grant` per thing it does:

    publishes K      ingress put on K
    subscribes K     ingress declare_subscriber on the expression it declares (may be wider,
                     e.g. the world's ``command/*``), egress put on K only: the router hands
                     it nothing else, whatever it declared
    asks K           ingress query on K, egress reply on K
    answers K        ingress declare_queryable on its expression, egress query on K,
                     ingress reply on K
    announces K      ingress liveliness_token on K
    watches K        ingress declare_liveliness_subscriber on its expression, egress
                     liveliness_token on K

plus, for whoever publishes or asks, egress declare_subscriber / declare_queryable on all
the session's keys: a client sends a sample only when it knows of a subscriber for it, and
a declared querier a query only when it knows of a queryable, so it must hear of the
others' declarations, whose expressions (the recorder's ``**``, the world's ``command/*``
and ``los/*``) no rule on its own keys includes. That tells it which keys someone reads or
answers, never what is on them.

The participants (`session_subjects`): the world, one agent per robot, the recorder, the
launcher and, per robot on a real body (``nao``), that body's bridge and its pose source.
Names are the Zenoh usernames (and certificate common names with TLS): ``world``,
``agent-<robot>``, ``body-<robot>``, ``pose-<robot>``, ``recorder``, ``launcher``.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum
from typing import Iterable

from messages.keys import Keys, Kind


class Does(StrEnum):
    PUBLISH = "publishes"
    SUBSCRIBE = "subscribes to"
    ASK = "asks"
    ANSWER = "answers"
    ANNOUNCE = "announces"  # a liveliness token
    WATCH = "watches"  # liveliness tokens, with their history


# Per kind of grant: the (flow, message) pairs on the messages' keys, and those on the
# key expression the participant declares.
ON_KEYS: dict[Does, tuple[tuple[str, str], ...]] = {
    Does.PUBLISH: (("ingress", "put"),),
    Does.SUBSCRIBE: (("egress", "put"),),
    Does.ASK: (("ingress", "query"), ("egress", "reply")),
    Does.ANSWER: (("egress", "query"), ("ingress", "reply")),
    Does.ANNOUNCE: (("ingress", "liveliness_token"),),
    Does.WATCH: (("egress", "liveliness_token"),),
}
ON_DECLARED: dict[Does, tuple[tuple[str, str], ...]] = {
    Does.PUBLISH: (("egress", "declare_subscriber"),),
    Does.SUBSCRIBE: (("ingress", "declare_subscriber"),),
    Does.ASK: (("egress", "declare_queryable"),),
    Does.ANSWER: (("ingress", "declare_queryable"),),
    Does.ANNOUNCE: (),
    Does.WATCH: (("ingress", "declare_liveliness_subscriber"),),
}


@dataclass(frozen=True)
class Grant:
    does: Does
    keys: tuple[str, ...]  # the keys of the messages themselves
    declared: tuple[str, ...]  # what the declarations may name (ON_DECLARED)


@dataclass(frozen=True)
class Subject:
    """One participant: its name (username, file name, certificate common name), what it
    is, and what it may do."""

    name: str
    what: str  # one line for the table
    grants: tuple[Grant, ...]


class _Grants:
    """Builds one subject's grants with the session's keys."""

    def __init__(self, keys: Keys) -> None:
        self.keys = keys
        self.grants: list[Grant] = []

    def add(self, does: Does, keys: Iterable[str], declared: Iterable[str] | None = None) -> _Grants:
        keys = tuple(keys)
        if keys:
            if declared is None:
                declared = keys
            self.grants.append(Grant(does, keys, tuple(declared)))
        return self

    def done(self) -> tuple[Grant, ...]:
        """The grants, a publisher's and an asker's with the declarations it must hear of."""
        everything = (self.keys.everything(),)
        return tuple(Grant(g.does, g.keys, everything if g.does in (Does.PUBLISH, Does.ASK) else g.declared)
                     for g in self.grants)


def session_subjects(keys: Keys, robots: Iterable[str], nao: Iterable[str] = ()) -> tuple[Subject, ...]:
    """The participants of a session with these robots; those in ``nao`` have a real
    body (a NAO bridge and a pose source), the world simulates the others."""
    robots = tuple(robots)
    nao = tuple(nao)
    unknown = sorted(set(nao) - set(robots))
    if unknown:
        raise ValueError(f"not robots of the scenario: {', '.join(unknown)}")
    simulated = tuple(r for r in robots if r not in nao)
    k = keys
    subjects = [Subject(
        "world",
        "simulates the bodies of " + (", ".join(simulated) or "no robot") + "; the sensing oracle; the episode",
        _Grants(k)
        .add(Does.PUBLISH, [*(k.sensors(r) for r in simulated), k.world_state(), k.world_progress(), k.world_events(),
                             k.episode()])
        .add(Does.SUBSCRIBE, [k.command(r) for r in simulated], [k.every(Kind.COMMAND)])
        .add(Does.SUBSCRIBE, [k.pose(r) for r in nao], [k.every(Kind.POSE)])
        .add(Does.ANSWER, [k.los_query(r) for r in robots], [k.every(Kind.LOS)])
        .add(Does.ANSWER, [k.obstacle_query(r) for r in robots], [k.every(Kind.OBSTACLE)])
        .add(Does.ANSWER, [k.episode()])
        .add(Does.ANNOUNCE, [k.tokens_of("world")])
        .add(Does.WATCH, [k.every_token()])
        .done())]
    for r in robots:
        subjects.append(Subject(
            f"agent-{r}", f"{r}'s controller",
            _Grants(k)
            .add(Does.PUBLISH, [k.command(r), k.plan(r), k.status(r)])
            .add(Does.SUBSCRIBE, [k.sensors(r)])
            .add(Does.ASK, [k.los_query(r), k.obstacle_query(r)])
            .add(Does.ANNOUNCE, [k.liveliness("agent", r)])
            .add(Does.WATCH, [k.tokens_of("world")])
            .done()))
    for r in nao:
        subjects.append(Subject(
            f"body-{r}", f"{r}'s NAO bridge (its body)",
            _Grants(k)
            .add(Does.PUBLISH, [k.sensors(r), k.body(r)])
            .add(Does.SUBSCRIBE, [k.command(r)])
            .add(Does.ANNOUNCE, [k.liveliness("body", r)])
            .add(Does.WATCH, [k.tokens_of("world"), k.liveliness("agent", r)])
            .done()))
        subjects.append(Subject(
            f"pose-{r}", f"{r}'s pose source (a tracker, or its odometry from its plan)",
            _Grants(k).add(Does.PUBLISH, [k.pose(r)]).add(Does.SUBSCRIBE, [k.plan(r)]).done()))
    subjects.append(Subject(
        "recorder", "records everything of the session; only listens",
        _Grants(k)
        .add(Does.SUBSCRIBE, [k.everything()])
        .add(Does.ASK, [k.episode()])
        .add(Does.ANNOUNCE, [k.tokens_of("recorder")])
        .add(Does.WATCH, [k.every_token()])
        .done()))
    subjects.append(Subject(
        "launcher", "`pursuit run`'s progress line and summary",
        _Grants(k)
        .add(Does.SUBSCRIBE, [k.world_progress(), k.world_events()])
        .add(Does.SUBSCRIBE, [k.status(r) for r in robots], [k.every(Kind.STATUS)])
        .add(Does.ANNOUNCE, [k.tokens_of("launcher")])
        .add(Does.WATCH, [k.tokens_of("recorder")])  # a NAO's body starts once the recording has
        .done()))
    return tuple(subjects)


def access_control(subjects: Iterable[Subject], tls: bool = False) -> dict:
    """Zenoh's `access_control` section for these subjects: one rule per subject, flow and
    message kind, each subject matched by its username (and, with ``tls``, also by its
    certificate's common name: both must match)."""
    rules, subject_entries, policies = [], [], []
    for subject in subjects:
        keys_by: dict[tuple[str, str], list[str]] = {}
        for grant in subject.grants:
            for pairs, keys in ((ON_KEYS[grant.does], grant.keys), (ON_DECLARED[grant.does], grant.declared)):
                for pair in pairs:
                    listed = keys_by.setdefault(pair, [])
                    listed.extend(key for key in keys if key not in listed)
        ids = []
        for (flow, message), keys in sorted(keys_by.items()):
            rule_id = f"{subject.name}:{flow}:{message}"
            rules.append({"id": rule_id, "permission": "allow", "flows": [flow], "messages": [message],
                          "key_exprs": keys})
            ids.append(rule_id)
        entry = {"id": subject.name, "usernames": [subject.name]}
        if tls:
            entry["cert_common_names"] = [subject.name]
        subject_entries.append(entry)
        policies.append({"id": subject.name, "rules": ids, "subjects": [subject.name]})
    return {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subject_entries,
            "policies": policies}
