"""The package's layering, read from its source: every import of every module (at the top, inside functions,
under ``if TYPE_CHECKING``, and the ``importlib.import_module("mjquad....")`` of a literal name) runs only
downward through :data:`LAYERS`, and no modules import each other in a circle.

A layer may import the layers below it and itself; two layers on one floor (plant and controllers, say) know
nothing of each other. ``from mjquad import NAME`` is an import of the module the public API loads NAME from
(mjquad/__init__.py's table), or of the package's own constants (DEFAULT_MODEL, __version__) at the bottom.
"""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = ROOT / "mjquad"

#: floors from the bottom up; each entry is the first name under mjquad ("" = mjquad/__init__.py's constants).
LAYERS = (
    ("", "errors"),
    ("io", "registry"),
    ("vehicle",),
    ("sensors",),
    ("plant", "references", "controllers", "flightdata", "estimation"),
    ("sim", "factory", "identification"),
    ("tuning", "viz", "verify", "analysis", "validation"),
    ("sim2real",),       # the real vehicle's closed loop, calibrated with the validation's measures
    ("study",),
    ("envs",),
    ("bench",),          # measures everything below it, the environments too
    ("apps",),
    ("__main__",),
)
#: What a layer must not reach even where the floors allow it, and why.
ROLES = {
    ("envs", "study"): "the robustness conditions are the plant's vocabulary (mjquad.plant.robustness)",
    ("sim", "references"): "the loop takes any reference callable; mjquad's are filled in place by duck type",
}
FLOOR = {name: i for i, names in enumerate(LAYERS) for name in names}


def _modules(package: Path) -> dict[str, tuple[Path, bool]]:
    mods = {}
    for path in sorted(package.rglob("*.py")):
        parts = list(path.relative_to(package.parent).with_suffix("").parts)
        is_pkg = parts[-1] == "__init__"
        mods[".".join(parts[:-1] if is_pkg else parts)] = (path, is_pkg)
    return mods


def _public(package: Path) -> dict[str, str]:
    """The public API's table: name -> the module it is loaded from."""
    tree = ast.parse((package / "__init__.py").read_text(encoding="utf-8"))
    for node in tree.body:
        if isinstance(node, ast.AnnAssign | ast.Assign):
            targets = [node.target] if isinstance(node, ast.AnnAssign) else node.targets
            if any(isinstance(t, ast.Name) and t.id == "_PUBLIC" for t in targets):
                return {k: v[0] for k, v in ast.literal_eval(node.value).items()}
    raise AssertionError("mjquad/__init__.py has no _PUBLIC table")


def imports(package: Path = PACKAGE) -> list[tuple[str, str, int, bool]]:
    """Every (importer, imported module, line, exact) of the package's own modules; exact is False for an
    ``import_module(f"mjquad.pkg.{name}")``, whose module is known only up to its package."""
    mods, public = _modules(package), _public(package)
    root = package.name
    found = []
    for name, (path, is_pkg) in mods.items():
        if name == root:        # the public API: it loads every layer on first use, by design
            continue
        base = name.split(".") if is_pkg else name.split(".")[:-1]
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            targets, exact = [], True
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                mod = ".".join(base[:len(base) - node.level + 1] + ([node.module] if node.module else [])) \
                    if node.level else (node.module or "")
                for a in node.names:
                    if f"{mod}.{a.name}" in mods:
                        targets.append(f"{mod}.{a.name}")
                    elif mod == root:
                        targets.append(public.get(a.name, root))
                    else:
                        targets.append(mod)
            elif (isinstance(node, ast.Call) and getattr(node.func, "attr", getattr(node.func, "id", None))
                  in ("import_module", "__import__") and node.args):
                arg = node.args[0]
                text = arg.value if isinstance(arg, ast.Constant) else (
                    arg.values[0].value if isinstance(arg, ast.JoinedStr) and arg.values
                    and isinstance(arg.values[0], ast.Constant) else None)
                if isinstance(text, str) and text.startswith(root + "."):
                    targets, exact = [text.rstrip(".")], isinstance(arg, ast.Constant)
            for t in targets:
                if t == root or t.startswith(root + "."):
                    while t not in mods:            # an attribute of a module: the module
                        t = t.rsplit(".", 1)[0]
                    found.append((name, t, node.lineno, exact))
    return found


