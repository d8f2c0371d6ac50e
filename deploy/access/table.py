"""The access rules as a Markdown table, from the same `Subject`s the router's rules come
from (deploy/zenoh/README.md holds one; a test keeps it current)."""

from __future__ import annotations

from typing import Iterable

from deploy.access.rules import Does, Subject
from messages.keys import Keys

COLUMNS = (Does.PUBLISH, Does.SUBSCRIBE, Does.ASK, Does.ANSWER, Does.ANNOUNCE, Does.WATCH)


def _short(key: str, keys: Keys) -> str:
    return "`" + (key[len(keys.prefix) + 1:] if key.startswith(keys.prefix + "/") else key) + "`"


def _cell(subject: Subject, does: Does, keys: Keys) -> str:
    parts = []
    for grant in subject.grants:
        if grant.does != does:
            continue
        text = ", ".join(_short(key, keys) for key in grant.keys)
        if does in (Does.SUBSCRIBE, Does.ANSWER, Does.WATCH) and grant.declared != grant.keys:
            text += " (declared as " + ", ".join(_short(key, keys) for key in grant.declared) + ")"
        parts.append(text)
    return "; ".join(parts) or "-"


def access_table(subjects: Iterable[Subject], keys: Keys) -> str:
    """One row per participant; keys relative to the session's prefix."""
    lines = ["| participant | " + " | ".join(does.value for does in COLUMNS) + " |",
             "|---" * (len(COLUMNS) + 1) + "|"]
    for subject in subjects:
        cells = [f"`{subject.name}`: {subject.what}"] + [_cell(subject, does, keys) for does in COLUMNS]
        lines.append("| " + " | ".join(cell.replace("|", "\\|") for cell in cells) + " |")
    lines += ["", "Keys are relative to the session's prefix, `pursuit/@v<schema>/<session>/`. Whoever publishes or asks also hears of the others' "
              "subscriptions or queryables (egress declare_subscriber, declare_queryable on `**`): a client sends "
              "a sample or a declared querier's query only where it knows of a reader. "
              "Everything else is refused: no delete, no liveliness query, nothing by an unknown user."]
    return "\n".join(lines)
