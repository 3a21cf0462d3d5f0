"""`stewart shell`: one Session across lines; scripts from stdin; a real terminal session."""

import contextlib
import fcntl
import json
import os
import pty
import re
import select
import subprocess
import sys
import termios
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from typer.testing import CliRunner

from stewart_cli.cli.context import CliState
from stewart_cli.cli.shell_cmd import command_completer, run_line
from stewart_cli.session import SessionOptions
from stewart_cli.sim.clock import SimClock
from stewart_cli.wording import shell_restart

from clirun import stewart, stewart_process
from conftest import REPO


def test_script_runs_lines_in_one_session_and_prints_json_lines(tmp_path):
    script = "# a comment\nmove --pitch 4 --json\nstatus --json\n\nik --y 3 --json\n"
    result = stewart_process(["--runs", str(tmp_path), "shell"], cwd=REPO, stdin=script)
    assert result.code == 0, result.stderr
    lines = [json.loads(line) for line in result.stdout.splitlines()]
    assert len(lines) == 3
    # the status after the move sees the moved platform: the session stayed open
    assert lines[1]["plate_pose"]["pitch_deg"] > 2.0
    assert "stewart> move --pitch 4 --json" in result.stderr


def test_status_says_what_its_clock_counts(tmp_path):
    """It said "t = 0.009 s": the platform's clock since the session opened it (a move's
    seconds later in the same shell), not a time of day or of the run."""
    result = stewart_process(["--no-record", "shell"], cwd=REPO, stdin="status\nhome\nstatus\n")
    assert result.code == 0, result.stderr
    clocks = [float(c) for c in re.findall(
        r"platform clock (\d+\.\d+) s \(since this session opened it\)", result.stdout)]
    assert len(clocks) == 2 and clocks[1] > clocks[0]


def test_script_stops_at_the_first_failing_command(tmp_path):
    script = "ik --json\nik --x 900 --json\nmove --x 5 --json\n"
    result = stewart_process(["--runs", str(tmp_path), "shell"], cwd=REPO, stdin=script)
    assert result.code == 3
    assert len(result.stdout.splitlines()) == 2  # the failing ik still printed its object
    assert "script stopped at line 2" in result.stderr
    assert not list(tmp_path.glob("*.rrd"))  # the move after the failure never ran


def test_a_usage_error_in_the_shell_points_at_the_shells_own_help():
    """It said "(try 'stewart --help')", which lists the global options a line refuses."""
    result = stewart_process(["--no-record", "shell"], cwd=REPO, stdin="mvoe\n", timeout=60)
    assert result.code == 2 and "(try 'help')" in result.stderr
    result = stewart_process(["--no-record", "shell"], cwd=REPO, stdin="move --q 3\n",
                             timeout=60)
    assert result.code == 2 and "(try 'move --help')" in result.stderr


def test_a_script_refuses_a_watch_it_could_not_stop():
    """`motors status --watch` refreshes until Ctrl-C: in a script it held every later line
    until the shell was killed."""
    result = stewart_process(["--no-record", "shell"], cwd=REPO,
                             stdin="motors status --watch\nstatus\n", timeout=60)
    assert result.code == 2
    assert "use 'motors status' (one read) in scripts" in result.stderr
    assert "script stopped at line 1" in result.stderr


def test_a_script_interrupted_says_so_once(tmp_path, monkeypatch):
    """`stewart shell < script` stopped by Ctrl-C printed 'interrupted; the platform was
    halted' twice: the line's, then the shell's exit 130 taken for a Ctrl-C of its own."""
    def interrupted(*args, **kwargs):  # noqa: ANN002, ANN003, ANN202
        raise KeyboardInterrupt

    monkeypatch.setattr("stewart_cli.kinematics.rigid.RigidKinematics.ik", interrupted)
    result = stewart(["--runs", str(tmp_path), "shell"], stdin="ik --x 3\nik --x 4\n")
    assert result.code == 130
    assert result.stderr.splitlines() == ["stewart> ik --x 3",
                                          "error: interrupted (nothing was moving)",
                                          "error: script stopped at line 1 (exit 130)"]


def test_a_leading_stewart_word_is_dropped_as_pasted_from_the_readme(tmp_path):
    script = "stewart move --pitch 4 --json\nstewart\nstewart --seed 3 status --json\n"
    result = stewart_process(["--runs", str(tmp_path), "shell"], cwd=REPO, stdin=script)
    assert result.code == 2, result.stderr  # the global option is refused as without 'stewart'
    assert json.loads(result.stdout.splitlines()[0])["status"] == "ok"
    assert "No such command 'stewart'" not in result.stderr
    assert f"exit and run 'stewart --runs {tmp_path} --seed 3 shell'" in result.stderr


def test_script_unknown_command_stops_with_usage_error():
    result = stewart_process(["shell"], cwd=REPO, stdin="geometry --json\nfly\n")
    assert result.code == 2 and "No such command" in result.stderr


