"""State every process that drives one platform must share: the e-stop latch and the port owner.

Each `stewart` command is its own process, and an operator's second terminal is another one, so
neither an e-stop nor "this port is busy" can live in memory. Both live as small files in one
state folder (``$STEWART_STATE_DIR``, else ``$XDG_STATE_HOME/stewart``, else
``~/.local/state/stewart``), named after the platform they belong to: the real platform by its
serial port (resolved, so a ``/dev/serial/by-id`` link and ``/dev/ttyUSB0`` are one platform),
the twin by its calibration folder. The latch survives a reboot on purpose: only
``stewart estop --reset`` clears it.

- :class:`FileLatch` is the e-stop: present means latched. Checking it is one ``stat`` (about a
  microsecond), so a control loop checks it every tick.
- :class:`PortLock` is an advisory ``flock`` held while a process drives the bus; the kernel
  drops it when the process dies, so a crashed run never leaves the port locked. The e-stop's
  torque-off broadcast alone bypasses it.
"""

from __future__ import annotations

import datetime as dt
import fcntl
import hashlib
import json
import os
import re
import sys
import threading
from pathlib import Path
from typing import Protocol

from stewart_cli.errors import BackendError, EStopError, PortInUseError

STATE_DIR_ENV = "STEWART_STATE_DIR"


def state_dir() -> Path:
    if explicit := os.environ.get(STATE_DIR_ENV):
        return Path(explicit)
    base = os.environ.get("XDG_STATE_HOME") or Path.home() / ".local" / "state"
    return Path(base) / "stewart"


def port_key(port: str) -> str:
    """A file-name-safe identity of a serial port: its resolved path."""
    resolved = os.path.realpath(port)
    return "port" + re.sub(r"[^A-Za-z0-9._-]+", "_", resolved)


def sim_key(calibration_dir: Path) -> str:
    """The twin's identity: its calibration folder (two folders are two platforms)."""
    digest = hashlib.sha1(str(calibration_dir.resolve()).encode()).hexdigest()[:12]
    return f"sim_{digest}"


def command_line() -> str:
    return " ".join(["stewart", *sys.argv[1:]]) if sys.argv else "stewart"


RESET_COMMAND = "stewart estop --reset"


class EStopLatch(Protocol):
    """Where a platform keeps its e-stop: set means every motion is refused until cleared;
    ``reset_command`` is the command line that clears it, for the refusal to name."""

    reset_command: str

    def reason(self) -> str | None: ...

    def set(self, reason: str) -> None: ...

    def clear(self) -> None: ...


def require_clear(latch: EStopLatch) -> None:
    """Raise EStopError, naming who latched it and how to clear it, if ``latch`` is set: the one
    refusal every motion (the Platform, the runner, `motors torque on`) gives."""
    if (reason := latch.reason()) is not None:
        raise EStopError(f"emergency stop latched: {reason}; run '{latch.reset_command}' once "
                         "the platform is safe")


class MemoryLatch:
    """A latch for one process only: a platform built outside a Session (tests, scripts)."""

    reset_command = RESET_COMMAND

    def __init__(self) -> None:
        self._reason: str | None = None
        self._lock = threading.Lock()

    def reason(self) -> str | None:
        return self._reason

    def set(self, reason: str) -> None:
        with self._lock:
            if self._reason is None:
                self._reason = reason

    def clear(self) -> None:
        with self._lock:
            self._reason = None


class FileLatch:
    """The e-stop latch of one platform, shared by every process on this machine."""

    def __init__(self, key: str, folder: Path | None = None, reset_command: str = RESET_COMMAND):
        """``reset_command`` names the platform as the user must to clear this latch: a bus
        on another port than the calibration's, a twin of another calibration folder (a bare
        `estop --reset` clears the default ones and leaves this one latched)."""
        self.reset_command = reset_command
        self.path = (folder or state_dir()) / f"estop-{key}.json"
        self._where = str(self.path)
        self._lock = threading.Lock()
        self._seen: tuple[tuple[int, int, int], str] | None = None  # (inode, mtime, size), reason

    def reason(self) -> str | None:
        """One ``stat`` while the latch is clear (a control loop asks every tick); the file is
        read only when it is there and differs from the one read last (inode, mtime, size).
        A file replaced within one timestamp tick by one of the same inode and size keeps the
        old reason text: the latch itself is never missed."""
        try:
            stat = os.stat(self._where)
        except FileNotFoundError:
            return None
        except OSError as exc:
            return f"latch file {self.path} unreadable ({exc.strerror})"
        identity = (stat.st_ino, stat.st_mtime_ns, stat.st_size)
        if self._seen is not None and self._seen[0] == identity:
            return self._seen[1]
        reason = self._read()
        if reason is not None:
            self._seen = (identity, reason)
        return reason

    def _read(self) -> str | None:
        try:
            text = self.path.read_text(encoding="utf-8")
        except FileNotFoundError:
            return None
        except OSError as exc:  # unreadable: latched, and the reason says why
            return f"latch file {self.path} unreadable ({exc.strerror})"
        try:
            record = json.loads(text)
            return f"{record['reason']} (pid {record['pid']}, {record['time']})"
        except (ValueError, KeyError, TypeError):
            return f"latch file {self.path} present"  # half-written or edited: still latched

    def set(self, reason: str) -> None:
        """Latch (keeps the first reason). Raises BackendError if the latch cannot be written:
        an e-stop that other processes cannot see must not pass for one that they can."""
        with self._lock:
            if self.path.exists():
                return
            record = {"reason": reason, "command": command_line(), "pid": os.getpid(),
                      "time": dt.datetime.now().isoformat(timespec="seconds")}
            try:
                self.path.parent.mkdir(parents=True, exist_ok=True)
                tmp = self.path.with_suffix(f".{os.getpid()}.tmp")
                tmp.write_text(json.dumps(record), encoding="utf-8")
                tmp.replace(self.path)
            except OSError as exc:
                raise BackendError(
                    f"cannot write the e-stop latch {self.path}: {exc.strerror}; set "
                    f"{STATE_DIR_ENV} to a writable folder (the servos were stopped)") from None

    def clear(self) -> None:
        with self._lock:
            self.path.unlink(missing_ok=True)


class PortLock:
    """Exclusive ownership of a serial port among `stewart` processes (advisory flock)."""

    def __init__(self, port: str, folder: Path | None = None):
        self.port = port
        self.path = (folder or state_dir()) / f"{port_key(port)}.lock"
        self._fd: int | None = None

    def acquire(self) -> None:
        """Take the port, or raise BackendError naming the process that holds it."""
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:
            raise BackendError(f"cannot create the port lock {self.path}: {exc.strerror}; set "
                               f"{STATE_DIR_ENV} to a writable folder") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _read_holder(fd)
            os.close(fd)
            raise PortInUseError(
                f"servo bus {self.port} is in use by {holder}; stop that command first "
                "(`stewart estop` works from any terminal)") from None
        os.ftruncate(fd, 0)
        os.write(fd, json.dumps({"pid": os.getpid(), "command": command_line(),
                                 "since": dt.datetime.now().isoformat(timespec="seconds")}
                                ).encode())
        self._fd = fd

    def release(self) -> None:
        if self._fd is not None:
            fd, self._fd = self._fd, None
            os.close(fd)  # closing the descriptor releases the flock


def _read_holder(fd: int) -> str:
    try:
        record = json.loads(os.pread(fd, 4096, 0).decode())
        return f"pid {record['pid']} ({record['command']}, since {record['since']})"
    except (OSError, ValueError, KeyError, TypeError, UnicodeDecodeError):
        return "another process"
