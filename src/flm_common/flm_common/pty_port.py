"""A raw pseudo-terminal pair for emulated devices: the emulator holds the master, the client
opens ``path`` like any serial port. Pure (os, tty)."""

from __future__ import annotations

import contextlib
import os
import select
import time
import tty

__all__ = ["RawPty"]


class RawPty:
    """A pseudo-terminal in raw mode: the master side read and written by an emulator, the slave's
    path for the client."""

    def __init__(self) -> None:
        self.master, self._slave = os.openpty()
        tty.setraw(self._slave)
        tty.setraw(self.master)
        # clients (the DYNAMIXEL SDK, pyserial) close and reopen the port, for instance to set
        # the baud rate: keeping the slave open here keeps the master from seeing a hang-up
        self.path = os.ttyname(self._slave)
        self.closed = False

    def read(self, timeout: float) -> bytes:
        """What the client wrote, b"" after ``timeout`` [s]; OSError once closed."""
        ready, _, _ = select.select([self.master], [], [], timeout)
        return os.read(self.master, 4096) if ready else b""

    def write(self, data: bytes) -> None:
        """Write all of ``data`` to the master side."""
        view = memoryview(data)
        while view:
            written = os.write(self.master, view)
            view = view[written:]

    def offer(self, data: bytes, timeout: float) -> int:
        """Write ``data``, waiting at most ``timeout`` [s] for the reader to make room; the bytes
        taken. A streaming device buffers a while for a slow reader, then loses data while
        nobody reads its port, as a USB device does (blocking for ever would stall the device
        and hand the next reader a stale backlog)."""
        view = memoryview(data)
        deadline = time.monotonic() + timeout
        os.set_blocking(self.master, False)
        try:
            while view:
                try:
                    view = view[os.write(self.master, view):]
                    continue
                except BlockingIOError:
                    pass
                left = deadline - time.monotonic()
                if left <= 0 or not select.select([], [self.master], [], left)[1]:
                    break
        finally:
            os.set_blocking(self.master, True)
        return len(data) - len(view)

    def close(self) -> None:
        """Close both ends, as when a USB adapter is pulled: the client gets EIO."""
        self.closed = True
        for fd in (self.master, self._slave):
            with contextlib.suppress(OSError):
                os.close(fd)
