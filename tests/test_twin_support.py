"""Shared builders for the digital-twin tests (no tests here): the calibration, tweaked twins."""

from __future__ import annotations

from pathlib import Path

from stewart_cli.config import PlatformConfig, load_platform_config
from stewart_cli.sim.params import SimConfig

CALIBRATION = Path(__file__).resolve().parents[1] / "calibration"


def platform_config() -> PlatformConfig:
    return load_platform_config(CALIBRATION)


def sim_config(**strut: float) -> SimConfig:
    """The shipped twin parameters with some strut parameters replaced."""
    base = SimConfig()
    return base.model_copy(update={"strut": base.strut.model_copy(update=strut)})


def symmetric_sim_config(**strut: float) -> SimConfig:
    """No manufacturing scatter: the home pose is exactly level."""
    return sim_config(scatter_length_m=0.0, scatter_extension_fraction=0.0,
                      scatter_stiffness_fraction=0.0, **strut)
