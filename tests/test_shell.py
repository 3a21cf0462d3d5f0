"""`stewart shell`: one Session across lines; scripts from stdin; a real terminal session."""

import fcntl
import json
import os
import pty
import select
import subprocess
import sys
import termios
import time

from clirun import stewart_process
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


def test_script_stops_at_the_first_failing_command(tmp_path):
    script = "ik --json\nik --x 900 --json\nmove --x 5 --json\n"
    result = stewart_process(["--runs", str(tmp_path), "shell"], cwd=REPO, stdin=script)
    assert result.code == 3
    assert len(result.stdout.splitlines()) == 2  # the failing ik still printed its object
    assert "script stopped at line 2" in result.stderr
    assert not list(tmp_path.glob("*.rrd"))  # the move after the failure never ran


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


def _controlling_terminal() -> None:
    """Make the pty the child's controlling terminal, as a terminal emulator does, so that
    Ctrl-C typed into it becomes SIGINT."""
    os.setsid()
    fcntl.ioctl(0, termios.TIOCSCTTY, 0)


def test_interactive_shell_on_a_terminal(tmp_path):
    master, slave = pty.openpty()
    env = {**os.environ, "PROMPT_TOOLKIT_NO_CPR": "1", "HOME": str(tmp_path), "TERM": "xterm"}
    # --realtime: the twin runs at wall-clock speed, so a demo lasts long enough to interrupt
    proc = subprocess.Popen([sys.executable, "-m", "stewart_cli", "--realtime", "--runs",
                             str(tmp_path), "shell"], stdin=slave, stdout=slave,
                            stderr=slave, cwd=REPO, env=env, close_fds=True,
                            preexec_fn=_controlling_terminal)
    os.close(slave)
    term = Terminal(master)
    try:
        term.expect(b"stewart>", timeout=90.0)  # start-up on a loaded machine
        term.send(b"ik --x 4 --json\r")
        term.expect(b'"status":"ok"')
        term.expect(b"stewart>")
        term.send(b"geo\t")  # completion of a command name
        term.expect(b"geometry")
        term.send(b"\x03")  # Ctrl-C drops the line and keeps the shell
        term.expect(b"stewart>")
        term.send(b"bogus\r")
        term.expect(b"No such command")
        term.expect(b"stewart>")
        term.send(b"demo\r")  # a long run: Ctrl-C cancels it and the shell stays
        time.sleep(1.5)
        term.send(b"\x03")
        term.expect(b"interrupted; the platform was halted", timeout=60.0)
        term.expect(b"stewart>")
        term.send(b"status --json\r")  # the same session still answers
        term.expect(b'"estop":null')
        term.expect(b"stewart>")
        term.send(b"\x04")  # Ctrl-D leaves
        assert proc.wait(timeout=20) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
        os.close(master)
    assert (tmp_path / ".stewart_history").read_text().count("ik --x 4 --json") == 1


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
