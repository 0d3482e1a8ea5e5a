"""The study's cases as scene presets (``sim/presets/*.toml``)."""

from __future__ import annotations

from importlib import resources

from analysis import InputError

from .scene import Scene, load_scene

__all__ = ["preset", "list_presets"]


def list_presets() -> list[str]:
    """Names of the shipped presets."""
    return sorted(p.name[:-5] for p in resources.files("sim").joinpath("presets").iterdir()
                  if p.name.endswith(".toml"))


def preset(name: str) -> Scene:
    """The shipped scene ``name`` (see :func:`list_presets`)."""
    names = list_presets()
    if name not in names:
        raise InputError(f"unknown preset {name!r}; known: {names}")
    res = resources.files("sim").joinpath("presets", f"{name}.toml")
    with resources.as_file(res) as path:
        return load_scene(path)
