"""`stewart calibrate rigid DATASET...`: the rigid model's strut length map fitted to measured
poses (the paper's "appropriately calibrated" rigid model)."""

from __future__ import annotations

from typing import Annotated, Any

import typer

from stewart_cli.cli.confirm import DECLINED, YesFlag, confirm_write
from stewart_cli.cli.context import JsonFlag, UnitsCommand, console, emit, state, table
from stewart_cli.cli.dataset_args import DATASETS, read_session_datasets
from stewart_cli.cli.units import SEED_MAX, number_option

PRODUCER = "stewart calibrate rigid (linear strut map, soft-L1 least squares per strut)"
HELD_OUT = 0.2  # of the samples, for the before/after errors
MIN_SAMPLES = 30


def register_into(group: typer.Typer) -> None:
    group.command("rigid", cls=UnitsCommand)(rigid)


def rigid(
    ctx: typer.Context,
    datasets: DATASETS,
    seed: Annotated[int, number_option("--seed", low=0, high=SEED_MAX,
                                       help="Seed of the held-out split.")] = 0,
    yes: YesFlag = False,
    json: JsonFlag = False,
) -> None:
    """Fit the strut length map (length_at_zero_mm, mm_per_deg per strut; linear in the joint
    angle) to the measured poses by robust least squares; print the rigid model's strut length
    error before and after on held-out samples; write platform.toml (comments kept, [meta]
    stamped; asks first, --yes: don't)."""
    import numpy as np

    from stewart_cli.config import PLATFORM_FILE
    from stewart_cli.errors import ConfigError
    from stewart_cli.kinematics.fit import fit_strut_map, measured_lengths

    cli = state(ctx)
    config = cli.session.config
    folder = cli.options.calibration_dir
    collection, _ = read_session_datasets(cli, datasets, MIN_SAMPLES)
    data = collection.data
    order = np.random.default_rng(seed).permutation(len(data))
    held = order[:max(1, round(HELD_OUT * len(data)))]
    fit_rows = order[len(held):]
    try:
        fit = fit_strut_map(config, data.commanded[fit_rows], data.pose[fit_rows])
    except ValueError as exc:
        raise ConfigError(f"{', '.join(str(p) for p in datasets)}: {exc}; nothing was "
                          "written") from None

    def length_error_mm(model_config: Any) -> float:
        """Median |strut length the measured pose needs - the map's length for the commanded
        joint| over the held-out samples: the rigid model's error where it lives (the pose
        error it causes is `stewart ik eval`'s rigid column)."""
        needed = measured_lengths(model_config, data.pose[held])
        mapped = (model_config.length_at_zero
                  + model_config.length_per_rad * data.commanded[held])
        return float(np.median(np.abs(needed - mapped)) * 1000.0)

    before, after = length_error_mm(config), length_error_mm(fit.apply(config))
    path = folder / PLATFORM_FILE
    result: dict[str, Any] = {
        "file": str(path), "samples": fit.samples, "held_out": len(held),
        "length_at_zero_mm": list(fit.length_at_zero_mm), "mm_per_deg": list(fit.mm_per_deg),
        "previous": {"length_at_zero_mm": config.struts.length_at_zero_mm,
                     "mm_per_deg": config.struts.mm_per_deg},
        "residual_rms_mm": list(fit.residual_rms_mm),
        "held_out_length_error_mm": {"before": round(before, 4), "after": round(after, 4)},
    }
    if not json:
        rows = [[i + 1, config.struts.length_at_zero_mm[i], fit.length_at_zero_mm[i],
                 config.struts.mm_per_deg[i], fit.mm_per_deg[i], fit.residual_rms_mm[i]]
                for i in range(6)]
        console().print(table(f"strut length map for {path}",
                              ["strut", "L(0) before (mm)", "L(0) after (mm)",
                               "before (mm/deg)", "after (mm/deg)", "residual rms (mm)"], rows))
        console().print(f"rigid model on {len(held)} held-out samples: median strut length "
                        f"error {before:.2f} mm before, {after:.2f} mm after")
    if not confirm_write(path, yes):
        emit(json, {**result, "status": DECLINED, "written": False},
             lambda out: out.print("nothing written"))
        return
    fit.write(path, PRODUCER)
    cli.session.close()
    cli.session.reload_calibration()
    emit(json, {"status": "ok", **result, "written": True},
         lambda out: out.print(f"written to {path}; a residual model trained on the old map is "
                               "refused until trained again"))
