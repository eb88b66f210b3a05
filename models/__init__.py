"""Plant models of fditk (installed as ``fditk.models``): URDFs and closed-form references."""
from importlib import resources as _resources

__all__ = ["model_path"]


def model_path(name: str) -> str:
    """Path of a model file shipped in ``fditk.models`` (e.g. ``"planar_2r.urdf"``)."""
    p = _resources.files(__name__).joinpath(name)
    if not p.is_file():
        raise FileNotFoundError(f"fditk.models has no file {name!r}")
    return str(p)
