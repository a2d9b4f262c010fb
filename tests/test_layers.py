"""The layers call one way down: every import of every module (at its top or inside a function)
is read with `ast` and checked against the project's rules, so an upward import fails here
rather than in review."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

# package → what it must never import (prefix match on the imported module's dotted name)
FORBIDDEN: dict[str, tuple[str, ...]] = {
    "components": ("orchestration", "ray", "mlflow"),
    # inside components: the simulator knows nothing of learning or planning; learning knows no
    # simulator or planner; planning may use learned models and execute in the simulator; rl uses all
    "components.simulation": ("components.learning", "components.planning", "components.rl"),
    "components.learning": ("components.planning", "components.rl", "components.simulation"),
    "components.planning": ("components.rl",),
    "orchestration.store": ("orchestration.sweep", "orchestration.execution", "orchestration.reports",
                            "orchestration.cli"),
    "orchestration.reports": ("orchestration.sweep", "orchestration.execution", "orchestration.cli"),
    "orchestration.execution": ("orchestration.sweep", "orchestration.store", "orchestration.reports",
                                "orchestration.cli"),
    "orchestration.sweep": ("orchestration.cli",),
}
# only these import these libraries
ONLY: dict[str, str] = {"ompl": "components.planning", "mujoco": "components.simulation"}
# components' top-level modules (poses, the push skill, objects, config, outcomes, metrics) are the
# vocabulary every subpackage shares, so they import none of them
SUBPACKAGES = ("components.learning", "components.planning", "components.rl", "components.simulation")
# edges the rules above do not give: `metrics.test_errors` scores a model with the models' own error
# (imported when called); `run_sweep` writes the sweep's report when it ends; `bench sim`
# measures raw `mj_step` as the limit the simulator is compared against
ALLOWED = {("components.metrics", "components.learning.models"),
           ("orchestration.sweep.driver", "orchestration.reports.report"),
           ("orchestration.cli.benchmarks.sim", "mujoco")}


def _modules() -> list[tuple[str, Path]]:
    out = []
    for pkg in ("components", "orchestration"):
        for f in sorted((ROOT / pkg).rglob("*.py")):
            name = ".".join(f.relative_to(ROOT).with_suffix("").parts).removesuffix(".__init__")
            out.append((name, f))
    return out


def _imports(path: Path) -> set[str]:
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            found.add(node.module)
    return found


def _under(name: str, prefix: str) -> bool:
    return name == prefix or name.startswith(prefix + ".")


@pytest.mark.parametrize("module,path", _modules(), ids=[m for m, _ in _modules()])
def test_a_module_imports_only_downwards(module: str, path: Path):
    bad = []
    for imported in sorted(_imports(path)):
        if (module, imported) in ALLOWED:
            continue
        for pkg, forbidden in FORBIDDEN.items():
            if _under(module, pkg) and any(_under(imported, f) for f in forbidden):
                bad.append(f"{imported} (the {pkg} layer never imports {', '.join(forbidden)})")
        if module.count(".") == 1 and _under(module, "components") and not (ROOT / module.replace(".", "/")).is_dir() \
                and any(_under(imported, s) for s in SUBPACKAGES):
            bad.append(f"{imported} (a top-level components module imports no components subpackage)")
        for lib, owner in ONLY.items():
            if _under(imported, lib) and not _under(module, owner):
                bad.append(f"{imported} (only {owner} imports {lib})")
    assert not bad, f"{module} imports " + "; ".join(bad)