class Terminal:
    """Reads a pty like a person watching it: ``expect`` consumes output up to and including a
    needle and keeps what came after it for the next ``expect``."""

    def __init__(self, fd: int):
        self.fd = fd
        self.pending = b""

    def expect(self, needle: bytes, timeout: float = 20.0) -> bytes:
        deadline = time.monotonic() + timeout
        while needle not in self.pending:
            remaining = deadline - time.monotonic()
            assert remaining > 0, f"timed out waiting for {needle!r}; got {self.pending[-400:]!r}"
            ready, _, _ = select.select([self.fd], [], [], remaining)
            if ready:
                try:
                    self.pending += os.read(self.fd, 4096)
                except OSError:
                    break
        head, _, self.pending = self.pending.partition(needle)
        return head + needle

    def send(self, keys: bytes) -> None:
        os.write(self.fd, keys)


def wait_for(condition, what: str, timeout: float = 60.0) -> None:  # noqa: ANN001
    """Poll ``condition`` until it holds; fail naming ``what`` after ``timeout`` seconds."""
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.02)


def _controlling_terminal() -> None:
    """Make the pty the child's controlling terminal, as a terminal emulator does, so that
    Ctrl-C typed into it becomes SIGINT."""
    os.setsid()
    fcntl.ioctl(0, termios.TIOCSCTTY, 0)


@contextlib.contextmanager
def stewart_on_terminal(args: list[str], env: dict[str, str]
                        ) -> Iterator[tuple[subprocess.Popen, Terminal]]:
    """``stewart ARGS`` on a pty of its own, as in a terminal emulator; killed if still running
    at the end."""
    master, slave = pty.openpty()
    proc = subprocess.Popen([sys.executable, "-m", "stewart_cli", *args], stdin=slave,
                            stdout=slave, stderr=slave, cwd=REPO, env=env, close_fds=True,
                            preexec_fn=_controlling_terminal)
    os.close(slave)
    try:
        yield proc, Terminal(master)
    finally:
        if proc.poll() is None:
            proc.kill()
        os.close(master)


def test_interactive_shell_on_a_terminal(tmp_path):
    env = {**os.environ, "PROMPT_TOOLKIT_NO_CPR": "1", "HOME": str(tmp_path), "TERM": "xterm"}
    # --realtime: the twin runs at wall-clock speed, so a demo lasts long enough to interrupt
    with stewart_on_terminal(["--realtime", "--runs", str(tmp_path), "shell"], env) as (
            proc, term):
        term.expect(b"stewart>", timeout=90.0)  # start-up on a loaded machine
        term.send(b"ik --x 4 --json\r")
        term.expect(b'"status":"ok"')
        term.expect(b"stewart>")
        term.send(b"geo\t")  # completion of a command name, inserted on the line
        term.expect(b"geometry")
        term.send(b" --json\r")
        term.expect(b'"base_anchors_mm"')
        term.expect(b"stewart>")
        term.send(b"move --x 3\x03")  # Ctrl-C drops the line and keeps the shell
        term.expect(b"stewart>")
        term.send(b"bogus\r")
        term.expect(b"No such command")
        term.expect(b"stewart>")
        term.send(b"demo\r")  # a long run: Ctrl-C cancels it and the shell stays
        wait_for(lambda: list(tmp_path.glob("*_demo.rrd")), "the demo's recording to start")
        term.send(b"\x03")
        term.expect(b"interrupted; the platform was halted", timeout=60.0)
        term.expect(b"stewart>")
        term.send(b"status --json\r")  # the same session still answers
        term.expect(b'"estop":null')
        term.expect(b"stewart>")
        term.send(b"\x04")  # Ctrl-D leaves
        assert proc.wait(timeout=20) == 0
    assert (tmp_path / ".stewart_history").read_text().count("ik --x 4 --json") == 1


def test_a_history_file_that_cannot_be_read_leaves_the_shell_working(tmp_path):
    """~/.stewart_history taken by a folder: prompt-toolkit's traceback and "Press ENTER to
    continue..." at start-up, before the first line."""
    (tmp_path / ".stewart_history").mkdir()
    env = {**os.environ, "PROMPT_TOOLKIT_NO_CPR": "1", "HOME": str(tmp_path), "TERM": "xterm"}
    with stewart_on_terminal(["--no-record", "shell"], env) as (proc, term):
        term.expect(b"stewart>", timeout=90.0)
        term.send(b"ik --x 4 --json\r")
        said = term.expect(b'"status":"ok"')
        assert b"cannot be read (Is a directory)" in said and b"Traceback" not in said
        term.expect(b"stewart>")
        term.send(b"\x04")
        assert proc.wait(timeout=20) == 0


