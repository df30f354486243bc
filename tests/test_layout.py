"""The package's layout: one subpackage per stage, data flowing one way, no import cycles, small modules.

Read from the source with ``ast`` (module-level and function-level imports alike), so a cycle hidden in a
function body counts too.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "vision_submaps"

#: Which stages each stage may import (besides itself). The pipeline's stages come in data-flow order;
#: calibration and the synthetic worlds stand beside it; the CLI may use everything.
ALLOWED: dict[str, set[str]] = {
    "core": set(),
    "camera": {"core"},
    "datasets": {"core", "camera"},
    "frontend": {"core", "camera"},
    "mapping": {"core", "camera"},
    "areas": {"core", "camera"},
    "run": {"core", "camera", "datasets", "frontend", "mapping", "areas"},
    "calibration": {"core", "camera"},
    "synthetic": {"core", "camera", "calibration"},
    "evaluation": {"core", "camera", "datasets", "areas", "run", "synthetic"},
    "batch": {"core", "camera", "datasets", "areas", "run", "synthetic", "evaluation"},
    "cli": {
        "core",
        "camera",
        "datasets",
        "frontend",
        "mapping",
        "areas",
        "run",
        "calibration",
        "synthetic",
        "evaluation",
        "batch",
    },  # fmt: skip
}
MAX_MODULE_LINES = 600


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def _imports(name: str, path: Path, known: set[str]) -> set[str]:
    """Package modules that ``name`` imports anywhere in its body (``from x import submodule`` counts as x.y)."""
    is_pkg = path.name == "__init__.py"
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        targets: list[str] = []
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = name.split(".") if is_pkg else name.split(".")[:-1]
                base = base[: len(base) - (node.level - 1)]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            targets = [f"{module}.{a.name}" if f"{module}.{a.name}" in known else module for a in node.names]
        elif isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        found.update(t for t in targets if t in known and t != name)
    return found


def _graph() -> dict[str, set[str]]:
    mods = _modules()
    return {name: _imports(name, path, set(mods)) for name, path in mods.items()}


def _stage(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and parts[1] in ALLOWED else None


def test_every_subpackage_is_a_known_stage() -> None:
    subpackages = {p.parent.name for p in PACKAGE.glob("*/__init__.py")}
    assert subpackages == set(ALLOWED)


def test_no_import_cycle_between_modules() -> None:
    graph = _graph()
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    cycles: list[list[str]] = []

    def visit(node: str, path: list[str]) -> None:
        state[node] = 1
        for dep in sorted(graph[node]):
            if dep.startswith(node + "."):
                continue  # a package importing its own submodule is not a cycle
            if state.get(dep) == 1:
                cycles.append([*path[path.index(dep) :], dep] if dep in path else [node, dep])
            elif dep not in state:
                visit(dep, [*path, dep])
        state[node] = 2

    for module in sorted(graph):
        if module not in state:
            visit(module, [module])
    assert cycles == [], f"import cycles: {cycles}"


def test_stages_import_only_earlier_stages() -> None:
    wrong = []
    for module, deps in _graph().items():
        stage = _stage(module)
        if stage is None:
            continue
        for dep in deps:
            other = _stage(dep)
            if other is not None and other != stage and other not in ALLOWED[stage]:
                wrong.append(f"{module} imports {dep}")
            if dep == f"vision_submaps.{stage}" and module != dep:
                wrong.append(f"{module} imports its own subpackage's __init__ (import the sibling module)")
    assert wrong == []


@pytest.mark.parametrize("module", sorted(_modules()))
def test_module_is_small(module: str) -> None:
    lines = len(_modules()[module].read_text().splitlines())
    assert lines <= MAX_MODULE_LINES, f"{module} has {lines} lines"


def test_one_stereo_camera_type() -> None:
    defining = [
        name
        for name, path in _modules().items()
        if any(
            isinstance(n, ast.ClassDef) and n.name == "StereoCamera"
            for n in ast.walk(ast.parse(path.read_text()))
        )
    ]
    assert defining == ["vision_submaps.camera.stereo_camera"]


def test_public_names_importable_from_the_package() -> None:
    import vision_submaps

    for name in vision_submaps.__all__:
        assert hasattr(vision_submaps, name), name
