"""Robots by name: the arms boundtrack ships and those of example-robot-data."""

from __future__ import annotations

import os
from pathlib import Path

from .errors import ModelError
from .robot import SHIPPED_MODELS, Robot, load_urdf, model_path


def resolve(name_or_path: str | os.PathLike[str], **kwargs: object) -> Robot:
    """A :class:`Robot` from a URDF path or a known robot name."""
    text = str(name_or_path)
    if text in SHIPPED_MODELS:
        return load_urdf(model_path(text), name=text, **kwargs)  # type: ignore[arg-type]
    p = Path(text)
    if p.suffix.lower() == ".urdf" or p.exists():
        return load_urdf(p, **kwargs)  # type: ignore[arg-type]
    raise ModelError(
        f"{text!r} is neither a URDF file nor a known robot; known: {', '.join(sorted(SHIPPED_MODELS))}"
    )
