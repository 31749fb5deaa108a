"""Who may write a run directory, and how a run stops when asked to.

``claim(out, resume, overwrite)`` creates the run directory, takes an exclusive lock on
``out/.lock`` for the life of the process (the OS releases it on any exit, kill -9 included) and
refuses a fresh run into a directory that already holds one. ``TermSignal`` turns SIGTERM (what a
cluster scheduler or ``timeout`` sends) into a request to stop after the current chunk.
"""

from __future__ import annotations

import fcntl
import json
import os
import shutil
import signal
import threading
import time

from mjx_assembly.train.logs import METRICS_FILE, PACKED_METRICS_FILE

LOCK_NAME = ".lock"
SNAPSHOT_DIR = "snapshots"
"""Where a run keeps its actor snapshots (``TrainConfig.snapshot_every``): a run directory itself."""
ONLINE_SNAPSHOT_DIR = "snapshots_online"
"""Where a run trained with a slow actor average also keeps the online actor's snapshots."""
RUN_FILES = ("config.json", METRICS_FILE, PACKED_METRICS_FILE, "checkpoints", "checkpoints.damaged",
             "tensorboard", SNAPSHOT_DIR, ONLINE_SNAPSHOT_DIR)
"""What a train.py run writes into its directory (what ``--overwrite`` removes)."""


class RunDirError(Exception):
    """The run directory cannot be used as asked: one line for the user."""


