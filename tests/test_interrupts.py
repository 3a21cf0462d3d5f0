"""Ctrl-C (and SIGTERM) at the awkward moments: once a run has ended, its recording, printed
result and figure complete; repeated signals print no traceback.

Real signals, at chosen moments: a hook calls ``signal.raise_signal`` at the start of the
function named (writing the recording's result, drawing the figure, printing, a stream's
``__del__``), and Python runs the handler there, before the function's first line. So each test
is the reviewer's race, hit every time instead of once in twenty.
"""

from __future__ import annotations

import gc
import json
import signal
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from stewart_cli import interrupts
from stewart_cli.cli.main import INTERRUPTED, INTERRUPTED_FINISHED
from stewart_cli.control.runner import run
from stewart_cli.recording import Recorder, read_recording

from clirun import stewart
from conftest import CALIBRATION
from runner_fakes import FakePlatform, Script

TINY_TRACE = """schema_version = 1
name = "TINY"
object = "ball"
units = "mm"
frame = "plate"
dwell_s = 0.5

[[segments]]
name = "I"
waypoints = [[0.0, 0.0], [0.0, 15.0]]
"""
SWEEP = ["sweep", "roll", "--freqs", "1:2:2", "--seconds", "2", "--gap", "0.2"]


def interrupt_at(monkeypatch: pytest.MonkeyPatch, owner: Any, name: str,
                 times: int | None = None, signum: int = signal.SIGINT) -> list[int]:
    """Make ``owner.name`` receive ``signum`` as it starts (its first ``times`` calls; every
    call if None). Returns the list of call numbers that got one."""
    original = getattr(owner, name)
    sent: list[int] = []

    def interrupted(*args: Any, **kwargs: Any) -> Any:
        if times is None or len(sent) < times:
            sent.append(len(sent) + 1)
            signal.raise_signal(signum)
        return original(*args, **kwargs)

    monkeypatch.setattr(owner, name, interrupted)
    return sent


@pytest.fixture(autouse=True)
def plain_handlers() -> Iterator[None]:
    """Each test starts and must end with Python's own handlers (nothing left installed)."""
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    yield
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL


@pytest.fixture
def platform(config: Any) -> FakePlatform:
    return FakePlatform(config)


# ----------------------------------------------------------------------- the runner (library)
def test_a_signal_while_a_finished_run_is_recorded_waits_until_the_recording_is_complete(
        platform, config, tmp_path, monkeypatch):
    """Bug 1a: the signal landed in close(), and meta/result was never written (truncated).
    Outside a command the signal is raised once the file is complete."""
    interrupt_at(monkeypatch, Recorder, "close")
    path = tmp_path / "done.rrd"
    with pytest.raises(KeyboardInterrupt):
        run(platform, Script(5, joints=config.home_joints()), recorder=Recorder(path, "test"))
    recording = read_recording(path)
    assert not recording.truncated
    assert recording.result["stopped_by"] == "done"
    assert recording.result["result"] == {"steps": 5}
    assert platform.halts == 0  # it had finished: nothing to halt


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_in_a_command_a_signal_after_the_run_is_done_keeps_the_outcome(
        platform, config, tmp_path, monkeypatch, signum):
    interrupt_at(monkeypatch, Recorder, "close", signum=signum)
    path = tmp_path / "done.rrd"
    with interrupts.command() as interrupted:
        outcome = run(platform, Script(5, joints=config.home_joints()),
                      recorder=Recorder(path, "test"))
        assert interrupted()
        assert signal.getsignal(signal.SIGINT) is not signal.default_int_handler  # still waiting
    assert outcome.stopped_by == "done" and outcome.result.summary() == {"steps": 5}
    assert read_recording(path).result["stopped_by"] == "done"


def test_more_signals_while_an_interrupted_run_is_recorded_are_absorbed(
        platform, config, tmp_path, monkeypatch):
    def ctrl_c(tick: Any) -> None:
        signal.raise_signal(signal.SIGINT)

    interrupt_at(monkeypatch, Recorder, "close")
    interrupt_at(monkeypatch, platform, "halt")
    path = tmp_path / "interrupted.rrd"
    with pytest.raises(KeyboardInterrupt):
        run(platform, Script(10, {3: ctrl_c}, joints=config.home_joints()),
            recorder=Recorder(path, "test"))
    assert platform.halts == 1
    result = read_recording(path).result
    assert result["stopped_by"] == "interrupted" and result["result"] == {"steps": 4}


