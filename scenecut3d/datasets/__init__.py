"""Datasets: synthetic scenes with exact ground truth (readers of real datasets come later)."""

from .synthetic import SyntheticScene, default_scene, generate_scene, write_scene

__all__ = ["SyntheticScene", "generate_scene", "default_scene", "write_scene"]
