"""Learned and residual IK in numpy: the fused network equals its reference, the domain refuses
what the data did not cover, limits are checked, and the model file refuses every defect."""

import json
import math
import re
import zipfile

import numpy as np
import pytest

from stewart_cli.config import load_platform_config
from stewart_cli.errors import ConfigError
from stewart_cli.geometry import Pose
from stewart_cli.identity import rigid_hash
from stewart_cli.kinematics.base import Reach
from stewart_cli.kinematics.domain import PoseDomain
from stewart_cli.kinematics.learned import LearnedKinematics, ResidualKinematics
from stewart_cli.kinematics.model_file import (
    Architecture,
    LearnedModel,
    ModelMeta,
    PlatformMeta,
    ValidationErrors,
    load_model,
    save_model,
)
from stewart_cli.kinematics.network import FusedNetwork, MlpWeights
from stewart_cli.kinematics.registry import load

from clirun import stewart
from conftest import CALIBRATION, REPO
from learned_data import shipped_hash

HIDDEN = (128, 128, 128)


def workspace_cloud(count: int = 3000, seed: int = 0) -> np.ndarray:
    """Poses around home in a box: x, y +-40 mm, z 250..300 mm, angles +-10 deg, plus the
    box's two extreme corners so the bounds are known exactly."""
    rng = np.random.default_rng(seed)
    low = np.array([-0.04, -0.04, 0.25, *np.radians([-10, -10, -10])])
    high = np.array([0.04, 0.04, 0.30, *np.radians([10, 10, 10])])
    return np.vstack([rng.uniform(low, high, (count, 6)), low, high])


def meta(kind: str = "learned", samples: int = 1000, calibration: str | None = None,
         rigid: str | None = None, halfspaces: int = 128) -> ModelMeta:
    config = load_platform_config(CALIBRATION)
    zero = ValidationErrors(samples=1, joints_deg=0, per_joint_deg=[0] * 6, pose_mm=0,
                            pose_deg=0, per_axis={}, check_mm=0, check_deg=0)
    return ModelMeta(
        kind=kind, created="2026-01-01", produced_by="test",
        calibration_hash=calibration or shipped_hash(), rigid_hash=rigid or rigid_hash(config),
        platform=PlatformMeta(backend="sim", seed=0, twin_hash="t"), datasets=[],
        samples={"train": samples, "validation": 0},
        architecture=Architecture(inputs=["x_m", "y_m", "z_m", "roll_rad", "pitch_rad",
                                          "yaw_rad"], hidden=list(HIDDEN),
                                  outputs="joints_minus_rigid_rad" if kind == "residual"
                                  else "joints_rad", halfspaces=halfspaces,
                                  forward_hidden=list(HIDDEN)),
        training={}, validation=zero, workspace_bounds={})


def layer_shapes() -> list[tuple[int, int]]:
    widths = [6, *HIDDEN, 6]
    return list(zip(widths[:-1], widths[1:], strict=True))


def constant_mlp(joints: np.ndarray) -> MlpWeights:
    """A network whose output is ``joints`` (rad) for every pose: all weights zero."""
    weights = tuple(np.zeros(shape, np.float32) for shape in layer_shapes())
    biases = tuple(np.zeros(b, np.float32) for _, b in layer_shapes())
    return MlpWeights(weights, biases, np.zeros(6), np.ones(6), np.asarray(joints, float),
                      np.ones(6))


def random_mlp(seed: int = 1) -> MlpWeights:
    rng = np.random.default_rng(seed)
    weights = tuple((rng.standard_normal((a, b)) / math.sqrt(a)).astype(np.float32)
                    for a, b in layer_shapes())
    biases = tuple((0.1 * rng.standard_normal(b)).astype(np.float32) for _, b in layer_shapes())
    cloud = workspace_cloud()
    return MlpWeights(weights, biases, cloud.mean(axis=0), cloud.std(axis=0),
                      np.radians(np.full(6, 135.0)), np.radians(np.full(6, 30.0)))


def constant_model(joints_deg: float | list[float], kind: str = "learned") -> LearnedModel:
    joints = np.radians(np.broadcast_to(np.asarray(joints_deg, float), (6,)))
    return LearnedModel(meta(kind), constant_mlp(joints), PoseDomain.from_poses(workspace_cloud()),
                        random_mlp(2))


# ---------------------------------------------------------------------------- network
def test_fused_network_equals_the_unfused_float64_reference():
    mlp = random_mlp()
    poses = workspace_cloud(count=5000, seed=7)  # more than two batch chunks
    network = FusedNetwork(mlp, PoseDomain.from_poses(poses))
    fused, inside = network.batch(poses)
    reference = mlp.forward(poses)
    assert inside.all()
    np.testing.assert_allclose(fused, reference, rtol=0, atol=2e-5)  # rad: float32 products
    for pose in poses[:50]:
        single, inside_one = network.single(tuple(pose))
        assert inside_one
        np.testing.assert_allclose(single, mlp.forward(pose)[0], rtol=0, atol=2e-5)


