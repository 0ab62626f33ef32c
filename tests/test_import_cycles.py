"""No module of logtool is in an import cycle, lazy imports (inside functions) included.

The layers contracts of ``pyproject.toml`` (``lint-imports``) forbid upward imports between the
layers they list; this test closes what they leave open: a cycle between modules of one layer or
through a module no contract lists.  grimp (import-linter's graph) records every import statement,
at module level or inside a function, and ``TYPE_CHECKING`` blocks too.
"""

from __future__ import annotations

import grimp


def import_cycles(package: str) -> list[tuple[str, ...]]:
    """Every import cycle of ``package``: one per strongly connected group of modules, as the
    group's shortest chain from its first module (sorted) back to itself."""
    graph = grimp.build_graph(package, cache_dir=None)
    cycles = []
    for group in _strongly_connected(graph):
        first = min(group)
        if len(group) == 1:
            if graph.direct_import_exists(importer=first, imported=first):
                cycles.append((first, first))
            continue
        back = min((graph.find_shortest_chain(importer=n, imported=first) or (n, first))
                   for n in graph.find_modules_directly_imported_by(first) if n in group)
        cycles.append((first,) + tuple(back))
    return sorted(cycles)


def _strongly_connected(graph) -> list[set[str]]:
    """Tarjan's strongly connected components of the import graph (iterative: no recursion limit)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    groups = []
    for root in sorted(graph.modules):
        if root in index:
            continue
        work = [(root, iter(sorted(graph.find_modules_directly_imported_by(root))))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is None:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[node])
                if low[node] == index[node]:
                    group = set()
                    while True:
                        m = stack.pop()
                        on_stack.discard(m)
                        group.add(m)
                        if m == node:
                            break
                    groups.append(group)
            elif child not in index:
                index[child] = low[child] = len(index)
                stack.append(child)
                on_stack.add(child)
                work.append((child, iter(sorted(graph.find_modules_directly_imported_by(child)))))
            elif child in on_stack:
                low[node] = min(low[node], index[child])
    return groups


def test_logtool_has_no_import_cycle():
    cycles = import_cycles("logtool")
    assert cycles == [], "import cycles (break each one; see pyproject.toml's layers contracts):\n" + "\n".join(
        " -> ".join(c) for c in cycles)


def test_a_lazy_import_cycle_is_found(tmp_path, monkeypatch):
    # the check itself can fail: a package whose b imports a back inside a function, as the
    # controllers once imported the table that imports them
    pkg = tmp_path / "cyclic_pkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("from . import b\n")
    (pkg / "b.py").write_text("def f():\n    from .a import f as g\n    return g\n")
    (pkg / "c.py").write_text("from . import a\n")  # imports into the cycle, is not in it
    (pkg / "d.py").write_text("from . import d\n")  # a module importing itself
    monkeypatch.syspath_prepend(str(tmp_path))
    assert import_cycles("cyclic_pkg") == [("cyclic_pkg.a", "cyclic_pkg.b", "cyclic_pkg.a"),
                                           ("cyclic_pkg.d", "cyclic_pkg.d")]
