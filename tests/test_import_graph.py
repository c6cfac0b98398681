"""No import circles between the modules of taskexp (issue 18).

The graph has an edge ``a → b`` where module ``a`` imports module ``b`` anywhere: at the top, inside a
function (an import done late is still a dependency), but not under ``if TYPE_CHECKING:``. A module's
import of its own package counts like any other. Trainers and environments name the modules they load
as entry-point strings (``"taskexp.trainers.batched:train_group"``), which are no imports.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent / "taskexp"

#: Circles that remain, each in modules whose owners have still to break it, as the modules (or packages)
#: a circle runs through (fixing one fails :func:`test_the_known_circles_are_still_there` until it is
#: removed here). None is left: the last two (the URDF loader, the TIAGo model and the arm profiles; the
#: stored policies and the trainers) were broken, so any circle now is a new one.
KNOWN_CIRCLES: set[frozenset[str]] = set()


#: taskexp's layers, bottom first: a module may import modules of its own layer and of lower ones (issue 18).
#: The package ``taskexp`` itself (which registers the environments) is no layer: every import runs it.
LAYERS: tuple[tuple[str, ...], ...] = (
    ("data", "errors", "validation", "stats", "hyperparameters", "storage"),
    ("kinematics",),
    ("robots",),
    ("envs",),
    ("exploration", "taas"),
    ("methods",),
    ("agents",),
    ("trainers",),
    ("jobs",),
    ("reporting",),
    ("cli",),
)

#: Imports from a lower layer to a higher one that remain (issue 18 allows one), besides those of a circle of
#: :data:`KNOWN_CIRCLES` (:func:`of_known_circle`): ``(importer, imported)``.
KNOWN_UPWARD: set[tuple[str, str]] = {
    # a run configuration checks its trainer and defaults it (the trainer registry is light, no trainer)
    ("taskexp.agents.config", "taskexp.trainers.registry"),
}


def layer(module: str) -> int | None:
    """The index in :data:`LAYERS` of ``module``'s layer (``None``: the package ``taskexp`` itself, or a
    package of no layer)."""
    parts = module.split(".")
    return next((index for index, names in enumerate(LAYERS) if len(parts) > 1 and parts[1] in names), None)


def of_known_circle(edge: tuple[str, str], known_circles: set[frozenset[str]] | None = None) -> bool:
    """Whether the import ``edge`` is one of a known circle's (of ``known_circles``, default
    :data:`KNOWN_CIRCLES`): from a module of the circle to a module of it or to a package holding one
    (``taskexp.trainers`` of ``taskexp.trainers.sb3``)."""
    importer, imported = edge
    return any((within(frozenset({importer}), known)
               and any(name == imported or name.startswith(imported + ".") for name in known))
               or within(frozenset({importer, imported}), known)
               for known in (KNOWN_CIRCLES if known_circles is None else known_circles))


def upward_imports(graph: dict[str, set[str]]) -> set[tuple[str, str]]:
    """The imports ``(a, b)`` of ``graph`` from a lower layer to a higher one."""
    ranks = {module: layer(module) for module in graph}  # None: the package taskexp, left out
    return {(module, imported) for module, imports in graph.items() for imported in imports
            if (low := ranks[module]) is not None and (high := ranks[imported]) is not None and low < high}


def within(circle: frozenset[str], known: frozenset[str]) -> bool:
    """Whether every module of ``circle`` is one of ``known`` or inside one of its packages."""
    return all(any(module == name or module.startswith(name + ".") for name in known) for module in circle)


def new_circles(found: set[frozenset[str]], known_circles: set[frozenset[str]]) -> set[frozenset[str]]:
    """The circles of ``found`` that lie within none of ``known_circles``."""
    return {circle for circle in found if not any(within(circle, known) for known in known_circles)}


def gone_circles(found: set[frozenset[str]], known_circles: set[frozenset[str]]) -> set[frozenset[str]]:
    """The circles of ``known_circles`` that no circle of ``found`` runs through any more (all of its modules,
    or modules inside its packages)."""
    return {known for known in known_circles
            if not any(within(circle, known) and len(circle) >= len(known) for circle in found)}


def module_name(path: Path, root: Path) -> str:
    """The dotted name of the module at ``path`` (a package: its ``__init__.py``)."""
    parts = path.relative_to(root.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imported_modules(source: str, known: set[str]) -> set[str]:
    """The modules of ``known`` that ``source`` imports (``from a import b`` imports ``a``, and ``a.b`` where
    that is a module), leaving out the imports under ``if TYPE_CHECKING:``."""
    found: set[str] = set()

    def visit(node: ast.AST) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and "TYPE_CHECKING" in ast.unparse(child.test):
                for statement in child.orelse:
                    visit_statement(statement)
            else:
                visit_statement(child)

    def visit_statement(node: ast.AST) -> None:
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.add(node.module)
            found.update(f"{node.module}.{alias.name}" for alias in node.names)
        else:
            visit(node)

    visit(ast.parse(source))
    return found & known


def import_graph(root: Path = ROOT) -> dict[str, set[str]]:
    """Module → the modules it imports, for every module below ``root``."""
    paths = {module_name(path, root): path for path in root.rglob("*.py")}
    modules = set(paths)
    return {name: imported_modules(path.read_text(), modules) - {name} for name, path in paths.items()}


def reachable(graph: dict[str, set[str]], start: str) -> set[str]:
    """The modules ``start`` imports, directly or through others."""
    seen: set[str] = set()
    todo = [start]
    while todo:
        for successor in graph[todo.pop()] - seen:
            seen.add(successor)
            todo.append(successor)
    return seen


def circles(graph: dict[str, set[str]]) -> set[frozenset[str]]:
    """The strongly connected components of more than one module: modules that each reach the other."""
    reach = {module: reachable(graph, module) for module in graph}
    return {frozenset({module} | {other for other in reach[module] if module in reach[other]})
            for module in graph if module in reach[module]}


def test_the_finder_sees_a_circle_through_a_late_import_but_not_through_type_checking(tmp_path):
    package = tmp_path / "pkg"
    package.mkdir()
    (package / "__init__.py").write_text("")
    (package / "a.py").write_text("from pkg.b import thing\n")
    (package / "b.py").write_text("def thing():\n    from pkg.c import other\n")
    (package / "c.py").write_text("import pkg.a\n")
    (package / "d.py").write_text("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from pkg.e import x\n")
    (package / "e.py").write_text("from pkg import d\n")
    graph = import_graph(package)
    assert graph["pkg.a"] == {"pkg.b"} and graph["pkg.d"] == set() and graph["pkg.e"] == {"pkg", "pkg.d"}
    assert circles(graph) == {frozenset({"pkg.a", "pkg.b", "pkg.c"})}


def test_no_new_import_circles():
    new = new_circles(circles(import_graph()), KNOWN_CIRCLES)
    assert not new, "import circles: " + "; ".join(" ↔ ".join(sorted(circle)) for circle in new)


def test_the_known_circles_are_still_there():
    """A circle broken meanwhile is taken off :data:`KNOWN_CIRCLES`, so that it cannot come back unseen."""
    gone = gone_circles(circles(import_graph()), KNOWN_CIRCLES)
    assert not gone, "broken circles still in KNOWN_CIRCLES: " + "; ".join(" ↔ ".join(sorted(c)) for c in gone)


def test_a_known_circle_excuses_only_itself_and_is_missed_once_broken(tmp_path):
    """The bookkeeping of :data:`KNOWN_CIRCLES` (empty now) on a package of its own: a listed circle is no new
    one and excuses its own upward edges, a broken one is reported gone, an unlisted one is new."""
    package = tmp_path / "pkg"
    (package / "sub").mkdir(parents=True)
    for name in ("__init__.py", "sub/__init__.py"):
        (package / name).write_text("")
    (package / "a.py").write_text("def f():\n    from pkg.sub.b import g\n")
    (package / "sub" / "b.py").write_text("import pkg.a\n")
    (package / "c.py").write_text("import pkg.d\n")
    (package / "d.py").write_text("import pkg.c\n")
    known = {frozenset({"pkg.a", "pkg.sub"})}
    found = circles(import_graph(package))
    assert found == {frozenset({"pkg.a", "pkg.sub.b"}), frozenset({"pkg.c", "pkg.d"})}
    assert new_circles(found, known) == {frozenset({"pkg.c", "pkg.d"})} and not gone_circles(found, known)
    assert of_known_circle(("pkg.sub.b", "pkg.a"), known) and of_known_circle(("pkg.a", "pkg.sub"), known)
    assert not of_known_circle(("pkg.c", "pkg.d"), known) and not of_known_circle(("pkg.a", "pkg.sub.b"), set())
    (package / "sub" / "b.py").write_text("")  # broken: the entry must go
    found = circles(import_graph(package))
    assert gone_circles(found, known) == known and new_circles(found, set()) == {frozenset({"pkg.c", "pkg.d"})}


def test_the_method_and_trainer_registries_import_no_trainer():
    """The registries stay light and below the trainers: checks of a run need neither torch nor a trainer."""
    graph = import_graph()
    for module in ("taskexp.methods", "taskexp.trainers.registry", "taskexp.trainers", "taskexp.agents.config"):
        assert not {name for name in graph[module] if name.startswith(("taskexp.trainers.batched",
                                                                         "taskexp.trainers.sb3"))}, module


def test_every_module_has_a_layer():
    assert not [module for module in import_graph() if module != "taskexp" and layer(module) is None]


def test_imports_go_downward():
    """Upward imports are :data:`KNOWN_UPWARD` (at most one) or edges of a known circle, and each known one
    is still there (a removed one is taken off the list, so that it cannot come back unseen)."""
    graph = import_graph()
    upward = upward_imports(graph)
    in_circles = {edge for edge in upward if of_known_circle(edge)}
    assert upward - in_circles == KNOWN_UPWARD, "imports from a lower layer to a higher one: " + "; ".join(
        f"{a} → {b}" for a, b in sorted(upward - in_circles - KNOWN_UPWARD)) + " (or known ones gone: " + \
        "; ".join(f"{a} → {b}" for a, b in sorted(KNOWN_UPWARD - upward)) + ")"
    assert len(KNOWN_UPWARD) <= 1