def test_network_jacobian_matches_central_differences():
    mlp = random_mlp()
    point = workspace_cloud()[17]
    step = 1e-6
    numeric = np.column_stack([(mlp.forward(point + e * step)[0] - mlp.forward(point - e * step)[0])
                               / (2 * step) for e in np.eye(6)])
    np.testing.assert_allclose(mlp.jacobian(point), numeric, rtol=1e-5, atol=1e-6)


# ---------------------------------------------------------------------------- domain
def test_every_training_pose_is_inside_its_domain():
    cloud = workspace_cloud()
    domain = PoseDomain.from_poses(cloud)
    assert domain.contains(cloud).all()
    _, inside = FusedNetwork(random_mlp(), domain).batch(cloud)
    assert inside.all()


def test_beyond_an_axis_bound_the_reason_names_axis_value_and_bound():
    domain = PoseDomain.from_poses(workspace_cloud())
    pose = np.array([0.0, 0.0, 0.330, 0.0, 0.0, 0.0])
    assert not domain.contains(pose)[0]
    assert domain.reason(pose) == "outside the learned model's workspace: z 330.0 mm > 300.0 mm"
    low = np.array([0.0, 0.0, 0.27, math.radians(-12.5), 0.0, 0.0])
    assert domain.reason(low) == ("outside the learned model's workspace: roll -12.5 deg < "
                                  "-10.0 deg")
    assert domain.bounds()["z_mm"] == pytest.approx((250.0, 300.0), abs=0.01)


def test_an_uncovered_corner_inside_the_axis_bounds_is_refused():
    """Data where pitch follows x (as on the platform): a large x with the opposite pitch is
    inside each axis's range but beyond the data."""
    rng = np.random.default_rng(3)
    x = rng.uniform(-0.05, 0.05, 4000)
    pitch = 5.0 * x + rng.normal(0, 0.01, 4000)  # rad: 0.05 m -> 14 deg
    cloud = np.c_[x, rng.uniform(-0.03, 0.03, 4000), rng.uniform(0.25, 0.3, 4000), np.zeros(4000),
                  pitch, rng.uniform(-0.1, 0.1, 4000)]
    domain = PoseDomain.from_poses(cloud)
    corner = np.array([0.04, 0.0, 0.275, 0.0, -0.2, 0.0])
    assert cloud[:, 0].max() > 0.04 and cloud[:, 4].min() < -0.2  # within each axis's range
    assert not domain.contains(corner)[0]
    reason = domain.reason(corner)
    assert "x 40.0 mm together with pitch -11.5 deg is beyond" in reason
    assert domain.contains(np.array([0.04, 0.0, 0.275, 0.0, 0.2, 0.0]))[0]  # the covered one


# ---------------------------------------------------------------------------- kinematics
def test_learned_ik_answers_inside_and_refuses_outside_without_joints(config):
    kinematics = LearnedKinematics(constant_model([100, 110, 120, 130, 140, 150]), config)
    solution = kinematics.ik(Pose(0.01, 0.0, 0.27, 0.0, 0.05, 0.0))
    assert solution.ok and solution.lengths is None
    np.testing.assert_allclose(np.degrees(solution.joints), [100, 110, 120, 130, 140, 150],
                               atol=1e-4)
    outside = kinematics.ik(Pose(0.0, 0.0, 0.330))
    assert outside.reach is Reach.OUTSIDE_MODEL and outside.joints is None
    assert outside.reason == "outside the learned model's workspace: z 330.0 mm > 300.0 mm"
    for bad in (Pose(x=math.nan, z=0.27), Pose(z=math.inf), Pose(z=0.27, yaw=-math.inf)):
        solution = kinematics.ik(bad)
        assert solution.reach is Reach.NON_FINITE and solution.joints is None
        assert kinematics.ik_batch(bad.as_array()).reach[0] == Reach.NON_FINITE


def test_learned_joints_beyond_a_limit_are_refused_with_the_joint(config):
    kinematics = LearnedKinematics(constant_model([100, 100, 280, 100, 100, 100]), config)
    solution = kinematics.ik(Pose(z=0.27))
    assert solution.reach is Reach.JOINT_ABOVE_MAX
    assert solution.reason == "joint 3 would be 280.0 deg, above its maximum 270.0 deg"
    below = LearnedKinematics(constant_model([100, -5, 100, 100, 100, 100]), config)
    assert below.ik(Pose(z=0.27)).reason == ("joint 2 would be -5.0 deg, below its minimum "
                                             "0.0 deg")


