"""`stewart ik train`: repeatable, learns what the rigid model misses, refuses bad data, and the
control path never imports torch."""

import json
import subprocess
import sys

import numpy as np
import pytest

from stewart_cli.analysis.ik_error import axis_errors
from stewart_cli.config import load_platform_config
from stewart_cli.kinematics.registry import load

from clirun import stewart
from conftest import CALIBRATION, REPO
from learned_data import static_samples, twin_reached, write

EPOCHS = "60"


def one_json(result):
    lines = result.stdout.strip().splitlines()
    assert len(lines) == 1, result.stdout + result.stderr
    return json.loads(lines[0])


@pytest.fixture(scope="module")
def dataset_path(tmp_path_factory):
    return write(tmp_path_factory.mktemp("data") / "static.parquet", static_samples(1500, 11))


@pytest.fixture(scope="module")
def trained(tmp_path_factory, dataset_path):
    """The calibration folder after training both kinds on the twin's statics."""
    import shutil

    folder = tmp_path_factory.mktemp("cal") / "calibration"
    shutil.copytree(CALIBRATION, folder)
    results = {kind: stewart(["--calibration", str(folder), "ik", "train", str(dataset_path),
                              "--kind", kind, "--epochs", EPOCHS, "--yes", "--json"])
               for kind in ("learned", "residual")}
    return folder, results


def test_train_prints_the_documented_json_and_writes_the_model(trained):
    folder, results = trained
    for kind, result in results.items():
        data = one_json(result)
        assert result.code == 0, result.stderr
        assert data["status"] == "ok" and data["kind"] == kind
        assert data["model"] == str(folder / f"{kind}_ik.npz")
        assert data["train_s"] > 0 and data["val_mm"] > 0 and data["val_deg"] > 0
        assert data["samples"] == {"train": 1350, "validation": 150}
        assert data["datasets"][0]["samples"] == 1500 and len(data["datasets"][0]["sha256"]) == 16


def test_same_seed_same_file_other_seed_other_file(tmp_path, dataset_path):
    paths = [tmp_path / name for name in ("a.npz", "b.npz", "c.npz")]
    for path, seed in zip(paths, ("3", "3", "4"), strict=True):
        result = stewart(["ik", "train", str(dataset_path), "--epochs", "5", "--seed", seed,
                          "--out", str(path), "--json"])
        assert result.code == 0, result.stderr
    assert paths[0].read_bytes() == paths[1].read_bytes()
    assert paths[0].read_bytes() != paths[2].read_bytes()


@pytest.mark.parametrize("kind", ["learned", "residual"])
def test_trained_model_reaches_held_out_poses_better_than_rigid(trained, kinematics, kind):
    """The paper's protocol on the twin's statics: targets reached from random commands, each
    commanded through the model and through the rigid IK, the reached poses compared."""
    folder, _ = trained
    config = load_platform_config(folder)
    model = load(kind, config, folder)
    targets = twin_reached(np.random.default_rng(99).uniform(0, np.radians(270), (300, 6)))
    batch = model.ik_batch(targets)
    assert batch.ok.mean() > 0.8  # held-out targets are mostly inside the data's region
    targets = targets[batch.ok]
    learned = axis_errors(twin_reached(batch.joints[batch.ok]), targets).mean(axis=0)
    rigid = axis_errors(twin_reached(kinematics.ik_batch(targets).joints), targets).mean(axis=0)
    assert (learned < 0.5 * rigid).all(), (learned, rigid)


def test_validation_errors_in_the_file_match_the_twin(trained):
    """The file's pose errors (through the forward check model) are the twin's own, roughly."""
    folder, results = trained
    data = one_json(results["learned"])
    model = load("learned", load_platform_config(folder), folder)
    held_out = static_samples(300, 12)
    batch = model.ik_batch(held_out.pose)
    errors = axis_errors(twin_reached(batch.joints[batch.ok]), held_out.pose[batch.ok])
    measured_mm = errors[:, :3].mean()
    assert 0.5 * measured_mm < data["val_mm"] < 2.0 * measured_mm


