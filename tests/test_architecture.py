"""Who may import whom (ARCHITECTURE.md, "Imports"), read from the source with ast.

Every ``import`` and ``from ... import`` statement of every module under pdem/ counts:
at module level, inside functions and methods (deferred), and under ``if
TYPE_CHECKING:`` (typing). Names imported by string (importlib.import_module:
pdem.__init__'s lazy names, pdem.runs, pdem.command) are not statements and are not
read. The rules:

1. every module belongs to one layer of LAYERS, and imports only modules of its own
   layer or of the layers below it;
2. pdem.kernels imports only numpy, numba, math and other kernels;
3. a package's __init__ imports only modules of that package (importing pdem.a.b runs
   pdem/a/__init__.py, so it pulls in nothing from outside pdem.a); pdem/__init__.py
   imports no pdem module;
4. checkpoint, stop and catch_signals (the run layer, beside the Simulation) do not
   import pdem.simulation; output does not import diagnostics;
5. no import cycle among pdem modules, except through the deferred imports listed in
   DEFERRED_CYCLE_EDGES (each must still exist and be deferred only).
"""

from __future__ import annotations

import ast
import re
import sys
from collections import defaultdict
from fnmatch import fnmatchcase
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent / "pdem"

#: The layers, bottom first: (name, module patterns). ARCHITECTURE.md, "Layers".
LAYERS = (
    ("kernels", ("pdem.kernels", "pdem.kernels.*")),
    ("support", ("pdem", "pdem.config", "pdem.stiffness", "pdem.fsd", "pdem.workspace",
                 "pdem.log", "pdem.installs", "pdem.runfiles", "pdem.datafiles", "pdem.jit",
                 "pdem.cf", "pdem.ensemble", "pdem.geometry", "pdem.contact", "pdem.geo",
                 "pdem.geofile", "pdem.laguerre", "pdem.seeding", "pdem.forcing",
                 "pdem.forcing.*")),
    ("state", ("pdem.fields", "pdem.floes", "pdem.pairs", "pdem.walls", "pdem.land",
               "pdem.periodic", "pdem.units", "pdem.floefile", "pdem.landfile")),
    ("io", ("pdem.output",)),
    ("step", ("pdem.mechanics", "pdem.bonds", "pdem.landcontact", "pdem.ridging",
              "pdem.diagnostics", "pdem.parallel", "pdem.parallel.*", "pdem.thermo",
              "pdem.welding", "pdem.grains")),
    ("run", ("pdem.checkpoint", "pdem.stop", "pdem.catch_signals", "pdem.simulation")),
    ("products", ("pdem.snapshots", "pdem.plotting", "pdem.movie", "pdem.vtkhdf",
                  "pdem.gridding", "pdem.gridsource", "pdem.gridfile", "pdem.fileinfo",
                  "pdem.gates", "pdem.lifecycle")),
    ("experiments", ("pdem.cases", "pdem.memory", "pdem.experiments")),
    ("command", ("pdem.cli", "pdem.command", "pdem.__main__", "pdem.runs", "pdem.runs.*")),
)

#: Deferred imports allowed to close a cycle (inside one layer), with the reason.
DEFERRED_CYCLE_EDGES = {
    # grid_output (the post-processing entry of pdem.gridding) reads the file through
    # gridsource.RunFile, which builds on gridding's Grid and Cover
    ("pdem.gridding", "pdem.gridsource"),
}

KERNEL_IMPORTS = {"numpy", "numba", "math", "__future__"}


def module_names(root: Path) -> dict[str, Path]:
    """Dotted name -> file of every module under root (root's name is the package)."""
    mods = {}
    for p in sorted(root.rglob("*.py")):
        parts = [root.name, *p.relative_to(root).with_suffix("").parts]
        if parts[-1] == "__init__":
            parts = parts[:-1]
        mods[".".join(parts)] = p
    return mods


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


class _Imports(ast.NodeVisitor):
    """(imported name, kind, line) of every import statement of one module; kind is
    "module", "deferred" (inside a function) or "typing" (under if TYPE_CHECKING)."""

    def __init__(self, name: str, is_package: bool) -> None:
        self.name, self.is_package = name, is_package
        self.kind = ["module"]
        self.found: list[tuple[str, str | None, str, int]] = []

    def visit_FunctionDef(self, node) -> None:
        self.kind.append("typing" if self.kind[-1] == "typing" else "deferred")
        self.generic_visit(node)
        self.kind.pop()

    visit_AsyncFunctionDef = visit_FunctionDef

    def visit_If(self, node: ast.If) -> None:
        if not _is_type_checking(node.test):
            self.generic_visit(node)
            return
        self.kind.append("typing")
        for child in node.body:
            self.visit(child)
        self.kind.pop()
        for child in node.orelse:
            self.visit(child)

    def visit_Import(self, node: ast.Import) -> None:
        for alias in node.names:
            self.found.append((alias.name, None, self.kind[-1], node.lineno))

    def visit_ImportFrom(self, node: ast.ImportFrom) -> None:
        base = node.module or ""
        if node.level:  # relative: from the module's package
            pkg = self.name.split(".")
            pkg = pkg if self.is_package else pkg[:-1]
            pkg = pkg[: len(pkg) - node.level + 1]
            base = ".".join([*pkg, *([base] if base else [])])
        for alias in node.names:
            self.found.append((base, alias.name, self.kind[-1], node.lineno))