def test_batch_reach_codes_agree_with_single_poses(config):
    model = LearnedModel(meta(), random_mlp(), PoseDomain.from_poses(workspace_cloud()),
                         random_mlp(2))
    kinematics = LearnedKinematics(model, config)
    rng = np.random.default_rng(5)
    poses = np.c_[rng.uniform(-0.06, 0.06, (400, 2)), rng.uniform(0.23, 0.32, 400),
                  rng.uniform(-0.25, 0.25, (400, 3))]
    poses[3, 4] = math.nan
    batch = kinematics.ik_batch(poses)
    codes = set()
    for index, pose in enumerate(poses):
        single = kinematics.ik(Pose.from_array(pose))
        codes.add(single.reach)
        assert batch.reach[index] == single.reach
        if single.joints is not None:
            np.testing.assert_allclose(batch.joints[index], single.joints, atol=1e-5)
        else:
            assert (batch.joints[index] == 0).all()
    assert {Reach.OK, Reach.OUTSIDE_MODEL, Reach.NON_FINITE} <= codes


def test_residual_with_no_correction_is_the_rigid_model(config, kinematics):
    residual = ResidualKinematics(constant_model(0.0, kind="residual"), config)
    poses = workspace_cloud()[:200]  # the data the domain was made from: all inside
    rigid = kinematics.ik_batch(poses)
    batch = residual.ik_batch(poses)
    np.testing.assert_allclose(batch.joints[rigid.ok], rigid.joints[rigid.ok], atol=1e-6)
    pose = Pose.from_array(poses[0])
    np.testing.assert_allclose(residual.ik(pose).joints, kinematics.ik(pose).joints, atol=1e-6)


# ---------------------------------------------------------------------------- model file
def test_model_file_round_trips_and_is_repeatable(tmp_path):
    model = LearnedModel(meta(), random_mlp(), PoseDomain.from_poses(workspace_cloud()),
                         random_mlp(2))
    first, second = tmp_path / "a.npz", tmp_path / "b.npz"
    save_model(first, model)
    save_model(second, model)
    assert first.read_bytes() == second.read_bytes()
    back = load_model(first, "learned", shipped_hash())
    assert back.meta == model.meta
    for read, written in ((back.mlp, model.mlp), (back.forward, model.forward)):
        for a, b in zip(read.weights + read.biases, written.weights + written.biases,
                        strict=True):
            np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(back.domain.offsets, model.domain.offsets)
    with np.load(first) as archive:  # an ordinary npz: numpy alone reads it
        assert "weight_0" in archive.files


