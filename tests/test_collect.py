"""`stewart scan` and `stewart collect` on the twin: what they measure is the twin's pose, the
files are complete, an interrupted collection resumes without repeating or losing samples."""

import dataclasses
import json
import shlex

import numpy as np
import pytest

from stewart_cli.analysis.workspace import workspace_bounds
from stewart_cli.config import load_platform_config
from stewart_cli.datasets.dataset import DatasetMeta, now_iso, read_dataset, write_dataset
from stewart_cli.experiments.collect import collect, raster_plan
from stewart_cli.experiments.visits import VisitTiming
from stewart_cli.identity import platform_identity
from stewart_cli.sim.params import load_sim_config
from stewart_cli.sim.platform import SimPlatform

from clirun import assert_contract, stewart
from conftest import CALIBRATION
from learned_data import shipped_hash, twin_reached

TO_DISPLAY = np.array([1000.0] * 3 + [57.29577951308232] * 3)


def one_json(result):
    lines = result.stdout.strip().splitlines()
    assert len(lines) == 1, result.stdout + result.stderr
    return json.loads(lines[0])


def test_scan_measures_the_twins_poses_and_writes_tables_and_figure(tmp_path):
    out = tmp_path / "scan.parquet"
    result = stewart(["--no-record", "scan", "--limit", "6", "--hold", "1", "--out", str(out),
                      "--json"])
    data = one_json(result)
    assert result.code == 0, result.stderr
    assert data["samples"] == 6 and data["seen"] == 6 and data["dataset"] == str(out)
    dataset = read_dataset(out, shipped_hash())
    assert dataset.source.tolist() == ["raster"] * 6 and dataset.sample.tolist() == list(range(6))
    levels = set(np.round(np.degrees(dataset.commanded), 6).ravel())
    assert levels <= {0.0, 90.0, 180.0, 270.0}
    assert (dataset.pose_count >= 15).all()  # 0.5 s of a 45 Hz camera
    # the camera's pose is the twin's: the static equilibrium of the joints the servos held,
    # up to the struts' hysteresis
    gap = np.abs(dataset.pose - twin_reached(dataset.measured)) * TO_DISPLAY
    assert gap[:, :3].max() < 5.0 and gap[:, 3:].max() < 2.0
    assert data["workspace_bounds"] == workspace_bounds(dataset.pose)
    tables = json.loads((tmp_path / "scan_workspace.json").read_text())
    assert tables["correlation"]["x"]["x"] == 1.0
    assert (tmp_path / "scan_workspace.png").read_bytes()[:4] == b"\x89PNG"
    assert dataset.meta.hold_s == 1.0 and dataset.meta.details["kind"] == "raster"


def test_collect_random_samples_and_metadata(tmp_path):
    out = tmp_path / "random.parquet"
    result = stewart(["--no-record", "collect", "--random", "4", "--seed", "5", "--hold", "1",
                      "--payload-kg", "0.5", "--out", str(out), "--json"])
    assert result.code == 0, result.stderr
    assert one_json(result)["samples"] == 4
    dataset = read_dataset(out, shipped_hash())
    assert dataset.source.tolist() == ["random"] * 4
    np.testing.assert_array_equal(dataset.payload_kg, 0.5)
    expected = np.random.default_rng(5).uniform(0, np.radians(270), (4, 6))
    np.testing.assert_allclose(dataset.commanded, expected, atol=1e-12)
    assert dataset.meta.produced_by == "stewart collect" and dataset.meta.seed == 0