def test_too_few_samples_or_another_calibration_is_refused_and_writes_nothing(
        tmp_path, calibration_copy):
    few = write(tmp_path / "few.parquet", static_samples(120, 13))
    out = tmp_path / "m.npz"
    result = stewart(["ik", "train", str(few), "--out", str(out), "--json"])
    assert result.code == 2 and "120 samples with a measured pose; at least 200" in result.stderr
    assert not out.exists()
    toml = calibration_copy / "platform.toml"
    toml.write_text(toml.read_text().replace("directions = [1, -1,", "directions = [-1, -1,"))
    enough = write(tmp_path / "enough.parquet", static_samples(300, 14))
    shipped = (calibration_copy / "learned_ik.npz").read_bytes()
    result = stewart(["--calibration", str(calibration_copy), "ik", "train", str(enough),
                      "--json"])
    assert result.code == 2 and f"{enough}: collected with calibration" in result.stderr
    assert (calibration_copy / "learned_ik.npz").read_bytes() == shipped  # left as it was
    bad_kind = stewart(["ik", "train", str(enough), "--kind", "clever"])
    assert bad_kind.code == 2 and "choose one of learned, residual" in bad_kind.stderr


def test_a_model_where_a_dataset_goes_and_the_reverse_is_named_as_what_it_is(
        trained, dataset_path):
    """A model passed to ik train or scan --resume, a dataset to ik eval --model or replay:
    one line saying what the file is and what to pass, not the reader's 'magic bytes'."""
    folder, _ = trained
    model = folder / "learned_ik.npz"
    as_dataset = "is a learned IK model (.npz, from stewart ik train), not a pose dataset"
    as_model = "is a pose dataset (.parquet, from stewart scan or stewart collect), not a learned"
    for args, phrase in (
            (["ik", "train", str(model), "--out", str(folder / "x.npz")], as_dataset),
            (["scan", "--resume", str(model)], as_dataset),
            (["ik", "eval", "--model", str(dataset_path)], as_model),
            (["replay", str(dataset_path)], "not a run's recording (.rrd); pass a run")):
        result = stewart(["--calibration", str(folder), *args, "--json"])
        assert result.code == 2, result.stderr
        assert phrase in one_json(result)["error"], result.stderr
        assert "magic bytes" not in result.stderr and len(result.stderr.splitlines()) == 1
    assert not (folder / "x.npz").exists()


def test_an_out_that_cannot_be_written_is_refused_before_training(tmp_path, monkeypatch):
    """It was an internal error (exit 1) once the training had run, which was thrown away."""
    from stewart_cli.kinematics import train as training

    def no_training(*args, **kwargs):  # noqa: ANN002, ANN003, ANN202
        raise AssertionError("trained before checking --out")

    monkeypatch.setattr(training, "train", no_training)
    enough = write(tmp_path / "enough.parquet", static_samples(210, 14))
    (tmp_path / "notes.txt").write_text("not a folder")
    for out, phrase in ((tmp_path, "is a directory"),
                        (tmp_path / "notes.txt" / "m.npz", "is not a folder")):
        result = stewart(["ik", "train", str(enough), "--out", str(out), "--json"])
        assert result.code == 2, result.stderr
        assert "Invalid value for --out" in result.stderr and phrase in result.stderr
        assert one_json(result)["status"] == "error"


