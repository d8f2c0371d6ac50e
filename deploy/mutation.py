"""Mutation testing of the control core and the sensing oracle (`pursuit bench mutation`).

mutmut (a test dependency) makes small changes ("mutants") to a module — a flipped
comparison, a changed constant, a dropped argument — and runs, for each, the module's tests
that reach the changed function. A mutant the tests notice is killed; one they do not
notice survived: a hole in the tests, or a change that cannot alter behaviour (an
equivalent mutant). deploy/MUTATION.md lists the survivors with the reason for each.

Each module of `[tool.pursuit.mutation]` in pyproject.toml is mutated on its own, against
the fast tests listed with it, in a scratch copy of its package under `.mutation/<module>/`
(mutmut reads its settings from the working directory's pyproject.toml and mutates what
lies below it). mutmut keeps its results there and re-runs only what changed since. The
run is long (minutes per module on two cores), so it is a benchmark, not a test. The score
per module is

    (killed + timeout) / (every mutant checked, survivors and mutants no test reaches included)

A mutant that made a test hang past mutmut's timeout counts as killed: the hang is noticed.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tomllib
from collections import Counter
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SCRATCH = REPO / ".mutation"
KILLED = ("killed", "timeout", "caught by type check", "segfault")
NOT_RUN = ("not checked", "skipped", "check was interrupted by user")
# Fail fast (the first failing test kills a mutant), leave nothing behind in the copy, and
# draw the same property-test examples for every mutant (a kill does not depend on luck).
PYTEST_ARGS = ["-x", "-q", "-p", "no:cacheprovider", "--hypothesis-seed=0"]


def mutated_modules(repo: Path = REPO) -> dict[str, list[str]]:
    """Module path -> its test files: `[tool.pursuit.mutation]` of pyproject.toml."""
    return tomllib.loads((repo / "pyproject.toml").read_text())["tool"]["pursuit"]["mutation"]


def mutant_prefix(module: str) -> str:
    """mutmut's name prefix for a module's mutants (robot_agent/swing.py -> robot_agent.swing.)."""
    return module.removesuffix(".py").replace("/", ".") + "."


def scratch_for(module: str) -> Path:
    return SCRATCH / module.removesuffix(".py").replace("/", ".")


def _toml_list(items: list[str]) -> str:
    return "[" + ", ".join(json.dumps(item) for item in items) + "]"


def prepare(module: str, tests: list[str], repo: Path = REPO) -> Path:
    """The scratch project for one module: its package and the tests, as they are now, and
    a pyproject.toml that tells mutmut what to mutate and which tests to run."""
    work = scratch_for(module)
    package = module.split("/")[0]
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc")
    for tree in (package, "tests"):
        shutil.copytree(repo / tree, work / tree, dirs_exist_ok=True, ignore=ignore)
    pytest_options = tomllib.loads((repo / "pyproject.toml").read_text())["tool"]["pytest"]["ini_options"]
    (work / "pyproject.toml").write_text(
        "[tool.pytest.ini_options]\n"
        + "".join(f"{key} = {json.dumps(value)}\n" for key, value in pytest_options.items() if key != "testpaths")
        + "\n[tool.mutmut]\n"
        + f"source_paths = {_toml_list([package])}\n"
        + f"only_mutate = {_toml_list([module])}\n"
        + f"pytest_add_cli_args_test_selection = {_toml_list(tests)}\n"
        + f"pytest_add_cli_args = {_toml_list(PYTEST_ARGS)}\n")
    return work


def run_module(module: str, tests: list[str], max_children: int, repo: Path = REPO) -> int:
    """Run mutmut on one module's mutants; its exit code. Progress goes to stderr."""
    work = prepare(module, tests, repo)
    mutmut = Path(sys.executable).with_name("mutmut")
    command = [str(mutmut), "run", "--max-children", str(max_children), mutant_prefix(module) + "*"]
    done = subprocess.run(command, cwd=work, stdout=sys.stderr, stderr=sys.stderr,
                          env={**os.environ, "PYTHONDONTWRITEBYTECODE": "1"})
    return done.returncode


def module_score(module: str) -> dict:
    """The counts of one module's last mutation run (from mutmut's records)."""
    from mutmut.stats import status_by_exit_code

    meta = scratch_for(module) / "mutants" / (module + ".meta")
    if not meta.exists():
        return {"module": module, "error": "no mutation results: run it first"}
    exit_codes = json.loads(meta.read_text())["exit_code_by_key"]
    statuses = {name: status_by_exit_code[code] for name, code in exit_codes.items()}
    counts = Counter(statuses.values())
    killed = sum(counts[s] for s in KILLED)
    checked = sum(n for status, n in counts.items() if status not in NOT_RUN)
    return {
        "module": module,
        "mutants": len(statuses),
        "killed": counts["killed"] + counts["caught by type check"] + counts["segfault"],
        "timeout": counts["timeout"],
        "survived": counts["survived"],
        "no_tests": counts["no tests"],
        "suspicious": counts["suspicious"],
        "not_run": sum(counts[s] for s in NOT_RUN),
        "score": round(killed / checked, 4) if checked else None,
        "survivors": sorted(name for name, status in statuses.items() if status in ("survived", "no tests", "suspicious")),
    }


def bench_mutation(modules: tuple[str, ...] | None = None, run: bool = True, max_children: int = 1,
                   repo: Path = REPO) -> dict:
    """Mutation scores per module (every mutated module unless ``modules`` names some),
    after running mutmut on them unless ``run`` is false (then the last results)."""
    known = mutated_modules(repo)
    chosen = modules or tuple(known)
    unknown = [m for m in chosen if m not in known]
    if unknown:
        raise ValueError(f"not mutated: {unknown} (pyproject.toml [tool.pursuit.mutation] lists {list(known)})")
    results = []
    for module in chosen:
        code = run_module(module, known[module], max_children, repo) if run else 0
        score = module_score(module)
        if code:
            score["mutmut_exit_code"] = code
        results.append(score)
    return {"benchmark": "mutation", "modules": results}