def test_an_interrupted_scan_resumes_without_repeats_or_gaps(tmp_path, config):
    """Ctrl-C after seven samples: the file holds those seven; resuming visits the rest."""
    out = tmp_path / "scan.parquet"
    plan = raster_plan(config, seed=0, limit=12)
    identity = platform_identity("sim", CALIBRATION, 0)
    meta = DatasetMeta(calibration_hash=shipped_hash(), backend="sim", seed=0,
                       twin_hash=identity.twin_hash, created=now_iso(), produced_by="test",
                       hold_s=1.0, settle_window_s=0.5, details=plan.details)

    def interrupt_at_seven(done: int, total: int) -> None:
        if done == 7:
            raise KeyboardInterrupt

    sim_config = load_sim_config(CALIBRATION / "sim.toml")
    with SimPlatform(config, sim_config, seed=0) as sim, pytest.raises(KeyboardInterrupt):
        collect(sim, plan, out, meta, VisitTiming(hold_s=1.0), progress=interrupt_at_seven)
    assert read_dataset(out).sample.tolist() == list(range(7))
    result = stewart(["--no-record", "scan", "--limit", "12", "--hold", "1", "--resume", str(out),
                      "--json"])
    data = one_json(result)
    assert result.code == 0 and data["new_samples"] == 5 and data["samples"] == 12
    dataset = read_dataset(out)
    assert dataset.sample.tolist() == list(range(12))
    np.testing.assert_allclose(dataset.commanded, plan.commands, atol=1e-12)


def test_resuming_with_other_options_or_another_calibration_is_refused(tmp_path,
                                                                       calibration_copy):
    out = tmp_path / "scan.parquet"
    first = stewart(["--no-record", "scan", "--limit", "2", "--hold", "1", "--out", str(out)])
    assert first.code == 0
    # the range per axis beside the paper's Table "Workspace Limits", as the report shows it
    assert "paper" in first.stdout and "│ roll_deg " in first.stdout
    assert "-15.500" in first.stdout and "18.600" in first.stdout and "34.000" in first.stdout
    other_seed = stewart(["--no-record", "scan", "--seed", "2", "--hold", "1", "--resume",
                          str(out)])
    assert other_seed.code == 2 and other_seed.stderr.startswith(
        "error: Invalid value for --resume: --seed 2 differs from scan.parquet's seed 0; resume "
        "with --seed 0")
    other_kind = stewart(["--no-record", "collect", "--resume", str(out)])
    assert other_kind.code == 2 and "a raster dataset, not a random one" in other_kind.stderr
    toml = calibration_copy / "platform.toml"
    toml.write_text(toml.read_text().replace("zero_offset_ticks = [512,",
                                             "zero_offset_ticks = [500,"))
    other = stewart(["--calibration", str(calibration_copy), "--no-record", "scan", "--hold",
                     "1", "--resume", str(out)])
    assert other.code == 2 and "collected with calibration" in other.stderr
    twin = stewart(["--seed", "9", "--no-record", "scan", "--hold", "1", "--resume", str(out)])
    assert twin.code == 2 and "this session drives the twin (seed 9" in twin.stderr
    for refused in (other_seed, other_kind, other, twin):  # every resume refusal names --resume
        assert refused.stderr.startswith("error: Invalid value for --resume: ")
    assert len(read_dataset(out)) == 2  # nothing was added by the refused runs


def test_collection_is_recorded_with_a_sample_event_per_pose(tmp_path):
    from stewart_cli.recording import read_recording

    result = stewart(["--runs", str(tmp_path), "collect", "--random", "2", "--hold", "1",
                      "--out", str(tmp_path / "d.parquet"), "--json"])
    assert result.code == 0, result.stderr
    recording = read_recording(next(tmp_path.glob("*.rrd")))
    samples = [e.data for e in recording.events() if e.data.get("event") == "sample"]
    assert len(samples) == 2 and samples[0]["source"] == "random"
    assert recording.meta["dataset"] == str(tmp_path / "d.parquet")
    assert recording.result["stopped_by"] == "done"
    assert recording.result["loop"]["slept"] > 200  # the holds are slept, not ticked
    config = load_platform_config(CALIBRATION)
    assert config.joint_min <= recording.joint_commands().values.min()


