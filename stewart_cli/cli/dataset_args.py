"""What the commands that learn from pose datasets share (`ik train`, `calibrate rigid`): the
DATASET... argument, and reading those files for the session's calibration (a dataset of
another calibration is refused: its joint angles or poses mean something else)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

if TYPE_CHECKING:
    from stewart_cli.cli.context import CliState
    from stewart_cli.datasets.dataset import DatasetCollection

DATASETS = Annotated[list[Path], typer.Argument(
    metavar="DATASET", show_default=False,
    help="Pose datasets (.parquet) of the current calibration, from stewart scan or stewart "
    "collect.")]


def read_session_datasets(cli: CliState, paths: list[Path], min_samples: int
                          ) -> tuple[DatasetCollection, str]:
    """The datasets (at least ``min_samples`` poses between them) and the hash of the
    calibration they belong to, the session's."""
    from stewart_cli.datasets.dataset import read_datasets
    from stewart_cli.identity import calibration_hash

    digest = calibration_hash(cli.options.calibration_dir, cli.session.config)
    return read_datasets(paths, digest, min_samples), digest
