"""The documentation a newcomer reads first: its links lead somewhere, and every `pursuit`
command line it shows is one the command line accepts, so the pages cannot drift from the
code unnoticed."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest

from deploy.cli import COMMANDS, build_parser

REPO = Path(__file__).resolve().parents[1]
PAGES = [REPO / "README.md", REPO / "deploy" / "DESIGN.md", REPO / "deploy" / "BENCHMARKS.md",
         REPO / "deploy" / "zenoh" / "README.md", REPO / "robot_agent" / "bridge" / "README.md"]
LINK = re.compile(r"\]\(([^)\s]+)\)")
DIARY = re.compile(r"\b(session \d|sitting|tried and dropped|the brief|the notes)\b", re.IGNORECASE)


def code_blocks(text: str) -> list[str]:
    return re.findall(r"^```[^\n]*\n(.*?)^```", text, flags=re.MULTILINE | re.DOTALL)


def command_lines(text: str) -> list[str]:
    """The `pursuit` invocations in a page's code blocks, continuation lines joined and
    comments dropped."""
    lines = []
    for block in code_blocks(text):
        joined = re.sub(r"\\\n\s*", " ", block)
        for line in joined.splitlines():
            line = line.split("#", 1)[0].strip()
            words = line.split()
            if words and words[0] in ("pursuit", "./deploy/pursuit"):
                lines.append(line)
    return lines


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(REPO)))
def test_every_relative_link_of_a_page_leads_to_a_file(page):
    missing = [target for target in LINK.findall(page.read_text())
               if "://" not in target and not target.startswith("#")
               and not (page.parent / target.split("#", 1)[0]).exists()]
    assert not missing, f"{page.relative_to(REPO)} links to files that do not exist: {missing}"


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(REPO)))
def test_every_pursuit_command_line_shown_is_accepted(page):
    known = {command.name for command in COMMANDS}
    shown = command_lines(page.read_text())
    for line in shown:
        words = shlex.split(line)[1:]
        if words == ["test"] or words[:1] == ["test"]:
            continue  # ./deploy/pursuit test runs pytest, not a pursuit job
        assert words and words[0] in known, f"{page.name}: `{line}` names no pursuit command"
        try:
            build_parser(only=words[0]).parse_args(words)
        except SystemExit:
            pytest.fail(f"{page.name}: `{line}` is refused by `pursuit {words[0]}` (see its --help)")
    if page.name == "README.md" and page.parent == REPO:
        assert len(shown) >= 10, "the README's command lines were not found: the code-block parsing broke"


def test_the_readme_is_short_and_about_the_project():
    text = (REPO / "README.md").read_text()
    assert len(text.splitlines()) < 250
    assert not DIARY.findall(text), f"diary words in the README: {DIARY.findall(text)}"
    order = ["## Set-up", "## The demo", "## Architecture", "## Results", "## Across machines",
             "## Design decisions", "## Benchmarks"]
    places = [text.find(heading) for heading in order]
    assert all(p >= 0 for p in places) and places == sorted(places), f"README sections missing or out of order: {order}"