def test_a_signal_noted_after_a_run_keeps_the_commands_next_run_from_starting(
        platform, config, tmp_path, monkeypatch):
    interrupt_at(monkeypatch, Recorder, "close", times=1)
    first, second = Script(3, joints=config.home_joints()), Script(3)
    with interrupts.command(), pytest.raises(KeyboardInterrupt):
        run(platform, first, recorder=Recorder(tmp_path / "first.rrd", "test"))
        run(platform, second, recorder=Recorder(tmp_path / "second.rrd", "test"))
    assert read_recording(tmp_path / "first.rrd").result["stopped_by"] == "done"
    assert second.started_at is None and not (tmp_path / "second.rrd").exists()


def test_ctrl_c_at_a_question_after_a_run_is_the_operators_answer(platform, config):
    with interrupts.command():
        run(platform, Script(1, joints=config.home_joints()))
        with pytest.raises(KeyboardInterrupt), interrupts.operator_prompt():
            signal.raise_signal(signal.SIGINT)
            pytest.fail("the question was not interrupted")
        signal.raise_signal(signal.SIGINT)  # after the question: noted again
        with pytest.raises(KeyboardInterrupt), interrupts.operator_prompt():
            pytest.fail("a Ctrl-C pressed before the question must stop it being asked")


def test_each_line_of_the_shell_starts_with_plain_handlers(platform, config):
    with interrupts.command():  # `stewart shell`
        with interrupts.command() as interrupted:  # one line
            run(platform, Script(1, joints=config.home_joints()))
            signal.raise_signal(signal.SIGINT)
            assert interrupted()
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
        with interrupts.command() as interrupted:  # the next line
            assert not interrupted()


def test_a_recording_whose_close_was_cut_short_is_completed_by_the_next_close(
        platform, config, tmp_path, monkeypatch):
    """Where signals cannot wait (another thread, someone else's SIGINT handler) a close cut
    short is finished by the ``with`` block's own close after the runner's."""
    import rerun as rr

    flush = rr.RecordingStream.flush
    calls = {"n": 0}

    def cut_short_once(self: Any, *args: Any, **kwargs: Any) -> None:
        calls["n"] += 1
        if calls["n"] == 2:  # the first is begin()'s; the second, close()'s
            raise KeyboardInterrupt
        flush(self, *args, **kwargs)

    monkeypatch.setattr(rr.RecordingStream, "flush", cut_short_once)
    path = tmp_path / "cut.rrd"
    with pytest.raises(KeyboardInterrupt), Recorder(path, "test") as recorder:
        run(platform, Script(2, joints=config.home_joints()), recorder=recorder)
    assert read_recording(path).result["stopped_by"] == "done"


# ----------------------------------------------------------------------- the command line
def _cli(tmp_path: Path, *args: str) -> tuple[int, dict[str, Any], str]:
    result = stewart(["--backend", "sim", "--calibration", str(CALIBRATION), "--runs",
                      str(tmp_path / "runs"), *args, "--json"])
    lines = result.stdout.splitlines()
    assert len(lines) == 1, result.stdout + result.stderr
    assert "Traceback" not in result.stderr
    return result.code, json.loads(lines[0]), result.stderr


@pytest.fixture
def tiny_trace(tmp_path: Path) -> Path:
    path = tmp_path / "tiny.toml"
    path.write_text(TINY_TRACE)
    return path