@pytest.mark.parametrize("command", [["scan", "--limit", "1"], ["collect", "--random", "1"]])
def test_a_collection_names_its_recording_as_a_move_does(tmp_path, command):
    """Scan and collect recorded every run and never said where: `stewart replay` of one
    meant finding it in `stewart runs` first."""
    args = ["--runs", str(tmp_path), *command, "--hold", "1", "--out",
            str(tmp_path / "d.parquet")]
    as_json = stewart([*args, "--json"])
    assert as_json.code == 0, as_json.stderr
    first = json.loads(as_json.stdout)["recording"]
    (tmp_path / "d.parquet").unlink()
    text = stewart(args)
    assert text.code == 0, text.stderr
    recordings = sorted(str(p) for p in tmp_path.glob("*.rrd"))
    assert recordings[0] == first
    assert f"recording:{recordings[1]}" in "".join(text.stdout.split())  # rich wraps the path
    assert "1 sample (1 new, 1 with a pose)" in text.stdout


def test_the_datasets_wear_is_the_global_wear_hours(tmp_path):
    out = tmp_path / "worn.parquet"
    result = stewart(["--no-record", "--wear-hours", "120", "collect", "--random", "2",
                      "--hold", "0.5", "--out", str(out), "--json"])
    assert result.code == 0, result.stderr
    np.testing.assert_array_equal(read_dataset(out).wear_hours, 120.0)
    local = stewart(["--no-record", "scan", "--limit", "1", "--wear-hours", "120", "--json"])
    assert local.code == 2 and "--wear-hours" in local.stderr  # the global option only


def test_a_buckle_during_a_collection_is_a_sample_not_the_end(tmp_path, config):
    """Struts whose critical load falls below the plate's weight as they extend (all joints at
    270 deg buckle them, the neutral does not): the collection notes the buckles and measures
    every sample, the buckled one included, instead of stopping at the first."""
    from stewart_cli.experiments.collect import CollectionPlan

    sim_config = load_sim_config(CALIBRATION / "sim.toml")
    sim_config = sim_config.model_copy(update={"strut": sim_config.strut.model_copy(update={
        "buckling_load_n": 5.0, "buckling_load_drop_per_rad": 0.19})})
    neutral = config.home_joints()
    commands = np.array([neutral + 0.1, np.full(6, config.joint_max), neutral - 0.1])
    plan = CollectionPlan("random", 0, commands, np.arange(3))
    meta = DatasetMeta(calibration_hash=shipped_hash(), backend="sim", seed=0,
                       twin_hash=None, created=now_iso(), produced_by="test",
                       hold_s=1.0, settle_window_s=0.5, details=plan.details)
    with SimPlatform(config, sim_config, seed=0) as sim:
        result = collect(sim, plan, tmp_path / "c.parquet", meta, VisitTiming(hold_s=1.0))
        assert sim.faults and "buckled" in sim.faults[0]
    assert result.visits.faults_tolerated >= 1
    dataset = read_dataset(tmp_path / "c.parquet")
    assert dataset.sample.tolist() == [0, 1, 2]
    assert np.isfinite(dataset.pose).all()


def resume_hint(result):
    """The command line a collection prints to continue its dataset, as arguments."""
    line = next(line for line in result.stderr.splitlines() if line.startswith("dataset: "))
    hint = line.split("(if interrupted: ", 1)[1].rstrip(")")
    assert hint.startswith("stewart ")
    return shlex.split(hint)[1:]