def test_a_history_file_that_cannot_be_written_keeps_the_lines_in_memory(tmp_path):
    from stewart_cli.cli.shell_history import ShellHistory

    history = ShellHistory(str(tmp_path / "gone" / ".stewart_history"))
    history.append_string("move --x 3")  # prompt-toolkit's call on Enter: it raised
    history.append_string("home")
    assert history.get_strings() == ["move --x 3", "home"]
    assert "cannot be written (No such file or directory)" in (history.take_problem() or "")
    assert history.take_problem() is None  # said once


def test_ctrl_c_just_after_enter_cancels_the_line_and_keeps_the_shell(monkeypatch, tmp_path):
    """A Ctrl-C while the shell read the line, before the command's scope began (the first
    line builds the command tree, a tenth of a second), ended the shell with exit 130."""
    from prompt_toolkit.application import create_app_session
    from prompt_toolkit.input import create_pipe_input
    from prompt_toolkit.output import DummyOutput

    from stewart_cli.cli import shell_cmd

    def interrupted(args: list[str]) -> list[str]:
        raise KeyboardInterrupt

    monkeypatch.setattr(shell_cmd, "leading_global_options", interrupted)
    monkeypatch.setattr(shell_cmd, "HISTORY_FILE", tmp_path / ".stewart_history")
    cli = CliState(SessionOptions())
    with create_pipe_input() as keys, create_app_session(input=keys, output=DummyOutput()), \
            CliRunner().isolation() as (_, err, *_):
        keys.send_text("move --x 3\r\x04")  # the line, then Ctrl-D at the next prompt
        assert shell_cmd.interactive(cli) == 0
        assert err.getvalue().decode() == "error: interrupted (nothing was moving)\n"
    cli.close()


def test_sigterm_ends_a_shell_as_an_interruption_at_the_prompt_and_between_lines(tmp_path):
    """SIGTERM killed a command that moved nothing mid-line (exit -15, no JSON line, no
    clean-up), and a shell that caught it as Ctrl-C would have kept running."""
    env = {**os.environ, "PROMPT_TOOLKIT_NO_CPR": "1", "HOME": str(tmp_path), "TERM": "xterm"}
    script = subprocess.Popen([sys.executable, "-m", "stewart_cli", "--no-record", "shell"],
                              stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True, cwd=REPO, env=env)
    assert script.stdin and script.stdout
    script.stdin.write("ik --x 3 --json\n")
    script.stdin.flush()
    assert json.loads(script.stdout.readline())["status"] == "ok"  # inside the shell's command
    script.terminate()  # while it waits for the next line
    _, err = script.communicate(timeout=30)
    assert script.returncode == 130  # (the line, if it was still ending, says it stopped)
    assert "error: interrupted (nothing was moving)\n" in err and "Traceback" not in err
    with stewart_on_terminal(["--no-record", "shell"], env) as (proc, term):
        term.expect(b"stewart>", timeout=90.0)
        proc.terminate()  # at the prompt: the shell ends, not only the line
        assert proc.wait(timeout=20) == 130
        term.expect(b"error: interrupted (nothing was moving)")


def test_the_estop_hint_is_a_command_that_clears_it(tmp_path):
    """Follow the error's own advice: it must name a command that works."""
    script = "estop\nmove --x 5\n"
    stopped = stewart_process(["--no-record", "shell"], cwd=REPO, stdin=script)
    assert stopped.code == 4
    hint = stopped.stderr.split("run '")[1].split("'")[0]
    assert hint == "stewart estop --reset"
    script = f"estop\n{hint.removeprefix('stewart ')}\nmove --x 5 --json\n"
    cleared = stewart_process(["--no-record", "shell"], cwd=REPO, stdin=script)
    assert cleared.code == 0, cleared.stderr


def test_global_options_on_a_line_are_refused_with_how_to_set_them(tmp_path):
    script = "--backend hardware status\n"
    result = stewart_process(["--runs", str(tmp_path), "shell"], cwd=REPO, stdin=script)
    assert result.code == 2
    assert f"run 'stewart --runs {tmp_path} --backend hardware shell'" in result.stderr
    assert "servo bus" not in result.stderr and not result.stdout  # nothing ran on the sim


def test_a_global_option_the_shell_already_has_runs_as_pasted():
    """A bus fault's advice, 'stewart --port /dev/ttyUSB0 estop --reset', typed in the shell
    on that port was refused: exit and start the very same shell again."""
    script = ("status --json\nstewart --no-record --port /dev/ttyUSB0 estop --reset --json\n"
              "stewart --no-record --seed 3 ik --json\n")
    result = stewart_process(["--no-record", "shell"], cwd=REPO, stdin=script)
    assert result.code == 2
    assert [json.loads(line)["status"] for line in result.stdout.splitlines()] == [
        "ok", "ok", "error"]
    assert "script stopped at line 3" in result.stderr  # a seed it does not run with
    assert "exit and run 'stewart --no-record --seed 3 shell'" in result.stderr



