"""The packages' dependencies point one way: `robot_agent` and `world_sim` meet only
through `messages/` and the wire, `messages/` depends on nothing of ours, and only
`deploy/` (the process shells, the in-process harnesses) joins them. A robot runs
`robot_agent` where no world exists, so an import of `world_sim` there is a bug even
when the tests, which have every package installed, do not notice."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
OURS = ("messages", "robot_agent", "world_sim", "deploy")
FORBIDDEN = {
    "messages": {"robot_agent", "world_sim", "deploy"},
    "robot_agent": {"world_sim", "deploy"},
    "world_sim": {"robot_agent", "deploy"},
}


def imported_packages(path: Path) -> set[str]:
    found = set()
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            found.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.add(node.module.split(".")[0])
    return found & set(OURS)


@pytest.mark.parametrize("package", sorted(FORBIDDEN))
def test_a_package_imports_only_what_it_may(package):
    offences = {str(path.relative_to(ROOT)): sorted(imported_packages(path) & FORBIDDEN[package])
                for path in sorted((ROOT / package).rglob("*.py"))}
    offences = {path: names for path, names in offences.items() if names}
    assert not offences, f"{package} must not import {sorted(FORBIDDEN[package])}: {offences}"


def test_the_check_sees_an_offending_import(tmp_path):
    probe = tmp_path / "probe.py"
    probe.write_text("import os\nfrom world_sim.zenoh_session import open_session\nimport robot_agent.walking as w\n")
    assert imported_packages(probe) == {"world_sim", "robot_agent"}