def test_a_resume_takes_the_files_settings_and_refuses_others(tmp_path):
    """The printed hint continues the dataset as it is; an option that would change what a
    sample means is refused naming the file's value; a larger --limit extends the plan, its
    samples taken with the file's hold, payload and wear."""
    out = tmp_path / "h.parquet"
    first = stewart(["--no-record", "--wear-hours", "100", "scan", "--limit", "2", "--hold", "1",
                     "--payload-kg", "1", "--out", str(out), "--json"])
    assert first.code == 0, first.stderr
    hint = resume_hint(first)
    assert hint == ["--no-record", "--wear-hours", "100", "scan", "--resume", str(out),
                    "--limit", "2"]
    again = stewart([*hint, "--json"])
    assert again.code == 0 and one_json(again)["new_samples"] == 0, again.stderr
    for option, message in (
            (["--hold", "3"], "--hold 3 differs from h.parquet's hold_s 1; resume with --hold 1"),
            (["--payload-kg", "0"], "--payload-kg 0 differs from h.parquet's payload_kg 1; "
             "resume with --payload-kg 1"),
            (["--limit", "1"], "--limit 1 is fewer than the 2 samples h.parquet holds")):
        refused = stewart(["--no-record", "scan", *option, "--resume", str(out)])
        assert refused.code == 2 and f"--resume: {message}" in refused.stderr, refused.stderr
        assert_contract(refused, option)
    worn = stewart(["--no-record", "--wear-hours", "3", "scan", "--resume", str(out)])
    assert worn.code == 2 and "the global --wear-hours 3 differs from h.parquet's wear_hours " \
        "100; resume with --wear-hours 100" in worn.stderr
    assert len(read_dataset(out)) == 2  # nothing was added by the refused runs
    extended = stewart(["--no-record", "scan", "--limit", "3", "--resume", str(out), "--json"])
    assert extended.code == 0 and one_json(extended)["new_samples"] == 1, extended.stderr
    dataset = read_dataset(out)
    assert dataset.sample.tolist() == [0, 1, 2]
    np.testing.assert_array_equal(dataset.payload_kg, 1.0)
    np.testing.assert_array_equal(dataset.wear_hours, 100.0)
    assert dataset.meta.hold_s == 1.0
    assert dataset.meta.details == {"kind": "raster", "seed": 0, "planned": 3, "payload_kg": 1.0,
                                    "wear_hours": 100.0}
    assert resume_hint(extended) == ["--no-record", "scan", "--resume", str(out), "--limit", "3"]


def test_collect_resumes_with_its_settings_and_a_larger_random_extends_the_draw(tmp_path):
    out = tmp_path / "r.parquet"
    first = stewart(["--no-record", "collect", "--random", "2", "--seed", "5", "--hold", "0.5",
                     "--out", str(out)])
    assert first.code == 0, first.stderr
    assert resume_hint(first) == ["--no-record", "collect", "--resume", str(out), "--random", "2"]
    refused = stewart(["--no-record", "collect", "--hold", "3", "--resume", str(out)])
    assert refused.code == 2 and "--hold 3 differs from r.parquet's hold_s 0.5" in refused.stderr
    extended = stewart(["--no-record", "collect", "--random", "3", "--resume", str(out),
                        "--json"])
    assert extended.code == 0 and one_json(extended)["new_samples"] == 1, extended.stderr
    dataset = read_dataset(out)
    expected = np.random.default_rng(5).uniform(0, np.radians(270), (3, 6))
    np.testing.assert_allclose(dataset.commanded, expected, atol=1e-12)
    assert dataset.meta.details["planned"] == 3 and dataset.meta.hold_s == 0.5
    missing = stewart(["--no-record", "collect", "--hold", "1"])
    assert missing.code == 2 and "--random" in missing.stderr


