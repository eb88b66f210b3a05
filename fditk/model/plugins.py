"""Effect plugins: the ``fditk.effects`` entry points of installed packages
(:func:`fditk.registry.registered_effect_plugins`) and modules or ``.py`` files named on the
command line (``fditk --plugin``), whose import registers effects."""
from __future__ import annotations

import importlib
import importlib.util
import sys
from pathlib import Path

from fditk.errors import EffectError
from fditk.model.effects import EFFECTS, Effect, register_effect
from fditk.registry import registered_effect_plugins

__all__ = ["load_effect_plugins"]


def _import_plugin(spec: str):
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