def test_the_calibrations_port_and_backend_hold_from_the_first_line():
    """The README's `stewart --port /dev/ttyUSB0 estop --reset`, pasted as a new shell's first
    line (advice printed in another terminal), was refused as a new global option: the port and
    backend the shell runs with, the calibration's, counted only once a line had used them."""
    script = ("stewart --no-record --port /dev/ttyUSB0 estop --reset --json\n"
              "stewart --no-record --backend sim ik --json\n")
    result = stewart(["--no-record", "shell"], stdin=script)
    assert result.code == 0, result.stderr
    assert [json.loads(line)["status"] for line in result.stdout.splitlines()] == ["ok", "ok"]

def test_no_record_given_at_the_start_holds_for_every_line(tmp_path):
    script = "move --x 5 --json\nhome --json\n"
    result = stewart_process(["--no-record", "--runs", str(tmp_path), "shell"], cwd=REPO,
                             stdin=script)
    assert result.code == 0, result.stderr
    assert [json.loads(line)["recording"] for line in result.stdout.splitlines()] == [None, None]
    assert not list(tmp_path.iterdir())


def test_config_check_in_the_shell_reads_the_files_as_they_are_now(calibration_copy):
    cli = CliState(SessionOptions(calibration_dir=calibration_copy))
    with CliRunner().isolation() as (_, err, *_):
        assert run_line(cli, "config check") == 0
        path = calibration_copy / "platform.toml"
        path.write_text(path.read_text().replace("base_radius_mm = 87.5", "base_radius_mm = -1"))
        assert run_line(cli, "config check") == 2
        assert "platform.toml:" in err.getvalue().decode()
    cli.close()


def completions(text: str, runs_dir: Path = Path("runs")) -> list[str]:
    """What Tab offers after ``text`` in a shell whose runs folder is ``runs_dir``, through
    prompt_toolkit's completer API, as the shell's Tab asks."""
    from prompt_toolkit.completion import CompleteEvent
    from prompt_toolkit.document import Document

    completer = command_completer(CliState(SessionOptions(), runs_dir=runs_dir))
    return [c.text for c in completer.get_completions(Document(text), CompleteEvent())]


def test_completion_of_prefixes_and_unused_options():
    assert completions("geo") == ["geometry"]
    assert completions("move --ro") == ["--roll"]
    assert completions("move --x 5 --") == ["--closed-loop", "--help", "--iterations", "--json",
                                            "--pitch", "--roll", "--settle", "--tolerance-deg",
                                            "--tolerance-mm", "--y", "--yaw", "--z"]
    assert completions("motors st") == ["status"]
    assert completions("help mo") == ["motors", "move"]
    assert "shell" not in completions("") and "exit" in completions("")
    assert completions("sim bus --missing 3 --m") == ["--missing"]  # repeatable: still offered
    assert completions("ik --x 3 --json --json") == []  # nothing starts with a used option
    # a group that runs as a command too: its options beside its sub-commands
    assert completions("ik --ro") == ["--roll"] and completions("ik e") == ["eval"]
    assert "--roll" in completions("ik ") and "train" in completions("ik ")
    assert completions("motors --") == []  # a group that only holds sub-commands


def test_completion_never_offers_what_a_line_refuses():
    """`help ` and `stewart ` offered the global options, which a line refuses, before the
    commands; `stewart mo` (a line drops the word) offered nothing."""
    assert completions("help ")[:3] == ["balance", "bode", "calibrate"]
    assert not [word for word in completions("help ") if word.startswith("-")]
    assert completions("stewart mo") == ["motors", "move"]
    assert "--seed" not in completions("stewart ") and "move" in completions("stewart ")
    assert completions("stewart help mo") == ["motors", "move"]
    assert completions("exit ") == [] and completions("move --x ") == []
    assert completions("move --x 3 --j") == ["--json"]


def test_completion_of_a_choice_offers_what_the_command_accepts():
    """`sweep r`, `motors torque ` and `--object ` offered nothing: the choices were checked
    in the command only. Tab offers the tuple the command checks against."""
    from stewart_cli.cli.ball_cmds import ADVANCES, OBJECTS
    from stewart_cli.cli.motors_cmds import TORQUE
    from stewart_cli.cli.sweep_cmd import AXES

    assert completions("sweep r") == ["roll"] and completions("sweep ") == sorted(AXES)
    assert completions("sweep --freqs 1:2:3 p") == ["pitch"]  # after an option and its value
    assert completions("motors torque ") == sorted(TORQUE)
    for line in ("trace --object ", "balance --object ", "gains show --object "):
        assert completions(line) == sorted(OBJECTS), line
    assert completions("trace --advance r") == ["reached"] and sorted(ADVANCES) == [
        "reached", "time"]
    assert "--json" in completions("sweep roll ")  # the value given: the options again
    assert completions("sweep --") == completions("sweep roll --")
    assert completions("bogus r") == [] and completions("help sweep r") == []