def read_imports(root: Path) -> tuple[dict[str, Path], list[tuple[str, str, str, int]],
                                      dict[str, set[str]]]:
    """(modules, edges, outside): edges (importer, imported module, kind, line) among the
    modules of root's package; outside: the top-level names of other imports, by
    importer."""
    mods = module_names(root)
    top = root.name
    edges, outside = [], defaultdict(set)
    for name, path in mods.items():
        v = _Imports(name, path.name == "__init__.py")
        v.visit(ast.parse(path.read_text(), str(path)))
        for base, alias, kind, line in v.found:
            if base.split(".")[0] != top:
                outside[name].add(base.split(".")[0])
                continue
            target = f"{base}.{alias}" if alias and f"{base}.{alias}" in mods else base
            if target not in mods:
                raise AssertionError(f"{path}:{line} imports {target}, which is no module")
            edges.append((name, target, kind, line))
    return mods, edges, outside


def layer_of(name: str) -> int:
    hits = [k for k, (_, pats) in enumerate(LAYERS) if any(fnmatchcase(name, p) for p in pats)]
    if len(hits) != 1:
        raise AssertionError(f"{name} is in {len(hits)} layers of LAYERS (put it in one, and "
                             f"in ARCHITECTURE.md)")
    return hits[0]


def cycles(nodes, edges) -> list[list[str]]:
    """The strongly connected components of more than one node, or with a self-loop
    (Tarjan, iterative)."""
    succ = defaultdict(list)
    for a, b in edges:
        succ[a].append(b)
    index, low, on, stack, out, counter = {}, {}, set(), [], [], [0]
    for start in nodes:
        if start in index:
            continue
        work = [(start, iter(succ[start]))]
        index[start] = low[start] = counter[0]
        counter[0] += 1
        stack.append(start)
        on.add(start)
        while work:
            v, it = work[-1]
            for w in it:
                if w not in index:
                    index[w] = low[w] = counter[0]
                    counter[0] += 1
                    stack.append(w)
                    on.add(w)
                    work.append((w, iter(succ[w])))
                    break
                if w in on:
                    low[v] = min(low[v], index[w])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[v])
                if low[v] == index[v]:
                    comp = []
                    while True:
                        w = stack.pop()
                        on.discard(w)
                        comp.append(w)
                        if w == v:
                            break
                    if len(comp) > 1 or v in succ[v]:
                        out.append(sorted(comp))
    return out


@pytest.fixture(scope="module")
def graph():
    return read_imports(ROOT)


def _where(mods, a, line):
    return f"{mods[a].relative_to(ROOT.parent)}:{line}"


def test_every_module_is_in_one_layer(graph):
    mods, _, _ = graph
    for name in mods:
        layer_of(name)
    # and every pattern names a module (no stale entries)
    for layer, pats in LAYERS:
        for p in pats:
            assert any(fnmatchcase(m, p) for m in mods), f"layer {layer}: {p} matches no module"


def test_imports_go_down_the_layers(graph):
    mods, edges, _ = graph
    bad = [f"{_where(mods, a, line)}: {a} ({LAYERS[layer_of(a)][0]}) imports {b} "
           f"({LAYERS[layer_of(b)][0]}, {kind})"
           for a, b, kind, line in edges if layer_of(b) > layer_of(a)]
    assert not bad, "imports up the layers:\n" + "\n".join(bad)


def test_kernels_import_only_numpy_numba_and_kernels(graph):
    mods, edges, outside = graph
    for name in mods:
        if not fnmatchcase(name, "pdem.kernels*"):
            continue
        assert outside[name] <= KERNEL_IMPORTS, (name, outside[name] - KERNEL_IMPORTS)
        inside = {b for a, b, _, _ in edges if a == name}
        assert all(fnmatchcase(b, "pdem.kernels*") for b in inside), (name, inside)


def test_packages_import_only_their_own_modules(graph):
    mods, edges, _ = graph
    for a, b, _, line in edges:
        if mods[a].name == "__init__.py":
            assert b.startswith(a + "."), f"{_where(mods, a, line)}: {a} imports {b}"


