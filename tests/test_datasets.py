"""Pose datasets: what is written is read back in SI; every defect is one line naming the file."""

import dataclasses
import math

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from stewart_cli.datasets.dataset import (
    METADATA_KEY,
    PoseDataset,
    read_dataset,
    read_datasets,
)
from stewart_cli.datasets.sampling import RASTER_DEG, random_joints, raster_joints
from stewart_cli.errors import ConfigError
from stewart_cli.identity import calibration_hash, platform_identity, rigid_hash

from conftest import CALIBRATION
from learned_data import shipped_hash, static_samples, write


@pytest.fixture
def dataset() -> PoseDataset:
    return static_samples(50, seed=3)


def test_round_trip_keeps_every_column_in_si(tmp_path, dataset):
    back = read_dataset(write(tmp_path / "d.parquet", dataset), shipped_hash())
    for field in dataclasses.fields(PoseDataset):
        if field.name == "meta":
            assert back.meta == dataset.meta
        elif field.name == "source":
            assert back.source.tolist() == dataset.source.tolist()
        else:
            np.testing.assert_allclose(getattr(back, field.name), getattr(dataset, field.name),
                                       rtol=0, atol=1e-12)


def test_file_columns_are_in_labelled_edge_units(tmp_path, dataset):
    table = pq.read_table(write(tmp_path / "d.parquet", dataset))
    assert math.isclose(table.column("z_mm")[0].as_py(), dataset.pose[0, 2] * 1000.0)
    assert math.isclose(table.column("commanded_j1_deg")[0].as_py(),
                        math.degrees(dataset.commanded[0, 0]))
    meta = table.schema.metadata[METADATA_KEY]
    assert b'"calibration_hash"' in meta and b'"schema_version":1' in meta
    assert set(table.column("calibration_hash").to_pylist()) == {shipped_hash()}


def test_missing_truncated_and_garbage_files_are_one_line_errors(tmp_path, dataset):
    path = write(tmp_path / "d.parquet", dataset)
    truncated = tmp_path / "truncated.parquet"
    truncated.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    garbage = tmp_path / "garbage.parquet"
    garbage.write_bytes(b"PAR1 this is not a dataset")
    for bad, phrase in ((tmp_path / "none.parquet", "dataset not found"),
                        (truncated, "corrupt or truncated"), (garbage, "corrupt or truncated"),
                        (tmp_path, "is a directory; give a pose dataset (a .parquet file)")):
        with pytest.raises(ConfigError) as info:
            read_dataset(bad)
        message = str(info.value)
        assert message.startswith(str(bad)) and phrase in message and "\n" not in message


def test_flipped_bytes_in_a_data_page_are_caught_not_read_as_values(tmp_path, dataset):
    path = write(tmp_path / "d.parquet", dataset)
    chunk = pq.ParquetFile(path).metadata.row_group(0).column(
        pq.read_schema(path).get_field_index("commanded_j1_deg"))
    data = bytearray(path.read_bytes())
    middle = chunk.data_page_offset + chunk.total_compressed_size // 2
    data[middle] ^= 0xFF  # inside the values: the file's structure still reads
    flipped = tmp_path / "flipped.parquet"
    flipped.write_bytes(bytes(data))
    with pytest.raises(ConfigError) as info:
        read_dataset(flipped)
    message = str(info.value)
    assert message.startswith(str(flipped)) and "corrupt or truncated" in message
    assert "\n" not in message


def test_parquet_without_our_metadata_or_a_column_is_refused(tmp_path, dataset):
    path = write(tmp_path / "d.parquet", dataset)
    table = pq.read_table(path)
    pq.write_table(table.replace_schema_metadata({}), tmp_path / "plain.parquet")
    with pytest.raises(ConfigError, match="not a stewart pose dataset"):
        read_dataset(tmp_path / "plain.parquet")
    pq.write_table(table.drop_columns(["measured_j4_deg"]), tmp_path / "short.parquet")
    with pytest.raises(ConfigError, match="'measured_j4_deg' is missing"):
        read_dataset(tmp_path / "short.parquet")


def test_non_finite_joints_name_the_row(tmp_path, dataset):
    commanded = dataset.commanded.copy()
    commanded[7, 2] = np.nan
    with pytest.raises(ConfigError, match="sample row 7: commanded joints not finite"):
        read_dataset(write(tmp_path / "d.parquet", dataclasses.replace(dataset,
                                                                       commanded=commanded)))


