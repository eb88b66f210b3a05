"""Plants that other packages register: robots (URDFs) and FMU plants, found through entry
points, so the library never imports a plant package by name.

A package registers

* a robot in the group ``fditk.robots``: an object with ``urdf`` (path), ``lock``
  (joints locked by default) and ``description``;
* an FMU plant in the group ``fditk.fmu_plants``: an object with ``description``, a
  callable ``export(path, *, force=False) -> Path`` (an FMI 3.0 model-exchange FMU) and
  ``notes`` (what a master must know, e.g. a dead time the FMU does not hold).

* physical effects in the group ``fditk.effects``: a module whose import registers its
  effects with :func:`fditk.register_effect`, or an :class:`fditk.Effect` subclass (it is
  registered when loaded). The CLI loads them before every command, and also the modules
  or ``.py`` files given with ``fditk --plugin MODULE|FILE.py``, so a model file that
  names a user's effect loads in every command.

The bundled ``fditk_models`` package (the repository's ``models/``) registers the lecture's
planar 2R robot and the soft trunks this way (see ``pyproject.toml``).
"""
from __future__ import annotations

import importlib
import importlib.metadata
import importlib.util
import sys
from functools import lru_cache
from pathlib import Path

__all__ = ["registered_robots", "registered_fmu_plants", "registered_effect_plugins",
           "load_effect_plugins"]


def _group(name) -> dict:
    eps = importlib.metadata.entry_points()
    sel = eps.select(group=name) if hasattr(eps, "select") else eps.get(name, ())
    return {ep.name: ep for ep in sel}


@lru_cache(maxsize=None)
def _loaded(group, name):
    obj = _group(group)[name].load()
    return obj


def registered_robots() -> dict:
    """Robots registered by plant packages: ``{name: entry point}`` (load with ``.load()``)."""
    return _group("fditk.robots")


def registered_fmu_plants() -> dict:
    """FMU plants registered by plant packages: ``{name: entry point}``."""
    return _group("fditk.fmu_plants")


def robot_plugin(name):
    """The registered robot ``name`` (urdf, lock, description), or None."""
    return _loaded("fditk.robots", name) if name in registered_robots() else None


def fmu_plant(name):
    """The registered FMU plant ``name`` (description, export, notes), or None."""
    return _loaded("fditk.fmu_plants", name) if name in registered_fmu_plants() else None


def registered_effect_plugins() -> dict:
    """Effect plugins registered by packages: ``{name: entry point}`` (group ``fditk.effects``)."""
    return _group("fditk.effects")


def _import_plugin(spec: str):
    from fditk.errors import EffectError
    path = Path(spec)
    try:
        if spec.endswith(".py"):
            if not path.is_file():
                raise EffectError(f"plugin {spec!r}: no such file; give the path of a Python "
                                  f"file that registers effects, or an importable module name")
            name = f"fditk_plugin_{path.stem}"
            if name in sys.modules:
                return sys.modules[name]
            mspec = importlib.util.spec_from_file_location(name, path)
            module = importlib.util.module_from_spec(mspec)
            sys.modules[name] = module
            try:
                mspec.loader.exec_module(module)
            except BaseException:
                del sys.modules[name]
                raise
            return module
        return importlib.import_module(spec)
    except EffectError:
        raise
    except ImportError as e:
        raise EffectError(f"plugin {spec!r} cannot be imported ({e}); install it, put it on "
                          f"PYTHONPATH, or give the path of its .py file") from e
    except Exception as e:
        raise EffectError(f"plugin {spec!r} failed while loading: {type(e).__name__}: {e}") from e


def load_effect_plugins(modules=()) -> list:
    """Load the effect plugins: every ``fditk.effects`` entry point, then ``modules``.

    Parameters
    ----------
    modules : sequence of str
        Module names or paths of ``.py`` files whose import registers effects (with
        :func:`fditk.register_effect`).

    Returns
    -------
    list of str
        The names of the effects registered by this call.

    Raises
    ------
    EffectError
        A plugin that cannot be imported, fails while loading, or is not an effect.
    """
    plugins = registered_effect_plugins()
    if not plugins and not modules:
        return []
    from fditk.errors import EffectError
    from fditk.model.effects import EFFECTS, Effect, register_effect
    before = set(EFFECTS)
    for name, ep in sorted(plugins.items()):
        try:
            obj = ep.load()
        except Exception as e:
            raise EffectError(f"effect plugin {name!r} ({ep.value}) failed to load: "
                              f"{type(e).__name__}: {e}") from e
        if isinstance(obj, type):
            if not issubclass(obj, Effect):
                raise EffectError(f"effect plugin {name!r} ({ep.value}) is a class but not an "
                                  f"fditk.Effect subclass")
            if EFFECTS.get(obj.name) is not obj:
                register_effect(obj)
    for spec in modules or ():
        _import_plugin(str(spec))
    return sorted(set(EFFECTS) - before)
