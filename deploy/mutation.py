"""Mutation testing of the control core and the sensing oracle (`pursuit bench mutation`).

mutmut (a test dependency) makes small changes ("mutants") to the modules listed under
`[tool.mutmut] only_mutate` in pyproject.toml — a flipped comparison, a changed constant,
a dropped argument — and runs, for each, the selected tests that reach the changed
function. A mutant the tests notice is killed; one they do not notice survived: either a
hole in the tests or a change that cannot alter behaviour (an equivalent mutant).
tests/MUTATION.md lists the survivors with the reason for each.

The run is long (minutes per module on two cores), so it is a benchmark, not a test, and
goes one module at a time; mutmut keeps its results under `mutants/` and re-runs only
mutants whose function changed since. The score per module is

    (killed + timeout) / (every mutant checked, survivors and mutants no test reaches included)

A mutant that made a test hang past mutmut's timeout counts as killed: the hang is noticed.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tomllib
from collections import Counter
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
KILLED = ("killed", "timeout", "caught by type check", "segfault")
NOT_RUN = ("not checked", "skipped", "check was interrupted by user")


def mutated_modules(repo: Path = REPO) -> tuple[str, ...]:
    """The modules the project mutates: `[tool.mutmut] only_mutate` of pyproject.toml."""
    config = tomllib.loads((repo / "pyproject.toml").read_text())["tool"]["mutmut"]
    return tuple(config["only_mutate"])


def mutant_prefix(module: str) -> str:
    """mutmut's name prefix for the mutants of a module path (robot_agent/swing.py ->
    robot_agent.swing.)."""
    return module.removesuffix(".py").replace("/", ".") + "."


def run_module(module: str, repo: Path = REPO, max_children: int = 1) -> int:
    """Run mutmut on one module's mutants; its exit code. Progress goes to stderr."""
    mutmut = Path(sys.executable).with_name("mutmut")
    command = [str(mutmut), "run", "--max-children", str(max_children), mutant_prefix(module) + "*"]
    done = subprocess.run(command, cwd=repo, stdout=sys.stderr, stderr=sys.stderr,
                          env={**os.environ, "PYTHONDONTWRITEBYTECODE": "1"})
    return done.returncode


def module_score(module: str, repo: Path = REPO) -> dict:
    """The counts of one module's last mutation run (from mutmut's `mutants/` records)."""
    from mutmut.stats import status_by_exit_code

    meta = repo / "mutants" / (module + ".meta")
    if not meta.exists():
        return {"module": module, "error": "no mutation results: run it first"}
    exit_codes = json.loads(meta.read_text())["exit_code_by_key"]
    prefix = mutant_prefix(module)
    statuses = {name: status_by_exit_code[code] for name, code in exit_codes.items() if name.startswith(prefix)}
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


def bench_mutation(modules: tuple[str, ...] | None = None, run: bool = True, repo: Path = REPO) -> dict:
    """Mutation scores per module (every mutated module unless ``modules`` names some),
    after running mutmut on them unless ``run`` is false (then the last results)."""
    known = mutated_modules(repo)
    chosen = modules or known
    unknown = [m for m in chosen if m not in known]
    if unknown:
        raise ValueError(f"not mutated: {unknown} (pyproject.toml [tool.mutmut] only_mutate lists {list(known)})")
    results = []
    for module in chosen:
        code = run_module(module, repo) if run else 0
        score = module_score(module, repo)
        if code:
            score["mutmut_exit_code"] = code
        results.append(score)
    return {"benchmark": "mutation", "modules": results}