def test_unseen_samples_are_kept_in_the_file_and_dropped_for_fits(tmp_path, dataset):
    pose, count = dataset.pose.copy(), dataset.pose_count.copy()
    pose[:5], count[:5] = np.nan, 0
    path = write(tmp_path / "d.parquet", dataclasses.replace(dataset, pose=pose,
                                                             pose_count=count))
    assert len(read_dataset(path)) == 50
    collection = read_datasets([path], shipped_hash())
    assert len(collection.data) == 45 and collection.files[0].samples == 45
    np.testing.assert_allclose(collection.data.pose, dataset.pose[5:])


def test_a_seen_sample_without_a_pose_is_refused(tmp_path, dataset):
    pose = dataset.pose.copy()
    pose[3, 0] = np.inf
    with pytest.raises(ConfigError, match="sample row 3: pose not finite"):
        read_dataset(write(tmp_path / "d.parquet", dataclasses.replace(dataset, pose=pose)))


def test_another_calibration_is_refused_naming_both_hashes(tmp_path, calibration_copy, dataset):
    path = write(tmp_path / "d.parquet", dataset)
    toml = calibration_copy / "platform.toml"
    toml.write_text(toml.read_text().replace("zero_offset_ticks = [512,",
                                             "zero_offset_ticks = [520,"))
    from stewart_cli.config import load_platform_config

    other = calibration_hash(calibration_copy, load_platform_config(calibration_copy))
    assert other != shipped_hash()
    with pytest.raises(ConfigError) as info:
        read_datasets([path], other)
    assert str(path) in str(info.value) and shipped_hash() in str(info.value)
    assert other in str(info.value)


def test_calibration_hash_ignores_what_calibrate_rigid_fits(calibration_copy):
    from stewart_cli.config import load_platform_config

    toml = calibration_copy / "platform.toml"
    toml.write_text(toml.read_text().replace("mm_per_deg = [0.2892,", "mm_per_deg = [0.3,"))
    config = load_platform_config(calibration_copy)
    assert calibration_hash(calibration_copy, config) == shipped_hash()
    assert rigid_hash(config) != rigid_hash(load_platform_config(CALIBRATION))


def test_datasets_of_two_platforms_are_not_mixed(tmp_path, dataset):
    first = write(tmp_path / "a.parquet", dataset)
    other_meta = dataset.meta.model_copy(update={"seed": 1})
    second = write(tmp_path / "b.parquet", dataclasses.replace(dataset, meta=other_meta))
    with pytest.raises(ConfigError, match=r"b\.parquet: from the twin \(seed 1.*a\.parquet"):
        read_datasets([first, second], shipped_hash())


def test_too_few_samples_is_refused_with_the_count(tmp_path, dataset):
    path = write(tmp_path / "d.parquet", dataset)
    with pytest.raises(ConfigError, match="50 samples with a measured pose; at least 200"):
        read_datasets([path], shipped_hash(), min_samples=200)


def test_a_row_of_another_calibration_inside_a_file_is_refused(tmp_path, dataset):
    path = write(tmp_path / "d.parquet", dataset)
    table = pq.read_table(path)
    hashes = table.column("calibration_hash").to_pylist()
    hashes[11] = "0123456789abcdef"
    index = table.column_names.index("calibration_hash")
    table = table.set_column(index, "calibration_hash", pa.array(hashes))
    pq.write_table(table, path)
    with pytest.raises(ConfigError, match="sample row 11: calibration hash 0123456789abcdef"):
        read_dataset(path)


def test_platform_identity_of_the_twin_names_seed_and_parameters():
    identity = platform_identity("sim", CALIBRATION, 4)
    assert identity.seed == 4 and len(identity.twin_hash) == 16
    assert platform_identity("hardware", CALIBRATION, 4).seed is None


def test_raster_is_every_combination_once_shuffled_by_seed(config):
    joints = raster_joints(config, seed=0)
    assert joints.shape == (4096, 6)
    levels = np.round(np.degrees(joints), 9)
    assert set(np.unique(levels)) == set(RASTER_DEG)
    assert len({tuple(row) for row in levels}) == 4096
    np.testing.assert_array_equal(joints, raster_joints(config, seed=0))
    assert not np.array_equal(joints, raster_joints(config, seed=1))
    ordered = sorted(tuple(row) for row in levels)
    assert [tuple(row) for row in levels] != ordered  # shuffled


