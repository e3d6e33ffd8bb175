"""The package's layering, read from every module's imports (ast): the shop is described
outside the simulator, the simulator is a client of the shop and nothing else, and no two
modules import each other (imports inside functions and under TYPE_CHECKING count too: a
cycle there still says two modules share a concept that belongs in a third)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "src" / "netrobot"

SIM_WIRING = ("netrobot.demo", "netrobot.cli.demo", "netrobot.cli.sim")
"""The only modules outside the simulator that may import it: the demo's closed loop and the
simulate command."""

FORBIDDEN: dict[str, tuple[str, ...]] = {
    # what a package may not import, beside the simulator rule
    "netrobot.sim": ("netrobot.robot", "netrobot.learning", "netrobot.cli", "netrobot.view",
                     "netrobot.demo", "netrobot.perception", "netrobot.phones",
                     "netrobot.deploy"),
    "netrobot.shop": ("netrobot.sim", "netrobot.robot", "netrobot.learning", "netrobot.cli",
                      "netrobot.view", "netrobot.demo", "netrobot.perception", "netrobot.bus",
                      "netrobot.recording", "netrobot.phones", "netrobot.deploy"),
    "netrobot.perception": ("netrobot.learning", "netrobot.robot", "netrobot.cli",
                            "netrobot.demo"),
    "netrobot.robot": ("netrobot.learning", "netrobot.perception", "netrobot.cli",
                       "netrobot.demo"),
    "netrobot.learning": ("netrobot.robot", "netrobot.perception", "netrobot.cli",
                          "netrobot.demo"),
    "netrobot.ros2": ("netrobot.learning", "netrobot.perception", "netrobot.cli",
                      "netrobot.demo", "netrobot.view", "netrobot.deploy", "netrobot.phones"),
    # the wire format is pure: the recorder stores ROS 2 topics with it
    "netrobot.ros2.wire": ("netrobot.bus", "netrobot.service", "netrobot.robot",
                           "netrobot.recording", "netrobot.shop", "netrobot.ros2.node",
                           "netrobot.ros2.adapter", "netrobot.ros2.convert"),
    "netrobot.recording": ("netrobot.ros2.node", "netrobot.ros2.adapter",
                           "netrobot.ros2.convert", "netrobot.robot"),
}


def modules(root: Path) -> dict[str, Path]:
    """Dotted module name -> file, for every module under ``root`` (a package directory)."""
    out = {}
    for f in root.rglob("*.py"):
        parts = f.relative_to(root.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        out[name] = f
    return out


def imported(path: Path, name: str) -> set[str]:
    """Every module name ``path`` imports, anywhere in it (functions and TYPE_CHECKING too),
    relative imports resolved; the names a ``from`` import takes count as submodules."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            out.add(module)
            out |= {f"{module}.{a.name}" for a in node.names}
    return out


def graph(root: Path) -> dict[str, set[str]]:
    """Module -> the package's modules it imports (names resolved to existing modules)."""
    mods = modules(root)
    top = root.name

    def resolve(m: str) -> str | None:
        while m and m not in mods:
            m = m.rpartition(".")[0]
        return m or None

    edges = {}
    for name, path in mods.items():
        deps = {resolve(m) for m in imported(path, name) if m.split(".")[0] == top}
        edges[name] = {d for d in deps if d and d not in (name, top)}
    return edges


def within(module: str, package: str) -> bool:
    return module == package or module.startswith(package + ".")


def cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    on_stack: set[str] = set()
    stack: list[str] = []
    found: list[list[str]] = []
    counter = 0
    for root in edges:
        if root in index:
            continue
        work = [(root, iter(sorted(edges[root])))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on_stack.add(root)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = counter
                    counter += 1
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(edges.get(child, ())))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                parent = work[-1][0]
                low[parent] = min(low[parent], low[node])
            if low[node] == index[node]:
                component = []
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.append(member)
                    if member == node:
                        break
                if len(component) > 1:
                    found.append(sorted(component))
    return found


def violations(root: Path) -> list[str]:
    """Every broken rule, one line each (empty when the layering holds)."""
    top = root.name
    edges = graph(root)
    sim = f"{top}.sim"
    wiring = tuple(w.replace("netrobot", top, 1) for w in SIM_WIRING)
    out = []
    for module, deps in sorted(edges.items()):
        for dep in sorted(deps):
            if (within(dep, sim) and not within(module, sim)
                    and not any(within(module, w) for w in wiring)):
                out.append(f"{module} imports the simulator ({dep})")
            for package, banned in FORBIDDEN.items():
                package = package.replace("netrobot", top, 1)
                for b in banned:
                    b = b.replace("netrobot", top, 1)
                    if within(module, package) and within(dep, b):
                        out.append(f"{module} imports {dep} ({package} may not import {b})")
    out += [f"import cycle: {' <-> '.join(c)}" for c in cycles(edges)]
    return out


def test_the_package_keeps_its_layering():
    assert violations(PACKAGE) == []


def test_nothing_outside_the_simulator_imports_it_but_the_demo_and_simulate():
    edges = graph(PACKAGE)
    importers = {m for m, deps in edges.items() if any(within(d, "netrobot.sim") for d in deps)
                 and not within(m, "netrobot.sim")}
    assert importers and all(any(within(m, w) for w in SIM_WIRING) for m in importers), importers


@pytest.fixture
def broken_package(tmp_path: Path) -> Path:
    """A tiny package that breaks each rule once."""
    root = tmp_path / "netrobot"
    files = {
        "__init__.py": "",
        "sim/__init__.py": "",
        "sim/world.py": "from netrobot.learning import model\n",
        "learning/__init__.py": "",
        "learning/model.py": "def f():\n    from netrobot.sim.world import x\n",
        "robot/__init__.py": "",
        "robot/a.py": "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n"
                      "    from netrobot.robot.b import B\n",
        "robot/b.py": "from . import a\n",
        "demo/__init__.py": "",
        "demo/loop.py": "import netrobot.sim.world\n",
    }
    for rel, text in files.items():
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        (root / rel).write_text(text)
    return root


def test_a_broken_layering_is_caught(broken_package: Path):
    found = violations(broken_package)
    assert "netrobot.learning.model imports the simulator (netrobot.sim.world)" in found
    assert any(v.startswith("netrobot.sim.world imports netrobot.learning") for v in found)
    assert "import cycle: netrobot.robot.a <-> netrobot.robot.b" in found
    assert "import cycle: netrobot.learning.model <-> netrobot.sim.world" in found
    assert not any(v.startswith("netrobot.demo") for v in found)  # the demo wiring may
