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
    from fditk.plants import registered_fmu_plants, registered_robots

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
