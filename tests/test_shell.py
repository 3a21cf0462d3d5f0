"""`stewart shell`: one Session across lines; scripts from stdin; a real terminal session."""

import json
import os
import pty
import select
import subprocess
import sys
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


def read_until(fd: int, needle: bytes, timeout: float = 20.0) -> bytes:
    buffer = b""
    deadline = time.monotonic() + timeout
    while needle not in buffer:
        remaining = deadline - time.monotonic()
        assert remaining > 0, f"timed out waiting for {needle!r}; got {buffer[-400:]!r}"
        ready, _, _ = select.select([fd], [], [], remaining)
        if ready:
            try:
                buffer += os.read(fd, 4096)
            except OSError:
                break
    return buffer


def test_interactive_shell_on_a_terminal(tmp_path):
    master, slave = pty.openpty()
    env = {**os.environ, "PROMPT_TOOLKIT_NO_CPR": "1", "HOME": str(tmp_path), "TERM": "xterm"}
    proc = subprocess.Popen([sys.executable, "-m", "stewart_cli", "--runs", str(tmp_path),
                             "shell"], stdin=slave, stdout=slave, stderr=slave, cwd=REPO,
                            env=env, close_fds=True)
    os.close(slave)
    try:
        read_until(master, b"stewart>", timeout=90.0)  # start-up on a loaded machine
        os.write(master, b"ik --x 4 --json\r")
        read_until(master, b'"status":"ok"')
        read_until(master, b"stewart>")
        os.write(master, b"geo\t")  # completion of a command name
        read_until(master, b"geometry")
        os.write(master, b"\x03")  # Ctrl-C drops the line and keeps the shell
        read_until(master, b"stewart>")
        os.write(master, b"bogus\r")
        read_until(master, b"No such command")
        read_until(master, b"stewart>")
        os.write(master, b"\x04")  # Ctrl-D leaves
        assert proc.wait(timeout=20) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
        os.close(master)
    assert (tmp_path / ".stewart_history").read_text().count("ik --x 4 --json") == 1
