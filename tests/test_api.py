"""The public API and the layering rules of the package (scikit-learn's
``test_import_all_consistency``, plus the house rules of STYLE.md checked on the source)."""
import ast
import importlib
import pkgutil
from pathlib import Path

import pytest

import fditk

PKG = Path(fditk.__file__).resolve().parent
MODULES = sorted(m.name for m in pkgutil.walk_packages([str(PKG)], "fditk.")
                 if not m.name.endswith("__main__"))


def _tree(mod):
    path = Path(importlib.import_module(mod).__file__)
    return path, ast.parse(path.read_text(), str(path))


@pytest.mark.parametrize("mod", ["fditk"] + [m for m in MODULES
                                            if not m.startswith("fditk.cli.")
                                            and not m.rsplit(".", 1)[1].startswith("_")])
def test_every_name_in_all_exists(mod):
    m = importlib.import_module(mod)
    names = getattr(m, "__all__", None)
    assert names is not None, f"{mod} has no __all__"
    assert len(names) == len(set(names)), f"{mod}.__all__ lists a name twice"
    for name in names:
        assert hasattr(m, name), f"{mod}.__all__ names {name!r}, which does not exist"


def test_top_level_names_cover_every_room():
    for room in ("io", "model", "residuals", "diagnosis", "fdi", "bank", "fmu"):
        sub = importlib.import_module(f"fditk.{room}")
        assert set(sub.__all__) & set(fditk.__all__), f"fditk.{room} has no top-level name"
    for name in ("MomentumResidual", "Diagnosis", "FaultDetector", "ObserverBank",
                 "export_robot_fmu", "FditkError", "load_robot", "read_robot_log"):
        assert name in fditk.__all__


def test_every_error_is_an_fditk_error():
    import fditk.errors as errors

    for name in errors.__all__:
        cls = getattr(errors, name)
        if issubclass(cls, Warning):
            assert issubclass(cls, errors.FditkWarning)
        else:
            assert issubclass(cls, errors.FditkError), name
    for name in ("LogFormatError", "RobotModelError", "EffectError", "ModelFileError",
                 "BankError"):
        assert issubclass(getattr(errors, name), ValueError), name


def _calls(tree):
    for node in ast.walk(tree):
        if isinstance(node, ast.Call):
            f = node.func
            if isinstance(f, ast.Name):
                yield f.id, node.lineno
            elif isinstance(f, ast.Attribute) and isinstance(f.value, ast.Name):
                yield f"{f.value.id}.{f.attr}", node.lineno


LIBRARY = [m for m in MODULES if not m.startswith("fditk.cli")]


@pytest.mark.parametrize("mod", LIBRARY)
def test_library_never_prints_changes_directory_or_picks_a_backend(mod):
    path, tree = _tree(mod)
    bad = [(name, line) for name, line in _calls(tree)
           if name in ("print", "os.chdir", "matplotlib.use")]
    assert not bad, f"{path}: {bad} (log through logging.getLogger('fditk'); return results)"


@pytest.mark.parametrize("mod", MODULES)
def test_library_never_imports_the_plant_package(mod):
    path, tree = _tree(mod)
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module:
            assert not node.module.startswith("fditk_models"), f"{path}:{node.lineno}"
        elif isinstance(node, ast.Import):
            for a in node.names:
                assert not a.name.startswith("fditk_models"), f"{path}:{node.lineno}"


def test_registered_plants_are_found():
    from fditk.registry import registered_fmu_plants, registered_robots

    assert "planar_2r" in registered_robots()
    assert {"soft_trunk", "soft_trunk_lagged"} <= set(registered_fmu_plants())
    assert fditk.load_robot("planar_2r").joint_names == ["joint1", "joint2"]


def test_typed_package():
    assert (PKG / "py.typed").is_file()