def test_the_run_files_and_the_output_stay_below_the_simulation(graph):
    mods, edges, _ = graph
    banned = {("pdem.checkpoint", "pdem.simulation"), ("pdem.stop", "pdem.simulation"),
              ("pdem.catch_signals", "pdem.simulation"), ("pdem.output", "pdem.diagnostics"),
              ("pdem.diagnostics", "pdem.simulation"), ("pdem.ridging", "pdem.simulation")}
    bad = [f"{_where(mods, a, line)}: {a} imports {b} ({kind})"
           for a, b, kind, line in edges if (a, b) in banned]
    assert not bad, "\n".join(bad)


def test_no_import_cycle(graph):
    mods, edges, _ = graph
    allowed = {(a, b) for a, b, kind, _ in edges
               if (a, b) in DEFERRED_CYCLE_EDGES and kind == "deferred"}
    found = cycles(mods, {(a, b) for a, b, _, _ in edges if (a, b) not in allowed})
    assert not found, f"import cycles (every import counts): {found}"
    for a, b in DEFERRED_CYCLE_EDGES:  # no stale or widened exceptions
        kinds = {kind for x, y, kind, _ in edges if (x, y) == (a, b)}
        assert kinds == {"deferred"}, (a, b, kinds)
        assert a in reachable(b, edges), f"{a} -> {b} closes no cycle now: drop it"


def reachable(start: str, edges) -> set[str]:
    """The modules start imports, directly or not."""
    succ = defaultdict(set)
    for a, b, _, _ in edges:
        succ[a].add(b)
    seen, todo = set(), [start]
    while todo:
        for w in succ[todo.pop()] - seen:
            seen.add(w)
            todo.append(w)
    return seen


def test_the_checker_sees_deferred_and_typing_imports(tmp_path):
    """The cycle the import rules were written against (issue 17): simulation ->
    checkpoint (deferred) -> output -> diagnostics -> simulation (typing only)."""
    pkg = tmp_path / "toy"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "simulation.py").write_text("def write():\n    from toy import checkpoint\n")
    (pkg / "checkpoint.py").write_text("def save():\n    from toy.output import OutputFile\n")
    (pkg / "output.py").write_text("from toy.diagnostics import UNITS\nOutputFile = 1\n")
    (pkg / "diagnostics.py").write_text(
        "from typing import TYPE_CHECKING\nUNITS = {}\nif TYPE_CHECKING:\n"
        "    from toy.simulation import Simulation\n")
    mods, edges, outside = read_imports(pkg)
    assert {(a, b, k) for a, b, k, _ in edges} == {
        ("toy.simulation", "toy.checkpoint", "deferred"),
        ("toy.checkpoint", "toy.output", "deferred"),
        ("toy.output", "toy.diagnostics", "module"),
        ("toy.diagnostics", "toy.simulation", "typing")}
    assert outside["toy.diagnostics"] == {"typing"}
    assert cycles(mods, {(a, b) for a, b, _, _ in edges}) == [
        ["toy.checkpoint", "toy.diagnostics", "toy.output", "toy.simulation"]]
    # module-level imports alone would not have shown it
    assert cycles(mods, {(a, b) for a, b, k, _ in edges if k == "module"}) == []


def test_the_layers_of_architecture_md_are_these(graph):
    """ARCHITECTURE.md lists each layer's modules; the same as LAYERS here."""
    text = (ROOT.parent / "ARCHITECTURE.md").read_text()
    for layer, pats in LAYERS:
        line = next((ln for ln in text.splitlines() if ln.startswith(f"| {layer} |")), None)
        assert line is not None, f"ARCHITECTURE.md has no row for layer {layer}"
        for p in pats:
            short = p.removeprefix("pdem.")
            assert f"`{short}`" in line, f"ARCHITECTURE.md, layer {layer}: {short} missing"


def test_readme_links_only_inside_the_repository():
    """README links ARCHITECTURE.md and nothing outside the repository; every file it
    links or names under docs/ exists (docs/architecture.md points to the new place)."""
    repo = ROOT.parent
    text = (repo / "README.md").read_text()
    assert "://" not in text and "www." not in text
    links = re.findall(r"\]\(([^)\s]+)\)", text)
    assert "ARCHITECTURE.md" in links
    for link in links + re.findall(r"`(docs/[\w./-]+)`", text):
        path = link.split("#")[0]
        assert not path.startswith(("/", "..", "~")), link
        assert (repo / path).exists(), f"README.md names {link}, which does not exist"
    assert "(../ARCHITECTURE.md)" in (repo / "docs" / "architecture.md").read_text()


if __name__ == "__main__":  # print the graph: python tests/test_architecture.py
    m, e, _ = read_imports(ROOT)
    for a, b, k, ln in sorted(set(e)):
        print(f"{a:28s} -> {b:28s} {k:9s} {_where(m, a, ln)}")
    sys.exit(0)