def test_replacing_the_calibrations_model_asks_first(tmp_path, calibration_copy, monkeypatch):
    """`ik train` replaced the calibration folder's model, the one every --ik run loads,
    without a word, where the other calibration writes ask."""
    from types import SimpleNamespace

    import typer

    from stewart_cli.cli import confirm
    from stewart_cli.kinematics import train as training

    model = calibration_copy / "learned_ik.npz"
    shipped = model.read_bytes()
    enough = write(tmp_path / "enough.parquet", static_samples(300, 14))
    args = ["--calibration", str(calibration_copy), "ik", "train", str(enough), "--epochs", "3"]
    real_training = training.train

    def no_training(*args, **kwargs):  # noqa: ANN002, ANN003, ANN202
        raise AssertionError("trained before asking")

    monkeypatch.setattr(training, "train", no_training)
    refused = stewart([*args, "--json"])  # no terminal, no --yes: refused before training
    assert refused.code == 2 and f"--yes needed: this rewrites {model}" in refused.stderr
    assert one_json(refused)["status"] == "error" and model.read_bytes() == shipped
    monkeypatch.setattr(training, "train", real_training)
    terminal = SimpleNamespace(stdin=SimpleNamespace(isatty=lambda: True))
    monkeypatch.setattr(confirm, "sys", terminal)  # an operator at a terminal...
    questions = []
    monkeypatch.setattr(typer, "confirm", lambda text, **kw: questions.append(text) or False)
    declined = stewart(args)  # ...who says no
    assert declined.code == 0 and questions == [f"write these values to {model}?"]
    shown = "".join(declined.stdout.split())  # rich wraps long paths
    assert f"replacing{model}" in shown and "│new│" in shown
    assert "nothingwritten" in shown and model.read_bytes() == shipped


def test_a_model_that_cannot_be_written_is_one_line_naming_it(tmp_path, trained):
    from stewart_cli.errors import ConfigError
    from stewart_cli.kinematics.model_file import load_model, save_model

    folder, _ = trained
    model = load_model(folder / "learned_ik.npz")
    (tmp_path / "notes.txt").write_text("not a folder")
    with pytest.raises(ConfigError, match=r"m\.npz: cannot write the model file"):
        save_model(tmp_path / "notes.txt" / "m.npz", model)


def test_learned_ik_on_the_control_path_never_imports_torch(trained):
    folder, _ = trained
    code = (
        "import sys; from pathlib import Path\n"
        "from stewart_cli.session import Session, SessionOptions\n"
        "from stewart_cli.geometry import Pose\n"
        f"s = Session(SessionOptions(calibration_dir=Path({str(folder)!r}), ik='residual'))\n"
        "assert s.kinematics.ik(s.kinematics.home).ok\n"
        "print('torch' in sys.modules)\n")
    result = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True,
                            text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "False"


def test_ik_eval_runs_the_papers_protocol_on_the_twin(trained):
    folder, _ = trained
    result = stewart(["--calibration", str(folder), "--no-record", "ik", "eval", "--poses", "3",
                      "--hold", "1", "--closed-loop", "--json"])
    data = one_json(result)
    assert result.code == 0, result.stderr
    assert data["status"] == "ok" and data["poses"] == 3 and data["model"] == "learned"
    keys = {"x_mm", "y_mm", "z_mm", "roll_deg", "pitch_deg", "yaw_deg"}
    assert set(data["learned"]) == keys and set(data["rigid"]) == keys
    assert set(data["improvement_pct"]) == {"x", "y", "z", "roll", "pitch", "yaw"}
    learned_mm = np.mean([data["learned"][k] for k in ("x_mm", "y_mm", "z_mm")])
    rigid_mm = np.mean([data["rigid"][k] for k in ("x_mm", "y_mm", "z_mm")])
    assert learned_mm < 0.5 * rigid_mm
    loop = data["closed_loop"]
    assert max(loop[k] for k in ("x_mm", "y_mm", "z_mm")) < learned_mm


def test_ik_eval_refuses_a_model_of_another_twin(trained):
    folder, _ = trained
    result = stewart(["--calibration", str(folder), "--seed", "3", "--no-record", "ik", "eval",
                      "--poses", "2"])
    assert result.code == 2 and "trained on the twin (seed 0, parameters " in result.stderr
    assert "this session drives the twin (seed 3" in result.stderr
    assert result.stderr.rstrip().endswith("; pass --seed 0 before the command")
    assert "{" not in result.stderr  # words, not a Python dict