def _hook_plot_trace(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    from stewart_cli.analysis import tracking

    return interrupt_at(monkeypatch, tracking, "plot_trace")


def _hook_close(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    return interrupt_at(monkeypatch, Recorder, "close")


@pytest.mark.parametrize("hook", [_hook_close, _hook_plot_trace],
                         ids=["writing-the-result", "drawing-the-figure"])
def test_ctrl_c_as_a_finished_trace_is_finishing_keeps_its_result_figure_and_recording(
        tmp_path, tiny_trace, monkeypatch, hook: Callable[[pytest.MonkeyPatch], list[int]]):
    """Bugs 1a and 1b: the whole result is printed, the figure drawn, the recording says done;
    then exit 130, for the Ctrl-C was meant."""
    sent = hook(monkeypatch)
    code, data, stderr = _cli(tmp_path, "trace", str(tiny_trace))
    assert sent
    assert code == 130 and stderr == f"error: {INTERRUPTED_FINISHED}\n"
    assert data["status"] == "ok" and data["segments"][0]["waypoints"] == 2
    assert Path(data["figure"]).stat().st_size > 10_000
    recording = read_recording(data["recording"])
    assert recording.result["stopped_by"] == "done"
    summary = recording.result["result"]
    assert summary["completed"] == summary["total"]  # the trial and the levelling


def test_ctrl_c_while_a_finished_sweep_draws_its_figure_keeps_everything(tmp_path,
                                                                          monkeypatch):
    from stewart_cli.cli import analysis_cmds

    sent = interrupt_at(monkeypatch, analysis_cmds, "draw")
    code, data, stderr = _cli(tmp_path, *SWEEP)
    assert sent and code == 130 and stderr == f"error: {INTERRUPTED_FINISHED}\n"
    assert data["status"] == "ok" and data["completed"] == 2
    assert Path(data["figure"]).exists() and data["bode"] is not None
    assert read_recording(data["recording"]).result["stopped_by"] == "done"


def test_ctrl_c_again_while_an_interrupted_trace_prints_its_result_so_far(
        tmp_path, tiny_trace, monkeypatch):
    """The first Ctrl-C stops the trace mid-letter; the second lands as the result so far is
    printed, the third as the recording's stream is let go: all printed, no traceback."""
    import rerun as rr

    from stewart_cli.cli import ball_cmds
    from stewart_cli.experiments.trace import TraceTrial

    calls = {"n": 0}
    update = TraceTrial.update

    def ctrl_c_mid_letter(self: TraceTrial, *args: Any) -> Any:
        calls["n"] += 1
        if calls["n"] == 150:
            signal.raise_signal(signal.SIGINT)
        return update(self, *args)

    monkeypatch.setattr(TraceTrial, "update", ctrl_c_mid_letter)
    printing = interrupt_at(monkeypatch, ball_cmds, "_print_trace")
    letting_go = interrupt_at(monkeypatch, rr.RecordingStream, "__del__")
    unraisable: list[Any] = []
    monkeypatch.setattr(sys, "unraisablehook", unraisable.append)
    code, data, stderr = _cli(tmp_path, "trace", str(tiny_trace))
    gc.collect()
    assert printing and letting_go and not unraisable
    assert code == 130 and stderr == f"error: {INTERRUPTED}\n"
    assert data["status"] == "interrupted"
    assert read_recording(data["recording"]).result["stopped_by"] == "interrupted"


def test_ctrl_c_as_the_recording_stream_is_let_go_prints_no_traceback(tmp_path, monkeypatch):
    """Bug 2: the stream's __del__ (a flush) ran wherever the last reference went, at the
    latest in the interpreter's teardown, and a Ctrl-C there printed 'Exception ignored in
    RecordingStream.__del__'. It is let go when the recording closes, while signals wait."""
    import rerun as rr

    letting_go = interrupt_at(monkeypatch, rr.RecordingStream, "__del__")
    unraisable: list[Any] = []
    monkeypatch.setattr(sys, "unraisablehook", unraisable.append)
    code, data, stderr = _cli(tmp_path, "move", "--x", "5")
    gc.collect()
    assert letting_go and not unraisable
    assert code == 130 and stderr == f"error: {INTERRUPTED_FINISHED}\n"
    assert data["status"] == "ok"
    assert read_recording(data["recording"]).result["stopped_by"] == "done"


def test_ctrl_c_before_the_trace_saw_a_frame_is_an_interruption_not_an_internal_error(
        tmp_path, tiny_trace, monkeypatch):
    """The result so far had a tilt fit (the puck's) of no frames: solving its empty sums
    divided by zero, an internal error (exit 1) instead of the interruption."""
    from stewart_cli.experiments.trace import TraceTrial

    interrupt_at(monkeypatch, TraceTrial, "begin")
    code, data, stderr = _cli(tmp_path, "trace", str(tiny_trace), "--object", "puck")
    # (the puck is slower than the ball the file is for: its 15 mm step is warned first)
    assert code == 130 and stderr.splitlines()[-1] == f"error: {INTERRUPTED}"
    assert "Traceback" not in stderr
    assert data["status"] == "interrupted" and data["tilt_fit"] is None


def test_ctrl_c_in_a_command_that_moves_nothing_does_not_say_the_platform_halted(
        tmp_path, monkeypatch):
    """`ik train` interrupted said 'the platform was halted': nothing had moved, nothing was
    halted."""
    from stewart_cli.kinematics import train

    from learned_data import static_samples, write

    dataset = write(tmp_path / "d.parquet", static_samples(210, seed=1))
    interrupt_at(monkeypatch, train, "train")
    code, data, stderr = _cli(tmp_path, "ik", "train", str(dataset), "--out",
                              str(tmp_path / "m.npz"))
    idle = "interrupted (nothing was moving)"
    assert code == 130 and stderr == f"error: {idle}\n"
    # "interrupted", as a sweep or a trace stopped by Ctrl-C says in its result
    assert data == {"status": "interrupted", "error": idle}
    assert not (tmp_path / "m.npz").exists()