def test_random_commands_stay_within_the_limits(config):
    joints = random_joints(config, 5000, seed=2)
    assert joints.min() >= config.joint_min and joints.max() <= config.joint_max
    assert joints.max() - joints.min() > 0.95 * (config.joint_max - config.joint_min)


@pytest.mark.parametrize(("metadata", "phrase"), [
    (b"{not json", "metadata is not JSON"),
    (b'{"schema_version": 2}', r"dataset schema_version 2: this file was written for a newer "
     r"stewart-cli \(this one reads schema_version 1\); upgrade stewart-cli"),
    (b'{"schema_version": 0}', "dataset schema_version 0: must be 1"),
    (b'{"schema_version": 1, "backend": "sim"}', "metadata calibration_hash: Field required"),
])
def test_bad_metadata_is_refused(tmp_path, dataset, metadata, phrase):
    table = pq.read_table(write(tmp_path / "d.parquet", dataset))
    pq.write_table(table.replace_schema_metadata({METADATA_KEY: metadata}), tmp_path / "m.parquet")
    with pytest.raises(ConfigError, match=phrase):
        read_dataset(tmp_path / "m.parquet")


def test_a_dataset_given_twice_or_copied_is_refused_not_counted_twice(tmp_path, dataset):
    path = write(tmp_path / "d.parquet", dataset)
    copy = tmp_path / "copy.parquet"
    copy.write_bytes(path.read_bytes())
    with pytest.raises(ConfigError, match=r"d\.parquet: given twice .*pass each dataset once"):
        read_datasets([path, path], shipped_hash())
    with pytest.raises(ConfigError, match=r"copy\.parquet: the same file as .*d\.parquet"):
        read_datasets([path, copy], shipped_hash())
    other = write(tmp_path / "other.parquet", static_samples(50, seed=4))
    assert len(read_datasets([path, other], shipped_hash()).data) == 100


def test_datasets_that_share_samples_are_refused_naming_the_one_to_keep(tmp_path, dataset):
    """A copy that was resumed (or a file cut from another) hashes differently but holds the
    other's samples: they would count twice, as a copy would."""
    first = write(tmp_path / "d.parquet", dataset)
    more = static_samples(50, seed=4)
    resumed = write(tmp_path / "resumed.parquet",
                    PoseDataset.concatenate([dataset, more], dataset.meta))
    cut = write(tmp_path / "cut.parquet", dataset.select(np.arange(20)))
    mixed = write(tmp_path / "mixed.parquet", PoseDataset.concatenate(
        [dataset.select(np.arange(10)), static_samples(30, seed=5)], dataset.meta))
    for paths, message in (
            ([first, resumed], r"resumed\.parquet: 50 of its 100 samples are also in "
                               r".*d\.parquet .*count twice; pass only .*resumed\.parquet"),
            ([resumed, first], r"d\.parquet: 50 of its 50 samples are also in "
                               r".*resumed\.parquet .*pass only .*resumed\.parquet"),
            ([first, cut], r"cut\.parquet: 20 of its 20 .*pass only .*d\.parquet"),
            ([first, mixed], r"mixed\.parquet: 10 of its 40 .*pass datasets that do not share")):
        with pytest.raises(ConfigError, match=message):
            read_datasets(paths, shipped_hash())
    other = write(tmp_path / "other.parquet", more)
    assert len(read_datasets([first, other], shipped_hash()).data) == 100


def test_datasets_of_another_hold_payload_or_wear_are_not_mixed(tmp_path, dataset):
    first = write(tmp_path / "a.parquet", dataset)
    other = static_samples(50, seed=4)
    longer = dataclasses.replace(other, meta=other.meta.model_copy(update={"hold_s": 1.0}))
    loaded = dataclasses.replace(other, payload_kg=np.full(len(other), 2.0))
    worn = dataclasses.replace(other, wear_hours=other.wear_hours + 100.0)
    for name, changed, phrase in (("hold", longer, "hold_s 1, but"),
                                  ("payload", loaded, "payload_kg 2, but"),
                                  ("wear", worn, "wear_hours")):
        path = write(tmp_path / f"{name}.parquet", changed)
        with pytest.raises(ConfigError) as info:
            read_datasets([first, path], shipped_hash())
        message = str(info.value)
        assert message.startswith(str(path)) and phrase in message
        assert "pass datasets collected alike" in message
    alike = write(tmp_path / "alike.parquet", other)
    assert len(read_datasets([first, alike], shipped_hash()).data) == 100