def test_closed_loop_move_reaches_the_tolerance(trained):
    folder, _ = trained
    result = stewart(["--calibration", str(folder), "--no-record", "move", "--x", "15", "--y",
                      "-10", "--roll", "3", "--closed-loop", "--json"])
    data = one_json(result)
    assert result.code == 0, result.stderr
    assert data["converged"] and data["stopped"] == "converged" and data["status"] == "ok"
    final = data["error"]
    assert all(abs(final[k]) <= 0.5 for k in ("x_mm", "y_mm", "z_mm"))
    assert all(abs(final[k]) <= 0.1 for k in ("roll_deg", "pitch_deg", "yaw_deg"))
    first = data["iterations"][0]["error"]
    assert max(abs(first[k]) for k in ("x_mm", "y_mm", "z_mm")) > 2.0  # rigid alone misses
    short = stewart(["--calibration", str(folder), "--no-record", "move", "--x", "15",
                     "--closed-loop", "--iterations", "1", "--tolerance-mm", "0.01", "--json"])
    assert short.code == 0 and one_json(short)["status"] == "did_not_converge"  # not "ok"


def test_closed_loop_without_a_learned_model_says_how_to_get_one(calibration_copy):
    for name in ("learned_ik.npz", "residual_ik.npz"):
        (calibration_copy / name).unlink(missing_ok=True)
    result = stewart(["--calibration", str(calibration_copy), "--no-record", "move", "--x", "5",
                      "--closed-loop"])
    assert result.code == 2 and "stewart ik train" in result.stderr


def test_calibrate_rigid_fits_the_strut_map_and_asks_before_writing(tmp_path, calibration_copy):
    data = write(tmp_path / "d.parquet", static_samples(400, 21))
    toml = calibration_copy / "platform.toml"
    before = toml.read_text()
    refused = stewart(["--calibration", str(calibration_copy), "calibrate", "rigid", str(data)])
    assert refused.code == 2 and "--yes" in refused.stderr and toml.read_text() == before
    result = stewart(["--calibration", str(calibration_copy), "calibrate", "rigid", str(data),
                      "--yes", "--json"])
    info = one_json(result)
    assert result.code == 0 and info["written"]
    errors = info["held_out_length_error_mm"]
    assert errors["after"] < 0.5 * errors["before"]
    config = load_platform_config(calibration_copy)
    assert config.struts.mm_per_deg == pytest.approx(info["mm_per_deg"], abs=1e-5)
    assert "# Strut length, anchor to anchor" in toml.read_text()  # comments kept
    assert "stewart calibrate rigid" in config.meta.produced_by


def test_eval_seed_help_says_what_the_seed_does_in_eval():
    train = " ".join(stewart(["ik", "train", "--help"]).stdout.split())
    evaluate = " ".join(stewart(["ik", "eval", "--help"]).stdout.split())
    assert "the initial weights" in train and "the initial weights" not in evaluate
    assert "Seed of the random joint commands whose reached poses are the targets" in evaluate


def test_an_existing_out_model_is_not_replaced_without_asking(tmp_path, monkeypatch):
    """A second `ik train --out m.npz` overwrote the model trained before without a word,
    where an existing dataset --out is refused and the calibration folder's model asks."""
    from stewart_cli.kinematics import train as training

    enough = write(tmp_path / "enough.parquet", static_samples(210, 14))
    out = tmp_path / "m.npz"
    args = ["ik", "train", str(enough), "--epochs", "2", "--out", str(out), "--json"]
    assert stewart(args).code == 0
    first = out.read_bytes()
    real_training = training.train

    def no_training(*args, **kwargs):  # noqa: ANN002, ANN003, ANN202
        raise AssertionError("trained before asking")

    monkeypatch.setattr(training, "train", no_training)
    refused = stewart([*args, "--seed", "1"])  # no terminal, no --yes
    assert refused.code == 2 and f"this rewrites {out}" in one_json(refused)["error"]
    assert out.read_bytes() == first
    monkeypatch.setattr(training, "train", real_training)
    assert one_json(stewart([*args, "--seed", "1", "--yes"]))["status"] == "ok"
    assert out.read_bytes() != first