def test_completion_of_a_file_offers_the_files_its_reader_takes_and_folders(tmp_path,
                                                                          monkeypatch):
    """`trace `, `bode `, `calibrate camera ` and `replay ` offered their commands' options
    where a file or a run goes."""
    for name in ("letters.toml", "notes.txt", "frame.png", "sweep.csv", "old.rrd",
                 ".hidden.toml", "my letters.toml", "shots/a.JPG", "shots/b.toml"):
        (tmp_path / name).parent.mkdir(exist_ok=True)
        (tmp_path / name).write_text("")
    monkeypatch.chdir(tmp_path)
    assert completions("trace ") == ["letters.toml", "'my letters.toml'", "shots/"]
    assert completions("trace shots/") == ["shots/b.toml"]
    assert completions("trace .") == [".hidden.toml"]
    assert completions("bode ") == ["old.rrd", "shots/", "sweep.csv"]
    assert completions("calibrate camera frame.png s") == ["shots/"]  # images, repeated
    assert completions("calibrate camera shots/") == ["shots/a.JPG"]
    assert completions("perceive f") == completions("calibrate extrinsics f") == ["frame.png"]
    runs = tmp_path / "runs"
    runs.mkdir()
    for name in ("20261225T000000_move.rrd", "20261225T000100_sweep.rrd",
                 "20261225T000100_sweep.view.rrd"):
        (runs / name).write_text("")
    assert completions("replay ", runs) == ["20261225T000000_move.rrd",
                                            "20261225T000100_sweep.rrd", "last"]
    assert completions("replay 20261225T0001", runs) == ["20261225T000100_sweep.rrd"]
    assert completions("report last ", runs)[-1] == "last"
    assert completions("replay ./o", runs) == ["./old.rrd"]  # a path: recordings anywhere
    assert completions("replay ", tmp_path / "letters.toml") == []  # --runs not a folder


class FakeWall:
    """A wall clock that moves only when told to, and counts the waits asked of it."""

    def __init__(self):
        self.t = 100.0
        self.waits: list[float] = []

    def now(self) -> float:
        return self.t

    def wait(self, seconds: float) -> None:
        self.waits.append(seconds)
        self.t += seconds


def test_realtime_clock_does_not_simulate_idle_time_in_a_burst():
    wall = FakeWall()
    advanced: list[float] = []
    clock = SimClock(advanced.append, realtime=True, wall=wall.now, wait=wall.wait)
    for k in range(1, 11):  # a 10 ms control loop keeps pace with the wall clock
        clock.sleep_until(k * 0.01)
    assert wall.waits == pytest.approx([0.01] * 10)
    wall.t += 60.0  # the operator thinks at the prompt for a minute
    wall.waits.clear()
    for k in range(11, 21):
        clock.sleep_until(k * 0.01)
    # the first tick after the pause re-anchors; every later one waits its period again
    assert wall.waits == pytest.approx([0.01] * 9)
    assert advanced[-1] == pytest.approx(0.2) and clock.now() == pytest.approx(0.2)


def test_realtime_clock_keeps_a_small_lag_to_catch_up():
    wall = FakeWall()
    clock = SimClock(lambda t: None, realtime=True, wall=wall.now, wait=wall.wait)
    clock.sleep_until(0.01)
    wall.t += 0.05  # a slow step: 50 ms late, well under the re-anchoring lag
    clock.sleep_until(0.02)
    clock.sleep_until(0.1)
    assert wall.waits == pytest.approx([0.01, 0.04])  # no wait for 0.02; 0.1 is back on time


def test_a_calibration_write_asks_on_a_terminal(calibration_copy, renderer, tmp_path):
    """The before/after table, then the question; 'n' writes nothing, 'y' writes."""
    import cv2
    import numpy as np

    from stewart_cli.geometry import Pose
    from stewart_cli.sim.render import Scene

    image = tmp_path / "frame.png"
    cv2.imwrite(str(image), renderer.render(Scene(Pose.from_mm_deg(z_mm=276.5)),
                                            rng=np.random.default_rng(0)))
    path = calibration_copy / "camera.toml"
    path.write_text(path.read_text().replace("y_mm = -550.0", "y_mm = -500.0"))
    before = path.read_text()
    env = {**os.environ, "PROMPT_TOOLKIT_NO_CPR": "1", "HOME": str(tmp_path), "TERM": "xterm"}
    for answer, written in ((b"n", False), (b"y", True)):
        with stewart_on_terminal(["--calibration", str(calibration_copy), "calibrate",
                                  "extrinsics", str(image)], env) as (proc, term):
            term.expect(b"previous", timeout=90.0)
            term.expect(b"write these values to")
            term.send(answer + b"\r")
            term.expect(b"written to" if written else b"nothing written")
            assert proc.wait(timeout=20) == 0
        assert (path.read_text() != before) is written