def test_an_existing_out_is_refused_before_anything_moves(tmp_path):
    """A new collection never replaces a dataset silently: it says what the file holds and
    how to continue or replace it; --force replaces it."""
    out = tmp_path / "x.parquet"
    first = stewart(["--no-record", "scan", "--limit", "2", "--hold", "1", "--out", str(out)])
    assert first.code == 0
    # the range per axis beside the paper's Table "Workspace Limits", as the report shows it
    assert "paper" in first.stdout and "│ roll_deg " in first.stdout
    assert "-15.500" in first.stdout and "18.600" in first.stdout and "34.000" in first.stdout
    runs = tmp_path / "runs"
    for args in (["scan", "--limit", "1"], ["collect", "--random", "1"]):
        refused = stewart(["--runs", str(runs), *args, "--hold", "1", "--out", str(out)])
        assert refused.code == 2 and refused.stderr == (
            f"error: Invalid value for --out: {out} exists (2 samples); pass --resume {out} to "
            f"continue it, or --force to replace it (try 'stewart {args[0]} --help')\n")
        assert not runs.exists()  # nothing ran, nothing was recorded
    assert len(read_dataset(out)) == 2
    garbage = tmp_path / "notes.parquet"
    garbage.write_text("not a dataset")
    refused = stewart(["--no-record", "scan", "--limit", "1", "--out", str(garbage)])
    assert refused.code == 2 and "exists and is not a readable pose dataset" in refused.stderr
    assert garbage.read_text() == "not a dataset"
    both = stewart(["--no-record", "scan", "--force", "--resume", str(out)])
    assert both.code == 2 and "--force" in both.stderr
    replaced = stewart(["--no-record", "scan", "--limit", "1", "--hold", "1", "--out", str(out),
                        "--force"])
    assert replaced.code == 0, replaced.stderr
    assert len(read_dataset(out)) == 1


def test_a_resume_that_adds_nothing_counts_the_files_goal_misses(tmp_path, config):
    """The summary is the dataset's: the goal misses of every sample in the file, beside this
    run's."""
    out = tmp_path / "m.parquet"
    first = stewart(["--no-record", "scan", "--limit", "2", "--hold", "1", "--out", str(out)])
    assert first.code == 0
    # the range per axis beside the paper's Table "Workspace Limits", as the report shows it
    assert "paper" in first.stdout and "│ roll_deg " in first.stdout
    assert "-15.500" in first.stdout and "18.600" in first.stdout and "34.000" in first.stdout
    dataset = read_dataset(out)
    measured = dataset.commanded.copy()
    measured[:, 0] += 2 * config.goal_tolerance  # both samples held joint 1 off its goal
    write_dataset(out, dataclasses.replace(dataset, measured=measured))
    result = stewart(["--no-record", "scan", "--resume", str(out), "--json"])
    data = one_json(result)
    assert result.code == 0 and data["new_samples"] == 0, result.stderr
    assert data["goal_misses"] == 2 and data["new_goal_misses"] == 0
    assert data["worst_miss_deg"] == pytest.approx(np.degrees(2 * config.goal_tolerance),
                                                   abs=1e-3)


def test_a_file_that_already_mixes_payloads_is_not_resumed(tmp_path):
    out = tmp_path / "mixed.parquet"
    first = stewart(["--no-record", "scan", "--limit", "2", "--hold", "1", "--out", str(out)])
    assert first.code == 0
    # the range per axis beside the paper's Table "Workspace Limits", as the report shows it
    assert "paper" in first.stdout and "│ roll_deg " in first.stdout
    assert "-15.500" in first.stdout and "18.600" in first.stdout and "34.000" in first.stdout
    dataset = read_dataset(out)
    write_dataset(out, dataclasses.replace(dataset, payload_kg=np.array([0.0, 1.0])))
    result = stewart(["--no-record", "scan", "--resume", str(out), "--limit", "3"])
    assert result.code == 2 and "its samples mix payload_kg 0, 1" in result.stderr
    assert len(read_dataset(out)) == 2


def test_carrying_restores_the_twins_payload_and_wear(config):
    """`stewart shell` keeps its twin: a collection's payload and wear are its own."""
    from stewart_cli.experiments.collect import carrying

    sim_config = load_sim_config(CALIBRATION / "sim.toml")
    with SimPlatform(config, sim_config, seed=0) as sim:
        before = sim.payload_kg, sim.wear_hours
        with carrying(sim, 2.0, 50.0) as (payload, wear):
            assert (payload, wear) == (sim.payload_kg, sim.wear_hours) == (2.0, 50.0)
        assert (sim.payload_kg, sim.wear_hours) == before


