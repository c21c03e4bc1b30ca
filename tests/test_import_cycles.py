"""No import cycles between the modules of tcallus.

Static: every import statement counts, lazy ones (inside functions) included,
since a lazy import only hides a cycle. Package faces (``__init__.py``) are
left out: they re-export, and Python imports them before their modules.
"""
import ast
from pathlib import Path

PKG = Path(__file__).resolve().parents[1] / "tcallus"


def module_graph(root: Path) -> dict[str, set[str]]:
    """Module name -> the package modules it imports (by any import statement)."""
    mods = {}
    for f in root.rglob("*.py"):
        parts = list(f.relative_to(root.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        mods[".".join(parts)] = f

    def resolve(name):
        while name and name not in mods:
            name = name.rpartition(".")[0]
        return name or None

    graph = {}
    for name, f in mods.items():
        if f.name == "__init__.py":
            continue
        base = name.split(".")
        edges = set()
        for node in ast.walk(ast.parse(f.read_text(), str(f))):
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    mod = ".".join(base[:len(base) - node.level] + ([node.module] if node.module else []))
                else:
                    mod = node.module or ""
                targets = [f"{mod}.{a.name}" for a in node.names] + [mod]
            else:
                continue
            for t in targets:
                if t.split(".")[0] != root.name:
                    continue
                r = resolve(t)
                if r and r != name and mods[r].name != "__init__.py":
                    edges.add(r)
        graph[name] = edges
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module (iterative Tarjan)."""
    index, low, on, stack, out = {}, {}, set(), [], []
    counter = 0
    for start in graph:
        if start in index:
            continue
        work = [(start, iter(sorted(graph.get(start, ()))))]
        index[start] = low[start] = counter
        counter += 1
        stack.append(start)
        on.add(start)
        while work:
            v, it = work[-1]
            for w in it:
                if w not in index:
                    index[w] = low[w] = counter
                    counter += 1
                    stack.append(w)
                    on.add(w)
                    work.append((w, iter(sorted(graph.get(w, ())))))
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
                    if len(comp) > 1:
                        out.append(sorted(comp))
    return out


def test_the_cycle_finder_finds_a_cycle():
    g = {"p.a": {"p.b"}, "p.b": {"p.c"}, "p.c": {"p.a"}, "p.d": {"p.a"}}
    assert cycles(g) == [["p.a", "p.b", "p.c"]]
    assert cycles({"p.a": {"p.b"}, "p.b": set()}) == []


def test_lazy_imports_are_edges(tmp_path):
    pkg = tmp_path / "pk"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("from . import b\n")
    (pkg / "b.py").write_text("def f():\n    from .a import g\n")
    assert cycles(module_graph(pkg)) == [["pk.a", "pk.b"]]


def test_tcallus_has_no_import_cycles():
    graph = module_graph(PKG)
    assert len(graph) > 30  # the walk saw the package
    assert "tcallus.linsolve.base" in graph and "tcallus.poro.ramp" in graph
    found = cycles(graph)
    assert not found, "import cycles: " + "; ".join(" <-> ".join(c) for c in found)


def test_solvers_do_not_import_the_discretisation():
    """tcallus.linsolve sees matrices, never materials or grids."""
    graph = module_graph(PKG)
    for mod, edges in graph.items():
        if mod.startswith("tcallus.linsolve"):
            bad = {e for e in edges if e.startswith(("tcallus.poro", "tcallus.healing", "tcallus.grid"))}
            assert not bad, f"{mod} imports {sorted(bad)}"
