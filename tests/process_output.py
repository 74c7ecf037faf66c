"""A child process's text output read on a thread, so that a test waits for a line with a
deadline that holds even when the child goes silent (a blocking ``readline`` on the pipe would
wait past any deadline, until pytest's own timeout kills the whole test without the output)."""

from __future__ import annotations

import signal
import subprocess
import threading
import time
from typing import IO


class OutputWatcher:
    """Every line of ``stream`` kept as it comes, and waited for by content."""

    def __init__(self, stream: IO[str]) -> None:
        self.lines: list[str] = []
        self.ended = False
        self._changed = threading.Condition()
        self._thread = threading.Thread(target=self._read, args=(stream,), daemon=True)
        self._thread.start()

    def _read(self, stream: IO[str]) -> None:
        for line in stream:
            with self._changed:
                self.lines.append(line)
                self._changed.notify_all()
        with self._changed:
            self.ended = True
            self._changed.notify_all()

    def text(self) -> str:
        with self._changed:
            return "".join(self.lines)

    def seen(self, text: str) -> bool:
        with self._changed:
            return any(text in line for line in self.lines)

    def wait_for(self, text: str, timeout: float) -> str:
        """The first line holding ``text``; an AssertionError with all the output so far if
        none comes within ``timeout`` seconds or the stream ends first."""
        deadline = time.monotonic() + timeout
        with self._changed:
            while True:
                for line in self.lines:
                    if text in line:
                        return line
                left = deadline - time.monotonic()
                if self.ended or left <= 0:
                    why = "the output ended" if self.ended else f"{timeout} s passed"
                    raise AssertionError(f"{text!r} not seen ({why}):\n{''.join(self.lines)}")
                self._changed.wait(left)

    def join(self, timeout: float) -> None:
        self._thread.join(timeout)


class WatchedProcess:
    """A child process whose stderr (and optionally stdout) is watched line by line."""

    def __init__(self, args: list[str], env: dict[str, str] | None = None, **kwargs) -> None:
        self.proc = subprocess.Popen(args, env=env, stdout=subprocess.PIPE,
                                     stderr=subprocess.PIPE, text=True, **kwargs)
        self.out = OutputWatcher(self.proc.stdout)
        self.err = OutputWatcher(self.proc.stderr)

    @property
    def returncode(self) -> int | None:
        return self.proc.returncode

    def poll(self) -> int | None:
        return self.proc.poll()

    def send_signal(self, sig: int) -> None:
        self.proc.send_signal(sig)

    def stop(self, timeout: float = 40.0) -> str:
        """SIGINT (as Ctrl-C), the exit within ``timeout`` (else SIGKILL and an error), and the
        whole stderr."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
        try:
            self.proc.wait(timeout)
        except subprocess.TimeoutExpired as exc:
            self.proc.kill()
            self.proc.wait(10)
            raise AssertionError(
                f"no exit within {timeout} s of SIGINT:\n{self.err.text()}") from exc
        finally:
            self.out.join(10)
            self.err.join(10)
        return self.err.text()
