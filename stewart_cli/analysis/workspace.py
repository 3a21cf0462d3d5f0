"""The paper's workspace analysis of a raster scan: bounds, axis correlation, point clouds.

Table "Workspace Limits" (per-axis minimum, maximum and total range), Table "Workspace
Correlation" (Pearson correlation between the six pose axes over the scan) and the figure of
the position and orientation point clouds with their convex hulls. Poses come in SI; tables and
figures are in mm and degrees. matplotlib is imported when the figure is drawn.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from stewart_cli.analysis.ik_error import AXES, UNITS

TO_DISPLAY = np.array([1000.0] * 3 + [180.0 / math.pi] * 3)
# The paper's Table "Workspace Limits", in mm and degrees: axis -> (minimum, maximum, total),
# as printed: its totals of roll, pitch and yaw (34.0, 34.3, 29.7) are not its maximum minus
# its minimum (34.1, 34.2, 29.2), and the sweep's amplitudes are percentages of those totals.
PAPER_LIMITS = {"x_mm": (-60.0, 60.0, 120.0), "y_mm": (-56.0, 61.0, 117.0),
                "z_mm": (237.0, 316.0, 79.0), "roll_deg": (-15.5, 18.6, 34.0),
                "pitch_deg": (-18.2, 16.0, 34.3), "yaw_deg": (-14.8, 14.4, 29.7)}
BOUNDS_COLUMNS = ["axis", "minimum", "maximum", "total", "paper minimum", "paper maximum",
                  "paper total"]


def workspace_bounds(poses: np.ndarray) -> dict[str, dict[str, float]]:
    """Per axis {"min", "max", "total"} in mm or degrees."""
    shown = np.asarray(poses) * TO_DISPLAY
    low, high = shown.min(axis=0), shown.max(axis=0)
    return {f"{axis}_{unit}": {"min": round(float(lo), 3), "max": round(float(hi), 3),
                               "total": round(float(hi - lo), 3)}
            for axis, unit, lo, hi in zip(AXES, UNITS, low, high, strict=True)}


def bounds_beside_paper(bounds: dict[str, dict[str, float]]) -> list[list[str | float]]:
    """Rows of :data:`BOUNDS_COLUMNS`: each axis's range beside the paper's (its scan of all
    4096 combinations), as `stewart scan` prints them and the report tabulates them."""
    rows: list[list[str | float]] = []
    for axis, b in bounds.items():
        rows.append([axis, b["min"], b["max"], b["total"], *PAPER_LIMITS[axis]])
    return rows


def axis_correlation(poses: np.ndarray) -> dict[str, dict[str, float]]:
    """Pearson correlation of every pair of axes, as the paper's table (row -> column)."""
    matrix = np.corrcoef(np.asarray(poses).T)
    return {row: {col: round(float(matrix[i, j]), 3) for j, col in enumerate(AXES)}
            for i, row in enumerate(AXES)}


def plot_point_clouds(poses: np.ndarray, path: Path, title: str = "Workspace") -> None:
    """Positions (mm) and orientations (deg) as 3-D point clouds with their convex hulls;
    writes a PNG (an unwritable path raises the OSError from writing it)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from scipy.spatial import ConvexHull, QhullError

    shown = np.asarray(poses) * TO_DISPLAY
    figure = Figure(figsize=(11.0, 5.0), layout="constrained")
    FigureCanvasAgg(figure)
    for index, (columns, label, unit) in enumerate((((0, 1, 2), "position", "mm"),
                                                   ((3, 4, 5), "orientation", "deg"))):
        axes = figure.add_subplot(1, 2, index + 1, projection="3d")
        cloud = shown[:, columns]
        axes.scatter(*cloud.T, s=4, alpha=0.6, color=f"C{index}")
        try:
            hull = ConvexHull(cloud)
            axes.plot_trisurf(*cloud.T, triangles=hull.simplices, color=f"C{index}", alpha=0.12,
                              linewidth=0.2, edgecolor="0.5")
        except (QhullError, ValueError):  # too few or coplanar points: the cloud alone
            pass
        names = [AXES[c] for c in columns]
        axes.set_xlabel(f"{names[0]} ({unit})")
        axes.set_ylabel(f"{names[1]} ({unit})")
        axes.set_zlabel(f"{names[2]} ({unit})")
        axes.set_title(f"{title}: {label}, {len(cloud)} poses")
    figure.savefig(path, format="png", dpi=110)