def test_an_interrupted_collection_says_what_its_file_holds_and_how_to_continue(
        tmp_path, monkeypatch):
    """The resume line was printed only as the run began (hours before, for a full scan); the
    interruption now says what the file holds and the command that continues it."""
    import signal

    from stewart_cli.experiments import collect as collect_module

    add = collect_module._DatasetFile.add
    calls = {"n": 0}

    def ctrl_c_at_the_third(self, *args, **kwargs):  # noqa: ANN001, ANN002, ANN003, ANN202
        calls["n"] += 1
        if calls["n"] == 3:
            signal.raise_signal(signal.SIGINT)
        return add(self, *args, **kwargs)

    monkeypatch.setattr(collect_module._DatasetFile, "add", ctrl_c_at_the_third)
    out = tmp_path / "r.parquet"
    args = ["--no-record", "collect", "--random", "20", "--hold", "1", "--out", str(out),
            "--json"]
    result = stewart(args)
    assert result.code == 130 and "Traceback" not in result.stderr
    stopped = json.loads(result.stdout)
    assert stopped["status"] == "interrupted"
    assert result.stderr.splitlines()[-1] == "error: interrupted; the platform was halted"
    held = len(read_dataset(out))
    line = f"dataset: {out} holds {held} of 20 planned samples; continue it with: "
    resume = f"stewart --no-record collect --resume {out} --random 20"
    assert line + resume in result.stderr
    # a script reads the same off the JSON (the default --out is a new name it cannot guess)
    assert stopped["dataset"] == str(out) and stopped["resume"] == resume
    calls["n"] = 2  # a --force run stopped at its first sample: the old file is as it was
    forced = stewart([*args[:-1], "--force", "--json"])
    assert forced.code == 130 and len(read_dataset(out)) == held
    assert f"dataset: {out} was not written (no sample was taken)\n" in forced.stderr
    assert "continue it" not in forced.stderr.splitlines()[-2]


def test_an_out_that_cannot_be_written_is_refused_before_anything_moves(tmp_path):
    """It was an internal error at the first save (after 50 samples, or at the end), and the
    samples were lost."""
    a_file = tmp_path / "notes.txt"
    a_file.write_text("not a folder")
    runs = tmp_path / "runs"
    for args in (["scan", "--limit", "1"], ["collect", "--random", "1"]):
        for out in (a_file / "x.parquet", tmp_path):
            refused = stewart(["--runs", str(runs), *args, "--hold", "1", "--out", str(out),
                               "--json"])
            assert_contract(refused, args)
            assert refused.code == 2 and "Invalid value for --out" in refused.stderr
            assert not runs.exists()  # nothing ran, nothing was recorded


def test_a_dataset_that_cannot_be_written_is_one_line_naming_it(tmp_path):
    from stewart_cli.errors import ConfigError

    from learned_data import static_samples

    (tmp_path / "notes.txt").write_text("not a folder")
    path = tmp_path / "notes.txt" / "x.parquet"
    with pytest.raises(ConfigError, match=r"x\.parquet: cannot write the pose dataset"):
        write_dataset(path, static_samples(5, seed=1))


@pytest.mark.parametrize("name", ["x.csv", "x"])
def test_a_dataset_named_other_than_parquet_is_refused_before_it_moves(tmp_path, name):
    """`scan --out x.csv` wrote Parquet under a spreadsheet's name."""
    out = tmp_path / name
    result = stewart(["--runs", str(tmp_path / "runs"), "scan", "--limit", "2", "--out",
                      str(out)])
    assert result.code == 2
    assert f"name it {out.stem}.parquet" in result.stderr and "--out" in result.stderr
    assert not out.exists() and not (tmp_path / "runs").exists()
