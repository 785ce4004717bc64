"""The package layout: one subpackage per stage, data flowing one way, no import cycles.

Every ``import``/``from ... import`` of a pfva_dyn module anywhere in the source (module level
or inside a function) is an edge; imports under ``if TYPE_CHECKING:`` are type annotations
only and are left out.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "pfva_dyn"

# stage → rank; a stage may import only stages of lower rank (and itself). ``_atomic`` (atomic
# file writing), ``_dask`` (connecting to a Dask cluster), ``_scratch`` (arrays in scratch
# files) and ``_validate`` (checks of user input) are the private modules below the stages:
# every stage may use them.
RANK = {"_atomic": -1, "_dask": -1, "_scratch": -1, "_validate": -1, "model": 0, "measure": 0,
        "dynamics": 1,
        "simulate": 2, "diagnose": 3, "studies": 3, "view": 4, "bench": 5, "cli": 6}


# the rooms of a diagnosis, inside ``diagnose/``, in the order a run goes through them: a
# sub-stage may import only sub-stages of lower rank (and itself). ``synthetic`` (runs with
# hidden effects) stands on the library and the states; the package ``__init__`` re-exports
# them all.
DIAGNOSE_RANK = {"long": 0, "states": 1, "library": 2, "synthetic": 3, "selection": 3,
                 "runs": 4, "report": 5}


def _module_name(path: Path) -> str:
    rel = path.relative_to(SRC.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


MODULES = {_module_name(p): p for p in SRC.rglob("*.py")}


def _is_package(mod: str) -> bool:
    return MODULES[mod].name == "__init__.py"


def _type_checking_nodes(tree: ast.AST) -> set[int]:
    skip: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            for sub in node.body:
                skip.update(id(n) for n in ast.walk(sub))
    return skip


def _resolve(mod: str, node: ast.ImportFrom | ast.Import) -> list[str]:
    """pfva_dyn modules an import statement loads."""
    out: list[str] = []
    if isinstance(node, ast.Import):
        return [a.name for a in node.names if a.name in MODULES]
    if node.level:
        base = mod.split(".") if _is_package(mod) else mod.split(".")[:-1]
        base = base[: len(base) - (node.level - 1)]
        target = ".".join(base + ([node.module] if node.module else []))
    else:
        target = node.module or ""
    if target not in MODULES:
        return out
    subs = [f"{target}.{a.name}" for a in node.names if f"{target}.{a.name}" in MODULES]
    if len(subs) < len(node.names):  # names from the package itself, not only submodules
        out.append(target)
    return out + subs


def _edges() -> dict[str, set[str]]:
    edges: dict[str, set[str]] = {}
    for mod, path in MODULES.items():
        tree = ast.parse(path.read_text())
        skip = _type_checking_nodes(tree)
        deps: set[str] = set()
        for node in ast.walk(tree):
            if isinstance(node, (ast.Import, ast.ImportFrom)) and id(node) not in skip:
                deps.update(d for d in _resolve(mod, node) if d != mod)
        edges[mod] = deps
    return edges


EDGES = _edges()


def _stage(mod: str) -> str | None:
    parts = mod.split(".")
    return parts[1] if len(parts) > 1 and parts[1] in RANK else None


def _substage(mod: str) -> str | None:
    parts = mod.split(".")
    return parts[2] if len(parts) > 2 and parts[1] == "diagnose" else None


def test_tree_has_the_stages():
    for stage in RANK:
        if stage.startswith("_"):
            continue
        assert (SRC / stage / "__init__.py").is_file(), f"missing stage package {stage}/"
    flat = sorted(p.name for p in SRC.glob("*.py"))
    assert flat == ["__init__.py", "__main__.py", "_atomic.py", "_dask.py", "_scratch.py",
                    "_validate.py"], \
        f"modules outside stages: {flat}"


def test_imports_follow_the_stage_order():
    bad = []
    for mod, deps in EDGES.items():
        s = _stage(mod)
        for d in deps:
            t = _stage(d)
            if t is None or s is None:
                # the top-level package may re-export any stage but the CLI; only
                # ``python -m pfva_dyn`` (__main__) runs the CLI
                if t == "cli" and mod != "pfva_dyn.__main__":
                    bad.append(f"{mod} -> {d} (nothing imports cli)")
                if s is not None and t is None and d == "pfva_dyn":
                    bad.append(f"{mod} -> {d} (a stage imports the top-level package)")
                continue
            if t == s:
                continue
            if RANK[t] >= RANK[s]:
                bad.append(f"{mod} ({s}) -> {d} ({t})")
    assert not bad, "imports against the stage order:\n" + "\n".join(sorted(bad))


def test_diagnose_has_its_sub_stages():
    diag = SRC / "diagnose"
    for sub, _ in sorted(DIAGNOSE_RANK.items(), key=lambda kv: kv[1]):
        path = diag / sub
        assert (path / "__init__.py").is_file() or path.with_suffix(".py").is_file(), \
            f"missing diagnose sub-stage {sub}"
    flat = sorted(p.name for p in diag.glob("*.py"))
    assert flat == ["__init__.py", "synthetic.py"], f"modules outside the sub-stages: {flat}"
    subs = sorted(p.name for p in diag.iterdir() if (p / "__init__.py").is_file())
    assert subs == sorted(k for k in DIAGNOSE_RANK if k != "synthetic"), subs
    assert all(_substage(m) in DIAGNOSE_RANK for m in MODULES if m.startswith(
        "pfva_dyn.diagnose.")), "a diagnose module outside the sub-stages"


def _against(rank: dict[str, int], stage_of, edges: dict[str, set[str]]) -> list[str]:
    """Imports from a (sub-)stage to one of the same or higher rank but itself."""
    bad = []
    for mod, deps in edges.items():
        s = stage_of(mod)
        for d in deps:
            t = stage_of(d)
            if s is not None and t is not None and t != s and rank[t] >= rank[s]:
                bad.append(f"{mod} ({s}) -> {d} ({t})")
    return sorted(bad)


def test_diagnose_imports_follow_the_sub_stage_order():
    bad = _against(DIAGNOSE_RANK, _substage, EDGES)
    assert not bad, "imports against the order of diagnose's sub-stages:\n" + "\n".join(bad)


def _cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []
    counter = [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in edges.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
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

    for v in sorted(edges):
        if v not in index:
            visit(v)
    return out


def test_no_import_cycles():
    cycles = _cycles(EDGES)
    assert not cycles, f"import cycles between pfva_dyn modules: {cycles}"


def test_checker_catches_violations():
    """The checks themselves fail on a cycle and on an import against the order."""
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []
    node = ast.parse("from ..diagnose import Identifier").body[0]
    assert _resolve("pfva_dyn.studies.tasks", node) == ["pfva_dyn.diagnose"]
    node = ast.parse("from . import effects").body[0]
    assert _resolve("pfva_dyn.model", node) == ["pfva_dyn.model.effects"]
    node = ast.parse("from ..model import PFVARobot, effects").body[0]
    assert _resolve("pfva_dyn.dynamics.fast", node) == ["pfva_dyn.model", "pfva_dyn.model.effects"]
    node = ast.parse("from ..states.noise import bias").body[0]
    assert _resolve("pfva_dyn.diagnose.selection.identify", node) \
        == ["pfva_dyn.diagnose.states.noise"]
    back = {"pfva_dyn.diagnose.states.noise": {"pfva_dyn.diagnose.selection.gram"},
            "pfva_dyn.diagnose.selection.gram": {"pfva_dyn.diagnose.long.scratch"},
            "pfva_dyn.diagnose.synthetic": {"pfva_dyn.diagnose.selection"}}
    assert _against(DIAGNOSE_RANK, _substage, back) == [
        "pfva_dyn.diagnose.states.noise (states) -> pfva_dyn.diagnose.selection.gram "
        "(selection)",
        "pfva_dyn.diagnose.synthetic (synthetic) -> pfva_dyn.diagnose.selection (selection)"]


@pytest.mark.parametrize("a,b", [("model", "measure"), ("measure", "model"),
                                 ("diagnose", "studies"), ("studies", "diagnose")])
def test_siblings_do_not_import_each_other(a, b):
    bad = [f"{m} -> {d}" for m, deps in EDGES.items() if _stage(m) == a
           for d in deps if _stage(d) == b]
    assert not bad, bad


def test_modules_stay_small_or_say_why():
    long = []
    for mod, path in MODULES.items():
        text = path.read_text()
        n = text.count("\n")
        doc = ast.get_docstring(ast.parse(text)) or ""
        # (inside the diagnosis no module may say why: none is over 800 lines)
        if n > 800 and ("cohesive" not in doc or mod.startswith("pfva_dyn.diagnose")):
            long.append(f"{mod}: {n} lines")
    assert not long, f"modules over 800 lines without a reason in their docstring: {long}"
