"""Plant models of fditk (installed as ``fditk_models``): URDFs and closed-form references."""
from importlib import resources as _resources

__all__ = ["model_path"]


def model_path(name: str) -> str:
    """Path of a model file shipped in ``fditk_models`` (e.g. ``"planar_2r.urdf"``)."""
    p = _resources.files(__name__).joinpath(name)
    if not p.is_file():
        raise FileNotFoundError(f"fditk_models has no file {name!r}")
    return str(p)