def test_gains_set_in_the_shell_are_recorded_with_the_runs_that_use_them(tmp_path):
    """A run after `gains set` used gains its recorded control.toml does not hold: the
    recording says which (or it could not be told from a default-gain run), and `replay`
    shows them."""
    script = "gains set ball.inner.kp 0.03\nmove --x 2 --json\n"
    result = stewart_process(["--runs", str(tmp_path), "shell"], cwd=REPO, stdin=script)
    assert result.code == 0, result.stderr
    recording = json.loads(result.stdout.splitlines()[-1])["recording"]
    replay = stewart_process(["replay", recording, "--json"], cwd=REPO)
    gains = json.loads(replay.stdout)["calibration"]["gains_set"]
    assert gains["ball.inner.kp"]["used"] == 0.03 and gains["ball.inner.kp"]["file"] != 0.03
    shown = " ".join(stewart_process(["replay", recording], cwd=REPO).stdout.split())
    assert "gains set in the session, not in the recorded control.toml: ball.inner.kp 0.03" \
        in shown


def test_help_alone_lists_the_commands_a_line_may_give():
    """`help` printed `stewart --help`: global options and `shell`, which a line refuses."""
    result = stewart_process(["shell"], cwd=REPO, stdin="help\n")
    assert result.code == 0
    lines = result.stdout.splitlines()
    assert lines[0].startswith("Commands ('help COMMAND' for its options)")
    listed = {line.split()[0] for line in lines[1:-1]}
    assert {"move", "trace", "estop", "gains"} <= listed and "shell" not in listed
    assert "--calibration" not in "\n".join(lines[1:-1])  # no global option among commands
    assert "stewart --backend hardware shell" in lines[-1]


def test_a_long_run_shows_its_progress_with_its_unit_on_a_terminal(tmp_path):
    """The bar's count says what it counts: a sweep's platform seconds, not a bare 1/4."""
    env = {**os.environ, "HOME": str(tmp_path), "TERM": "xterm", "COLUMNS": "120"}
    args = ["--realtime", "--no-record", "sweep", "roll", "--freqs", "1:2:2", "--seconds", "2",
            "--gap", "0"]
    with stewart_on_terminal(args, env) as (proc, term):
        term.expect(b"roll sweep", timeout=90.0)
        term.expect(b"platform s")
        term.expect(b"ETA")
        term.expect(b"bandwidth (-3 dB)", timeout=60.0)
        assert proc.wait(timeout=30.0) == 0


def test_advice_to_give_a_global_option_names_the_shell_to_start(tmp_path):
    """In the shell, "check the U2D2 cable or pass --port", "pass a folder for recordings, or
    --no-record" and "or pass --calibration DIR" named options a line refuses; the advice is the
    shell to start, with the options this one was started with (less the one replaced)."""
    result = stewart(["--backend", "hardware", "--port", "/dev/nope", "shell"], stdin="status\n")
    assert result.code == 6
    assert ("check the U2D2 cable or exit and run 'stewart --backend hardware --port PORT "
            "shell'") in result.stderr
    runs = tmp_path / "a-file"
    runs.write_text("")
    result = stewart(["--runs", str(runs), "shell"], stdin="move --x 3\n")
    assert result.code == 2
    assert (f"not a folder for recordings; exit and run 'stewart --runs DIR shell', or exit and "
            f"run 'stewart --runs {runs} --no-record shell'") in result.stderr
    result = stewart(["--calibration", str(tmp_path / "none"), "shell"], stdin="status\n")
    assert result.code == 2
    assert "or exit and run 'stewart --calibration DIR shell'" in result.stderr
    outside = stewart(["--backend", "hardware", "--port", "/dev/nope", "status"])
    assert outside.stderr.endswith("check the U2D2 cable or pass --port PORT before the "
                                   "command\n")


def test_a_shell_to_start_keeps_the_other_options_and_replaces_the_named_one():
    started = [("--seed=2",), ("--record",), ("-v",), ("--camera", "0")]
    assert shell_restart(started, add=[("--seed", "3"), ("--no-record",)], drop=["--camera"]) \
        == "exit and run 'stewart -v --seed 3 --no-record shell'"