@pytest.mark.parametrize("mod", [m for m in MODULES if m.startswith("fditk.cli")])
def test_the_command_line_does_no_numerics_or_plotting(mod):
    path, tree = _tree(mod)
    for node in ast.walk(tree):
        names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                 else [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
        for name in names:
            assert not name.split(".")[0] in ("numpy", "matplotlib", "scipy"), \
                f"{path}:{node.lineno} imports {name}: compute in the library, print its result"


# ------------------------------------------------------------------------- layering
#: The rooms of the package from the bottom up: a module may import only from its own
#: room or from a room of a lower layer; the rooms of one layer do not import each other.
#: ``_validation`` (the parameter checks) and ``registry`` (the entry points of plant
#: packages) need nothing but the errors; ``report`` (figures and HTML pages) writes
#: through ``io``, as ``result`` (the protocol of the result classes) does; ``fdi``
#: builds on ``diagnosis`` (identifying a detected fault) and ``design`` on it (the
#: information of an effect), ``fleet`` runs both; ``fditk`` is the package's own
#: ``__init__`` (its public names), which only the CLI reads.
LAYERS = [("errors",), ("_validation",), ("registry",), ("io",), ("report", "result"),
          ("model",), ("codegen",), ("residuals",), ("diagnosis", "bank", "fmu"), ("fdi", "design"),
          ("fleet",), ("fditk",), ("cli",)]
LEVEL = {room: i for i, rooms in enumerate(LAYERS) for room in rooms}


def _module_files():
    """``{module name: path}`` of every module of the package (``__main__`` included)."""
    out = {}
    for path in sorted(PKG.rglob("*.py")):
        parts = list(path.relative_to(PKG.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def _imports(name, source, package, modules) -> set:
    """The modules of ``modules`` that the source of module ``name`` (in ``package``)
    imports: every ``import`` and ``from ... import`` statement, at module level or
    inside a function."""
    deps = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            deps |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = package.split(".")[:len(package.split(".")) - node.level + 1]
                base = ".".join(up + ([node.module] if node.module else []))
            deps |= {f"{base}.{a.name}" if f"{base}.{a.name}" in modules else base
                     for a in node.names}
    return {d for d in deps if d in modules and d != name}


def _import_graph() -> dict:
    """``{module: {fditk modules it imports}}``."""
    files = _module_files()
    return {name: _imports(name, path.read_text(), name if path.name == "__init__.py"
                           else name.rpartition(".")[0], files)
            for name, path in files.items()}


def _against_layers(graph) -> list:
    return sorted(f"{m} -> {d}" for m, deps in graph.items() for d in deps
                  if _room(m) != _room(d) and LEVEL[_room(d)] >= LEVEL[_room(m)])


def _room(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "fditk"


def test_every_room_has_a_layer():
    assert {_room(m) for m in _module_files()} <= set(LEVEL), \
        f"rooms without a layer: {sorted({_room(m) for m in _module_files()} - set(LEVEL))}"


def test_imports_follow_the_layers():
    """No arrow against ``LAYERS`` (data flows one way: io -> model -> residuals -> the
    rooms that use residuals -> the CLI).  Every import counts, a function-level one too:
    importing inside a function is for heavy optional packages and start-up time, and
    does not make a dependency go away."""
    wrong = _against_layers(_import_graph())
    assert not wrong, "imports against the layers:\n" + "\n".join(wrong)


def _cycles(graph) -> list:
    """The strongly connected components of ``graph`` with more than one module."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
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

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_no_import_cycle():
    """No two modules import each other, directly or through others (function-level
    imports included: a cycle a lazy import hides is still one idea in two places)."""
    cycles = _cycles(_import_graph())
    assert not cycles, "import cycles: " + "; ".join(" <-> ".join(c) for c in cycles)


def test_the_layering_checks_can_fail():
    """The checks see a lazy import against the layers, relative imports, and a cycle
    through a lazy import."""
    modules = {"fditk.io.fastcsv", "fditk.io.logs", "fditk.io.arrow", "fditk.codegen",
               "fditk.codegen.build", "fditk.model.robots"}
    lazy = "def library():\n    from fditk.codegen.build import cached_build\n"
    graph = {"fditk.io.fastcsv": _imports("fditk.io.fastcsv", lazy, "fditk.io", modules)}
    assert graph == {"fditk.io.fastcsv": {"fditk.codegen.build"}}
    assert _against_layers(graph) == ["fditk.io.fastcsv -> fditk.codegen.build"]
    assert _against_layers({"fditk.codegen.build": {"fditk.io.fastcsv"}}) == []
    logs = _imports("fditk.io.logs", "def f():\n    from .arrow import read\n", "fditk.io",
                    modules)
    arrow = _imports("fditk.io.arrow", "from fditk.io.logs import Table\n", "fditk.io",
                     modules)
    assert _cycles({"fditk.io.logs": logs, "fditk.io.arrow": arrow}) == \
        [["fditk.io.arrow", "fditk.io.logs"]]
    assert _cycles({"fditk.io.logs": set(), "fditk.io.arrow": arrow}) == []


def test_the_robust_spread_is_defined_once():
    """``1.4826 * MAD`` is :func:`fditk._validation.robust_sd`; no other module writes the
    constant again (a number, not the docstrings that explain it)."""
    again = sorted(f"{name}:{node.lineno}" for name, path in _module_files().items()
                   if name != "fditk._validation"
                   for node in ast.walk(ast.parse(path.read_text()))
                   if isinstance(node, ast.Constant) and node.value == 1.4826)
    assert not again, f"1.4826 written again at {again}; use fditk._validation.robust_sd"
