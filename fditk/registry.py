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
  registered when loaded by :func:`fditk.model.plugins.load_effect_plugins`). The CLI
  loads them before every command, and also the modules or ``.py`` files given with
  ``fditk --plugin MODULE|FILE.py``, so a model file that names a user's effect loads in
  every command.

The bundled ``fditk_models`` package (the repository's ``models/``) registers the lecture's
planar 2R robot and the soft trunks this way (see ``pyproject.toml``).
"""
from __future__ import annotations

import importlib.metadata
from functools import lru_cache

__all__ = ["registered_robots", "registered_fmu_plants", "registered_effect_plugins"]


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
