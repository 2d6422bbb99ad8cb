"""Built-in models: the model files shipped in ``hopfield_id/model/models/``.

Each built-in model is defined once, as a TOML model file read by the same safe parser as
users' files (`modelfile`): ``manipulator`` (paper Section 5.1), ``nonlip`` (paper
Eq. 11, not linear in its parameters) and ``kinetic`` (a Michaelis-Menten model of the
study of the paper's open questions). Experiments that need other nominal values or
bounds derive them with
[`GrayBoxModel.with_parameters`][hopfield_id.model.GrayBoxModel.with_parameters].
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

from ..errors import ModelError
from .graybox import GrayBoxModel

__all__ = ["BUILTIN_MODELS", "get_model", "resolve_model"]


def _builtin_names() -> tuple[str, ...]:
    folder = files("hopfield_id.model") / "models"
    return tuple(sorted(p.name[: -len(".toml")] for p in folder.iterdir()
                        if p.name.endswith(".toml")))


#: Names of the built-in models.
BUILTIN_MODELS: tuple[str, ...] = _builtin_names()


def get_model(name: str) -> GrayBoxModel:
    """A built-in model by name (``manipulator``: paper Section 5.1; ``nonlip``: Eq. 11;
    ``kinetic``: a Michaelis-Menten model).

    Raises
    ------
    ModelError
        For an unknown name, listing the known ones.
    """
    from .modelfile import model_from_toml_text

    if name not in BUILTIN_MODELS:
        raise ModelError(
            f"unknown built-in model {name!r}; known models: {', '.join(BUILTIN_MODELS)}, or "
            "give a model file path ending in .toml"
        )
    resource = files("hopfield_id.model") / "models" / f"{name}.toml"
    return model_from_toml_text(resource.read_text(), source=f"<built-in model {name}>")


def resolve_model(name_or_path: str) -> GrayBoxModel:
    """A built-in model name or the path of a TOML model file."""
    path = Path(name_or_path)
    if path.suffix == ".toml":
        from .modelfile import load_model

        return load_model(path)
    return get_model(name_or_path)
