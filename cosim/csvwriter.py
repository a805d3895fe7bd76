"""The process that writes results.csv beside a run (``cosim.observers.CsvFile`` starts it).

Formatting numbers as text costs about as much as a step of the FMUs themselves (~8.5 µs for a
21-column row here), so a run hands its rows, as raw float64 bytes, to this process, which
formats and writes them on another core while the run goes on. Between two short pieces of
formatting it drains the pipe, so the run never waits on a full pipe unless this process falls
behind by more than ``MAX_BACKLOG`` bytes (then the run waits: memory stays bounded). Rows are
written and flushed as they come: a run that stops, fails or is killed leaves every row it sent
on disk.

Protocol on stdin: an 8-byte little-endian length, a JSON header ``{"path": ..., "columns":
[...]}``, then rows of ``len(columns)`` little-endian float64, until end of file. Every value
is written with 17 significant digits (``%.17g``), so it reads back bit for bit. Standard
library only (started with ``python -I``).
"""

from __future__ import annotations

import csv
import json
import os
import select
import struct
import sys
from array import array
from collections import deque

ROWS_PER_PIECE = 128             # rows formatted between two looks at the pipe
MAX_BACKLOG = 16 << 20           # bytes read but not yet written, at most


def _read_exact(fd: int, n: int) -> bytes:
    data = b""
    while len(data) < n:
        more = os.read(fd, n - len(data))
        if not more:
            raise EOFError(f"expected {n} bytes of header, got {len(data)}")
        data += more
    return data


class _Backlog:
    """Bytes read from the run but not yet formatted: a queue of the chunks as they came (a
    single growing buffer cut from its front kept reallocating: 150 MB for a 64 MiB backlog)."""

    def __init__(self):
        self.chunks: deque[bytes] = deque()
        self.size, self.offset = 0, 0        # bytes held; bytes of chunks[0] already taken

    def add(self, data: bytes) -> None:
        self.chunks.append(data)
        self.size += len(data)

    def take(self, n: int) -> bytes:
        """The next ``n`` bytes (n <= size)."""
        parts = []
        while n:
            chunk = self.chunks[0]
            m = min(n, len(chunk) - self.offset)
            parts.append(chunk[self.offset:self.offset + m])
            self.offset += m
            self.size -= m
            n -= m
            if self.offset == len(chunk):
                self.chunks.popleft()
                self.offset = 0
        return b"".join(parts)


class _Pipe:
    """The run's end of the pipe, read without blocking when there is work to do."""

    def __init__(self, fd: int):
        self.fd, self.eof, self.backlog = fd, False, _Backlog()
        try:
            os.set_blocking(fd, False)
            self.polled = True
        except OSError:          # (Windows pipes) read in blocking pieces instead
            self.polled = False

    def drain(self, wait: bool) -> None:
        """Read what the pipe holds (``wait``: block until something or end of file)."""
        if not self.polled:
            if wait and not self.eof:
                data = os.read(self.fd, 1 << 16)
                self.eof = not data
                self.backlog.add(data)
            return
        if wait:
            select.select([self.fd], [], [])
        while not self.eof and self.backlog.size < MAX_BACKLOG:
            try:
                data = os.read(self.fd, 1 << 20)
            except BlockingIOError:
                return
            if not data:
                self.eof = True
                return
            self.backlog.add(data)


def _format(backlog: _Backlog, n_columns: int, fmt: str) -> str:
    """Text of the next whole rows in ``backlog`` (at most ROWS_PER_PIECE), taken from it."""
    n = min(backlog.size // (8 * n_columns), ROWS_PER_PIECE)
    if n == 0:
        return ""
    values = array("d")
    values.frombytes(backlog.take(8 * n_columns * n))
    if sys.byteorder != "little":
        values.byteswap()
    return (fmt * n) % tuple(values)


def main() -> int:
    fd = sys.stdin.fileno()
    (length,) = struct.unpack("<Q", _read_exact(fd, 8))
    header = json.loads(_read_exact(fd, length))
    columns = header["columns"]
    fmt = ",".join(["%.17g"] * len(columns)) + "\n"
    pipe = _Pipe(fd)
    with open(header["path"], "w", newline="") as f:
        csv.writer(f).writerow(columns)
        f.flush()
        while True:
            pipe.drain(wait=pipe.backlog.size < 8 * len(columns))
            text = _format(pipe.backlog, len(columns), fmt)
            if text:
                f.write(text)
                if pipe.backlog.size < 8 * len(columns):     # caught up: on disk now
                    f.flush()
            elif pipe.eof:
                break
    return 0 if not pipe.backlog.size else 3  # a partial row: the run died in mid-write


if __name__ == "__main__":
    sys.exit(main())