class RunDirLock:
    """An exclusive ``flock`` on ``directory/.lock``, holding the owner's pid for messages."""

    def __init__(self, directory: str):
        self.path = os.path.join(directory, LOCK_NAME)
        try:
            self._fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as e:
            raise RunDirError(f"--out {directory} is not writable ({e.strerror})") from None
        try:
            fcntl.flock(self._fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            owner = os.pread(self._fd, 64, 0).decode(errors="replace").strip() or "?"
            os.close(self._fd)
            raise RunDirError(f"--out {directory} is in use by another train.py (pid {owner}): "
                              "wait for it to end, or choose another --out") from None
        os.ftruncate(self._fd, 0)
        os.pwrite(self._fd, f"{os.getpid()}\n".encode(), 0)

    def release(self) -> None:
        if self._fd is not None:
            os.close(self._fd)  # closing the descriptor drops the flock
            self._fd = None


def existing_run(directory: str) -> list[str]:
    """The files of a run already in ``directory`` (an empty ``checkpoints/`` does not count)."""
    found = []
    for name in ("config.json", METRICS_FILE, PACKED_METRICS_FILE, "checkpoints"):
        path = os.path.join(directory, name)
        if os.path.isdir(path) and not os.listdir(path):
            continue
        if os.path.exists(path):
            found.append(name)
    return found


def claim(directory: str, resume: bool, overwrite: bool = False) -> RunDirLock:
    """Create and lock ``directory`` for a run; :class:`RunDirError` if that cannot be done.

    A fresh run (not ``resume``) into a directory that holds another run's files is refused:
    it would overwrite that run's config.json and append to its metrics. With ``overwrite`` those
    files are removed instead (after the lock is held, so never under a running writer).
    """
    if os.path.exists(directory) and not os.path.isdir(directory):
        raise RunDirError(f"--out {directory} is a file, not a directory")
    try:
        os.makedirs(directory, exist_ok=True)
    except OSError as e:
        raise RunDirError(f"--out {directory}: cannot create the run directory ({e.strerror})") from None
    lock = RunDirLock(directory)
    found = existing_run(directory)
    if found and not resume:
        if not overwrite:
            lock.release()
            raise RunDirError(f"--out {directory} already holds a run ({', '.join(found)}): pass "
                              "--resume to continue it, --overwrite to start it over, or another --out")
        for name in RUN_FILES:
            path = os.path.join(directory, name)
            if os.path.isdir(path):
                shutil.rmtree(path)
            elif os.path.exists(path):
                os.remove(path)
    return lock


def write_json(path: str, data: dict) -> None:
    """Write ``path`` whole or not at all (a kill mid-write leaves the previous file in place)."""
    tmp = f"{path}.tmp{os.getpid()}"
    with open(tmp, "w") as f:
        json.dump(data, f, indent=2)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def read_stored_config(directory: str) -> dict:
    """``directory/config.json`` of a train.py run (``{"preset", "config"}``), or
    :class:`RunDirError` naming what is wrong with it."""
    path = os.path.join(directory, "config.json")
    if not os.path.exists(path):
        raise RunDirError(f"--resume: no {path}")
    try:
        with open(path) as f:
            stored = json.load(f)
    except (OSError, ValueError) as e:
        raise RunDirError(f"--resume: {path} is unreadable ({e})") from None
    if not isinstance(stored, dict) or not isinstance(stored.get("config"), dict):
        raise RunDirError(f"--resume: {path} has no 'config' object (not a train.py run)")
    return stored


class TermSignal:
    """SIGTERM asks the run to stop after its current chunk; a second SIGTERM exits at once.

    The signal is noticed by a watcher thread reading the interpreter's wakeup pipe, not by the
    Python handler alone: that handler runs only when the main thread returns to the interpreter,
    which it does not do while it waits for a chunk on the device, so a second SIGTERM would wait
    for the chunk as well.

    A second SIGTERM within ``repeat_window`` seconds of the first is the same request: GNU
    ``timeout`` signals the process and then its whole process group, and in a process with
    many threads the kernel can deliver both (1 of 5 trials of ``timeout 2`` on a busy
    multi-threaded process), which would end the run without its last checkpoint.
    """

    EXIT_AT_ONCE = 128 + signal.SIGTERM  # what a process killed by SIGTERM reports

    def __init__(self, prog: str, repeat_window: float = 1.0):
        self.prog = prog
        self.repeat_window = repeat_window
        self._event = threading.Event()
        self._first = 0.0
        self._installed = False

    @property
    def requested(self) -> bool:
        return self._event.is_set()

    def install(self) -> "TermSignal":
        """Take over SIGTERM; ``uninstall`` gives it back. Off the main thread (where Python allows
        no signal handlers) SIGTERM keeps its default action."""
        if threading.current_thread() is not threading.main_thread():
            return self
        read_fd, write_fd = os.pipe()
        os.set_blocking(write_fd, False)
        self._fds = (read_fd, write_fd)
        self._previous_wakeup = signal.set_wakeup_fd(write_fd, warn_on_full_buffer=False)
        self._previous = signal.signal(signal.SIGTERM, lambda signum, frame: None)
        self._installed = True
        threading.Thread(target=self._watch, args=(read_fd,), daemon=True,
                         name="sigterm-watch").start()
        return self

    def uninstall(self) -> None:
        if self._installed:
            # None: the previous handler was not set from Python, i.e. the default action.
            signal.signal(signal.SIGTERM, self._previous if self._previous is not None else signal.SIG_DFL)
            signal.set_wakeup_fd(self._previous_wakeup)
            os.close(self._fds[1])  # the watcher reads end-of-file and ends
            self._installed = False

    def _say(self, text: str) -> None:
        os.write(2, f"{self.prog}: {text}\n".encode())

    def _watch(self, read_fd: int) -> None:
        while True:
            try:
                data = os.read(read_fd, 64)
            except OSError:
                data = b""
            if not data:
                os.close(read_fd)
                return
            for signum in data:  # the wakeup pipe carries every handled signal's number
                if signum != signal.SIGTERM:
                    continue
                if self._event.is_set():
                    if time.monotonic() - self._first < self.repeat_window:
                        continue
                    self._say("second SIGTERM: exiting now, without a checkpoint of this chunk")
                    os._exit(self.EXIT_AT_ONCE)
                self._first = time.monotonic()
                self._event.set()
                self._say("SIGTERM: stopping after this chunk with a checkpoint "
                          "(continue with --resume; a second SIGTERM exits at once)")