def test_a_mistyped_command_in_the_shell_is_offered_only_what_a_line_runs():
    """`shel` and `stats` were offered 'shell', which a line refuses, `hepl` not the shell's
    `help`, and `help --bogus` the global options --runs and --verbose."""
    for line, offered in (("shel", "'help'"), ("hepl", "'help', 'replay'"),
                          ("stats", "'status'"), ("exti", "'exit'"),
                          ("motors stauts", "'status'")):
        result = stewart(["--no-record", "shell"], stdin=f"{line}\n")
        assert result.code == 2
        assert f"'{line.split()[-1]}'. Did you mean {offered}? (try '" in result.stderr
    result = stewart(["--no-record", "shell"], stdin="help --bogus\n")
    assert "error: No such option: --bogus (try 'help')" in result.stderr
    result = stewart(["--no-record", "shell"], stdin="shell --json\n")
    assert result.code == 2 and "already in the shell" in result.stderr
    assert json.loads(result.stdout)["status"] == "error"  # a script reads why, as for any line
    assert "Did you mean 'shell'?" in stewart(["shel"]).stderr  # outside, a command like any


def test_help_json_in_the_shell_lists_the_commands_a_line_may_give():
    """`help --json` was "No such option: --json (Possible options: --version)": a script gets
    what `help` lists, as one JSON object."""
    result = stewart(["--no-record", "shell"], stdin="help --json\nhelp\n")
    assert result.code == 0, result.stderr
    first, *text = result.stdout.splitlines()
    data = json.loads(first)
    names = [command["name"] for command in data["commands"]]
    assert data["status"] == "ok" and names == sorted(names)
    assert names == [line.split()[0] for line in text[1:-1]]  # what `help` lists, in order
    assert "shell" not in names
    move = next(command for command in data["commands"] if command["name"] == "move")
    assert move["help"].startswith("Move the plate to a pose") and "..." not in move["help"]


def test_stewart_help_outside_the_shell_is_the_help_a_new_user_asks_for():
    """`stewart help` was "No such command 'help'. Did you mean 'shell'?", and `stewart help
    move` the same: the shell's word, typed at a terminal as git and pip take it."""
    assert stewart(["help"]).stdout == stewart(["--help"]).stdout
    move = stewart(["help", "motors", "status"])
    assert move.code == 0 and move.stdout == stewart(["motors", "status", "--help"]).stdout
    listed = stewart(["help", "--json"])
    names = [command["name"] for command in json.loads(listed.stdout)["commands"]]
    assert listed.code == 0 and "shell" in names and "move" in names  # every command here
    assert stewart(["help", "nosuch"]).code == 2


def test_a_script_file_runs_as_stdin_does_and_names_its_failing_line(tmp_path):
    """`stewart shell session.txt` was "Got unexpected extra argument(s)": only stdin ran."""
    script = tmp_path / "session.txt"
    script.write_text("# a comment\nik --json\nik --x 900 --json\nik --json\n")
    result = stewart(["--no-record", "shell", str(script)])
    assert result.code == 3
    assert [json.loads(line)["status"] for line in result.stdout.splitlines()] == [
        "ok", "unreachable"]  # the line after the failure never ran
    assert result.stderr.endswith(f"error: script stopped at {script}:3 (exit 3)\n")
    latin = tmp_path / "latin.txt"
    latin.write_bytes("ik --json\n# caf\u00e9\n".encode("latin-1"))
    refused = stewart(["shell", str(latin)])  # where, as a TOML file's is named
    assert (refused.code, refused.stderr) == (2, f"error: {latin}:2: not UTF-8 text: byte 0xe9 "
                                                 "at column 6; save the file as UTF-8 or retype "
                                                 "that character\n")
    missing = stewart(["shell", str(tmp_path / "none.txt")])
    assert (missing.code, missing.stderr) == (2, f"error: {tmp_path / 'none.txt'}: script not "
                                                 "found\n")


def test_a_line_refused_before_it_runs_prints_its_json_object_as_any_failure():
    """A line's global option and an open quote printed only the error line: a script reading
    JSON Lines got nothing for that line, where every other failure prints its object."""
    for line, error in (("--seed 3 status --json", "global options are set when the shell "
                                                   "starts"),
                        ('move --x "3 --json', "cannot parse the line: No closing quotation")):
        result = stewart(["--no-record", "shell"], stdin=f"{line}\n")
        assert result.code == 2
        data = json.loads(result.stdout)
        assert data["status"] == "error" and data["error"].startswith(error)
        assert f"error: {data['error']}\n" in result.stderr


@pytest.mark.parametrize(("start", "advice", "shell"), [
    (["--camera", "0"], "drop --camera, or pass --backend hardware before the command",
     "exit and run 'stewart shell', or exit and run 'stewart --camera 0 --backend hardware "
     "shell'"),
    (["--backend", "hardware", "--realtime"],
     "drop --realtime, or pass --backend sim before the command",
     "exit and run 'stewart --backend hardware shell', or exit and run 'stewart --realtime "
     "--backend sim shell'"),
])
def test_an_error_a_global_option_causes_ends_with_that_option_not_the_commands_help(
        start, advice, shell):
    """`stewart --camera 0 status` on the twin ended "(try 'stewart status --help')", and so
    did a twin flag on the hardware, inside the shell as outside: status's options hold no
    fix. The line ends with the global option to drop or give (the shell to start)."""
    outside = stewart([*start, "status"])
    assert outside.code == 2 and outside.stderr.endswith(f" {advice}\n"), outside.stderr
    inside = stewart([*start, "shell"], stdin="status\n")
    assert inside.code == 2
    assert inside.stderr.splitlines()[1].endswith(f" {shell}"), inside.stderr