def _layer(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


def violations(edges) -> list[str]:
    bad = []
    for a, b, line, _ in edges:
        la, lb = _layer(a), _layer(b)
        if la == lb:
            continue
        if la not in FLOOR or lb not in FLOOR:
            bad.append(f"{a} or {b}: a layer this test does not place (add it to LAYERS)")
        elif FLOOR[lb] >= FLOOR[la]:
            where = "a layer above it" if FLOOR[lb] > FLOOR[la] else "a layer on its own floor"
            bad.append(f"{a} (line {line}) imports {b}: {where}")
        elif (la, lb) in ROLES:
            bad.append(f"{a} (line {line}) imports {b}: {ROLES[la, lb]}")
    return sorted(set(bad))


def cycles(edges) -> list[list[str]]:
    """The circles of the import graph (its strongly connected components with more than one module)."""
    graph: dict[str, set[str]] = {}
    for a, b, _, exact in edges:
        if a != b and exact:
            graph.setdefault(a, set()).add(b)
            graph.setdefault(b, set())
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    found = []

    def visit(v: str) -> None:      # Tarjan's algorithm
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                found.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return sorted(found)


def test_every_layer_imports_only_downward():
    bad = violations(imports())
    assert not bad, "imports against the layering:\n" + "\n".join(bad)


def test_no_modules_import_each_other_in_a_circle():
    found = cycles(imports())
    assert not found, "import circles:\n" + "\n".join(" <-> ".join(c) for c in found)


def test_every_layer_is_placed():
    layers = {_layer(m) for m in _modules(PACKAGE)}
    assert layers <= set(FLOOR), f"layers missing from LAYERS: {sorted(layers - set(FLOOR))}"


# --- the reader itself, on a package written here -------------------------------------------------------
def _write(root: Path, files: dict[str, str]) -> Path:
    for rel, text in files.items():
        path = root / "mjquad" / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return root / "mjquad"


@pytest.fixture
def toy(tmp_path):
    return _write(tmp_path, {
        "__init__.py": '_PUBLIC = {"Plant": ("mjquad.plant.base", "Plant")}\n',
        "errors.py": "",
        "vehicle/__init__.py": "",
        "vehicle/state.py": "def f():\n    from ..plant import base\n",             # lazy, relative, upward
        "plant/__init__.py": "",
        "plant/base.py": "from mjquad.vehicle.state import f\nfrom mjquad import DEFAULT_MODEL\n",
        "controllers/__init__.py": "",
        "controllers/lqr.py": "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from mjquad import Plant\n",
        "sim/__init__.py": "",
        "sim/loop.py": "import importlib\nimportlib.import_module(f'mjquad.envs.{1}')\n",
        "envs/__init__.py": "",
    })


def test_the_reader_finds_lazy_relative_type_only_public_and_importlib_imports(toy):
    edges = {(a, b) for a, b, _, _ in imports(toy)}
    assert ("mjquad.vehicle.state", "mjquad.plant.base") in edges
    assert ("mjquad.plant.base", "mjquad") in edges
    assert ("mjquad.controllers.lqr", "mjquad.plant.base") in edges
    assert ("mjquad.sim.loop", "mjquad.envs") in edges
    bad = violations(imports(toy))
    assert any(v.startswith("mjquad.vehicle.state (line 2) imports mjquad.plant.base: a layer above") for v in bad)
    assert any(v.startswith("mjquad.controllers.lqr (line 3) imports mjquad.plant.base: a layer on its own floor")
               for v in bad)
    assert any(v.startswith("mjquad.sim.loop (line 2) imports mjquad.envs: a layer above") for v in bad)
    assert not any(v.startswith("mjquad.plant.base") for v in bad)
    assert cycles(imports(toy)) == [["mjquad.plant.base", "mjquad.vehicle.state"]]
