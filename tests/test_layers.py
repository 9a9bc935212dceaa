"""The parts keep their rules: every import of every module, those inside functions included.

- the env (``rhex_gym`` outside ``rhex_gym/bridge``) imports nothing from ``wrappers``;
- the classifier's core (``wrappers.core``, ``wrappers.logs``) imports nothing from
  ``rhex_gym``, no pymunk and no Gymnasium;
- the Gymnasium wrappers (``wrappers.gym``) reach the simulator only through the bridge;
- inside ``rhex_gym`` the layers point down: ``world`` <- ``physics`` <- the env <- ``bridge``;
- no import circle in either package.
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("rhex_gym", "wrappers")


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports_of(path: Path) -> set[str]:
    """Absolute names of every module ``path`` imports, at any depth of the file."""
    mod, is_pkg = module_name(path), path.name == "__init__.py"
    package = mod.split(".") if is_pkg else mod.split(".")[:-1]
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module
            out.add(target)
            # ``from pkg import mod``: the name may itself be a module
            out.update(f"{target}.{a.name}" for a in node.names
                       if _is_module(f"{target}.{a.name}"))
    return out


def _is_module(name: str) -> bool:
    p = ROOT.joinpath(*name.split("."))
    return p.with_suffix(".py").is_file() or (p / "__init__.py").is_file()


def modules() -> dict[str, set[str]]:
    return {module_name(p): imports_of(p)
            for pkg in PACKAGES for p in sorted((ROOT / pkg).rglob("*.py"))}


def layer(mod: str) -> str:
    """The part a module belongs to."""
    for prefix, name in (("rhex_gym.bridge", "bridge"), ("rhex_gym.physics", "physics"),
                         ("rhex_gym.world", "world"), ("rhex_gym", "env"),
                         ("wrappers.core", "core"), ("wrappers.logs", "logs"),
                         ("wrappers.gym", "gym"), ("wrappers.tables", "core"),
                         ("wrappers", "wrappers")):
        if mod == prefix or mod.startswith(prefix + "."):
            return name
    return "outside"


# what each part may import from the two packages (its own part included)
ALLOWED = {
    "world": {"world"},
    "physics": {"world", "physics"},
    "env": {"world", "physics", "env"},
    "bridge": {"world", "physics", "env", "bridge", "core", "logs", "gym", "wrappers"},
    "core": {"core"},
    "logs": {"core", "logs"},
    "gym": {"core", "gym", "bridge"},
    "wrappers": {"core", "gym", "logs", "wrappers"},
}
# the package roots: ``rhex_gym/__init__`` registers the envs and re-exports the world's names
ROOTS = {"rhex_gym": "env", "wrappers": "wrappers"}


def own(name: str) -> bool:
    return name.split(".")[0] in PACKAGES


@pytest.fixture(scope="module")
def graph():
    return modules()


def crossings(graph: dict[str, set[str]]) -> list[str]:
    """Every import of ``graph`` (module -> imported names) against ``ALLOWED``."""
    wrong = []
    for mod, targets in graph.items():
        part = layer(mod)
        for t in targets:
            if not own(t):
                continue
            other = ROOTS.get(t, layer(t))
            if other not in ALLOWED[part]:
                wrong.append(f"{mod} ({part}) imports {t} ({other})")
    return sorted(wrong)


def test_each_part_imports_only_what_it_may(graph):
    wrong = crossings(graph)
    assert not wrong, "imports against the layers:\n" + "\n".join(wrong)


def test_the_classifier_core_imports_no_simulator(graph):
    for mod, targets in graph.items():
        if layer(mod) in ("core", "logs"):
            bad = sorted(t for t in targets
                         if t.split(".")[0] in ("rhex_gym", "pymunk", "gymnasium"))
            assert not bad, f"{mod} imports {bad}"


def test_only_the_bridge_imports_both_packages(graph):
    """The env's modules and the classifier's meet only in the bridge (the Gymnasium
    wrappers call the bridge, for a clock's entries, not the env)."""
    def env_side(t):
        return t.startswith("rhex_gym") and layer(t) != "bridge"

    both = sorted(m for m, ts in graph.items()
                  if any(env_side(t) for t in ts) and any(t.startswith("wrappers") for t in ts))
    assert both and all(layer(m) == "bridge" for m in both), both


def circles_of(graph: dict[str, set[str]]) -> list[list[str]]:
    edges = {m: {t for t in ts if t in graph and t != m} for m, ts in graph.items()}
    # a package's __init__ re-exporting its modules is not a circle through them
    for m in edges:
        edges[m] = {t for t in edges[m] if not m.startswith(t + ".")}
    color, stack, circles = {}, [], []

    def visit(m):
        color[m] = 1
        stack.append(m)
        for t in sorted(edges[m]):
            if color.get(t) == 1:
                circles.append(stack[stack.index(t):] + [t])
            elif t not in color:
                visit(t)
        stack.pop()
        color[m] = 2

    for m in sorted(edges):
        if m not in color:
            visit(m)
    return circles


def test_no_import_circle(graph):
    circles = circles_of(graph)
    assert not circles, "import circles:\n" + "\n".join(" -> ".join(c) for c in circles)


def test_the_rules_catch_a_crossing_a_circle_and_a_hidden_import(tmp_path, monkeypatch):
    assert crossings({"rhex_gym.world.track": {"rhex_gym.physics.sim"}})
    assert crossings({"rhex_gym.env": {"wrappers.core.table"}})
    assert crossings({"wrappers.core.table": {"rhex_gym.bridge.cli"}})
    assert not crossings({"rhex_gym.bridge.cli": {"wrappers.core.table", "rhex_gym.env"}})
    assert circles_of({"a": {"b"}, "b": {"a"}}) == [["a", "b", "a"]]
    pkg = tmp_path / "rhex_gym" / "world"
    pkg.mkdir(parents=True)
    (pkg / "m.py").write_text("def f():\n    from wrappers.core.table import MarkerTable\n")
    monkeypatch.setattr(sys.modules[__name__], "ROOT", tmp_path)
    assert "wrappers.core.table" in imports_of(pkg / "m.py")