def test_a_script_that_ends_with_gains_not_saved_says_so_and_exits_as_before(calibration_copy):
    """`gains set` then `exit` (or the script's end, or a failing line) dropped the gains
    without a word."""
    start = ["--calibration", str(calibration_copy), "--no-record", "shell"]
    path = calibration_copy / "control.toml"
    warning = (f"warning: leaving the shell drops 2 gains set and not saved: ball.inner.kp "
               f"0.03, puck.outer.kp 0.5; 'gains save' writes them to {path}\n")
    result = stewart(start, stdin="gains set ball.inner.kp 0.03\ngains set puck.outer.kp 0.5\n"
                                  "exit\nik --json\n")
    assert result.code == 0 and result.stderr.endswith(warning)
    assert "ik --json" not in result.stderr  # the exit still left at once
    failed = stewart(start, stdin="gains set ball.inner.kp 0.03\nik --x 900\n")
    assert failed.code == 3  # the failing line's code, as without the gains
    assert failed.stderr.endswith("error: script stopped at line 2 (exit 3)\nwarning: leaving "
                                  "the shell drops 1 gain set and not saved: ball.inner.kp "
                                  f"0.03; 'gains save' writes it to {path}\n")
    for lines in ("gains set ball.inner.kp 0.03\ngains set ball.inner.kp 0.0286\n",  # the file's
                  "gains set ball.inner.kp 0.03\ngains save --yes\n"):  # saved
        assert "warning" not in stewart(start, stdin=lines).stderr


def interactive_shell(cli: CliState, keys_typed: str, tmp_path) -> tuple[int, str, str]:  # noqa: ANN001
    """``stewart shell`` on a terminal given ``keys_typed``: its exit code, stdout, stderr."""
    from prompt_toolkit.application import create_app_session
    from prompt_toolkit.input import create_pipe_input
    from prompt_toolkit.output import DummyOutput

    from stewart_cli.cli import shell_cmd

    with pytest.MonkeyPatch.context() as patch, create_pipe_input() as keys, \
            create_app_session(input=keys, output=DummyOutput()), \
            CliRunner().isolation() as (out, err, *_):
        patch.setattr(shell_cmd, "HISTORY_FILE", tmp_path / ".stewart_history")
        keys.send_text(keys_typed)
        code = shell_cmd.interactive(cli)
        return code, out.getvalue().decode(), err.getvalue().decode()


def test_leaving_the_interactive_shell_with_gains_not_saved_asks_once(calibration_copy,
                                                                      tmp_path):
    """Exit, quit or Ctrl-D after `gains set` dropped the gains silently: the first attempt
    warns and the shell stays (a line still runs), the next one leaves."""
    cli = CliState(SessionOptions(calibration_dir=calibration_copy), record=False)
    code, out, err = interactive_shell(cli, "gains set ball.inner.kp 0.03\rexit\r"
                                            "ik --json\r\x04", tmp_path)
    assert code == 0
    assert err.count("warning: leaving the shell drops 1 gain set and not saved: "
                     "ball.inner.kp 0.03; 'gains save' writes it to") == 1
    assert err.rstrip().endswith("; 'exit' or Ctrl-D again leaves without saving")
    assert '"status":"ok"' in out  # the line after the first exit ran: the shell stayed
    cli.close()
    for keys_typed in ("gains set ball.inner.kp 0.03\r\x04\x04",  # Ctrl-D twice
                       "gains set ball.inner.kp 0.03\rgains save --yes\rquit\r\x04"):
        cli = CliState(SessionOptions(calibration_dir=calibration_copy), record=False)
        code, out, err = interactive_shell(cli, keys_typed, tmp_path)
        assert code == 0 and err.count("warning") == (0 if "save" in keys_typed else 1)
        cli.close()


def test_gains_not_saved_are_named_on_leaving_even_with_control_toml_unreadable(
        calibration_copy):
    """An editor mid-change of control.toml must not turn the warning into an error, nor
    silence it: every gain the session set is named."""
    from stewart_cli.cli.gains_cmds import unsaved_warning

    cli = CliState(SessionOptions(calibration_dir=calibration_copy))
    with CliRunner().isolation():
        assert run_line(cli, "gains set ball.inner.kp 0.03") == 0
    path = calibration_copy / "control.toml"
    path.write_text(path.read_text().replace("kp = 0.0286", "kp = oops"))
    assert "drops 1 gain set and not saved: ball.inner.kp 0.03;" in (unsaved_warning(cli) or "")
    cli.close()