def test_truncated_garbage_or_missing_model_files_are_one_line_errors(tmp_path):
    path = tmp_path / "m.npz"
    save_model(path, constant_model(100))
    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes(path.read_bytes()[: path.stat().st_size * 2 // 3])
    flipped = bytearray(path.read_bytes())
    middle = len(flipped) // 2
    flipped[middle:middle + 40] = bytes(40)
    corrupt = tmp_path / "corrupt.npz"
    corrupt.write_bytes(bytes(flipped))
    garbage = tmp_path / "garbage.npz"
    garbage.write_text("weights, honestly")
    single = tmp_path / "single.npz"  # one .npy array, not an archive
    with single.open("wb") as handle:
        np.save(handle, np.zeros(3))
    invalid = "not a valid learned IK model (corrupt, truncated or not a model file); rebuild it"
    for bad, phrase in ((truncated, invalid), (corrupt, "corrupt"), (garbage, invalid),
                        (single, invalid), (tmp_path / "no.npz", "not found"),
                        (tmp_path, "is a directory; give a learned IK model file (.npz)")):
        with pytest.raises(ConfigError) as info:
            load_model(bad)
        assert str(info.value).startswith(str(bad)) and phrase in str(info.value)
        assert "\n" not in str(info.value)
        assert "pickle" not in str(info.value)  # numpy's advice to load it unsafely
    with pytest.raises(ConfigError, match="rebuild it with 'stewart ik train DATASET... "
                                          "--kind residual'"):
        load_model(garbage, "residual")


def test_model_of_another_kind_calibration_or_rigid_model_is_refused(tmp_path, config):
    path = tmp_path / "m.npz"
    save_model(path, constant_model(100, kind="residual"))
    with pytest.raises(ConfigError, match="a residual model, not a learned one"):
        load_model(path, "learned")
    with pytest.raises(ConfigError, match="trained for calibration .* the current calibration "
                                          "is 0000000000000000"):
        load_model(path, "residual", "0000000000000000")
    with pytest.raises(ConfigError, match="a residual on rigid model .* train the residual "
                                          "again"):
        load_model(path, "residual", shipped_hash(), "ffffffffffffffff")
    assert load_model(path, "residual", shipped_hash(), rigid_hash(config)).meta.kind == \
        "residual"


def test_a_missing_camera_file_is_named_rather_than_a_changed_tag_layout(calibration_copy):
    """Without camera.toml the calibration hash leaves out the tag layout (by design), so the
    shipped model no longer matches: the message says the file is missing, not that the
    servo zero, directions or tags changed."""
    (calibration_copy / "camera.toml").unlink()
    result = stewart(["--calibration", str(calibration_copy), "--ik", "learned", "move",
                      "--x", "1"])
    assert result.code == 2 and result.stderr.count("\n") == 1, result.stderr
    assert f"{calibration_copy / 'camera.toml'} is missing" in result.stderr
    assert f"'stewart init {calibration_copy}'" in result.stderr
    assert "changed since" not in result.stderr


def test_model_trained_on_too_few_samples_is_refused(tmp_path):
    model = constant_model(100)
    path = tmp_path / "m.npz"
    save_model(path, LearnedModel(meta(samples=150), model.mlp, model.domain, model.forward))
    with pytest.raises(ConfigError, match="trained on 150 samples; a model needs at least 200"):
        load_model(path)


def test_arrays_that_do_not_match_the_architecture_are_refused(tmp_path):
    path = tmp_path / "m.npz"
    save_model(path, constant_model(100))
    with np.load(path) as archive:
        arrays = {name: archive[name] for name in archive.files}
    arrays["weight_1"] = arrays["weight_1"][:, :64]
    with zipfile.ZipFile(path, "w") as out:
        for name, array in arrays.items():
            with out.open(f"{name}.npy", "w") as handle:
                np.lib.format.write_array(handle, array)
    with pytest.raises(ConfigError, match=r"'weight_1' is float32\[128, 64\], the architecture "
                                          r"needs float\[128, 128\]"):
        load_model(path)


# ---------------------------------------------------------------------------- registry, CLI
def test_ik_learned_loads_the_calibration_folders_model(calibration_copy, config):
    save_model(calibration_copy / "learned_ik.npz", constant_model(120))
    kinematics = load("learned", config, calibration_copy)
    assert kinematics.name == "learned"
    base = ["--calibration", str(calibration_copy), "--ik", "learned"]
    result = stewart([*base, "ik", "--z", "270", "--json"])
    assert result.code == 0 and '"joints_deg":[120.0' in result.stdout.replace(" ", "")
    refused = stewart([*base, "ik", "--z", "330", "--json"])
    assert refused.code == 3 and "z 330.0 mm > 300.0 mm" in refused.stdout


def test_the_refusal_learned_ik_md_shows_is_the_shipped_models():
    """docs/LEARNED_IK.md shows the shipped model refusing z 330 mm; after the model was
    retrained its bound read 315.6 mm where the command says 315.7."""
    doc = (REPO / "docs" / "LEARNED_IK.md").read_text()
    shown = re.search(r"^\$ stewart --ik learned ik --z 330\n(error: .*)$", doc, re.M)
    assert shown is not None, "the example is gone from docs/LEARNED_IK.md"
    result = stewart(["--calibration", str(CALIBRATION), "--ik", "learned", "ik", "--z", "330"])
    assert result.code == 3 and result.stderr.strip() == shown.group(1)

def test_move_outside_the_learned_workspace_moves_nothing(calibration_copy, tmp_path):
    save_model(calibration_copy / "learned_ik.npz", constant_model(120))
    result = stewart(["--calibration", str(calibration_copy), "--ik", "learned", "--runs",
                      str(tmp_path / "runs"), "move", "--z", "330", "--json"])
    assert result.code == 3 and "outside the learned model's workspace" in result.stderr
    assert "nothing moved" in result.stderr and not (tmp_path / "runs").exists()


def test_missing_model_file_is_exit_2_naming_it(calibration_copy):
    (calibration_copy / "residual_ik.npz").unlink(missing_ok=True)
    result = stewart(["--calibration", str(calibration_copy), "--ik", "residual", "ik"])
    assert result.code == 2
    assert f"{calibration_copy / 'residual_ik.npz'}: learned IK model not found" in result.stderr


def test_the_shell_commands_through_the_model_it_was_started_with(calibration_copy):
    save_model(calibration_copy / "learned_ik.npz", constant_model(120))
    script = "ik --z 270 --json\nik --z 330 --json\n"
    result = stewart(["--calibration", str(calibration_copy), "--ik", "learned", "shell"],
                     stdin=script)
    assert result.code == 3 and "z 330.0 mm > 300.0 mm" in result.stderr
    first, second = (json.loads(line) for line in result.stdout.splitlines())
    assert first["strut_lengths_mm"] is None
    assert first["joints_deg"][0] == pytest.approx(120.0, abs=1e-4)
    assert second["status"] == "unreachable" and second["joints_deg"] is None
