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

ROWS_PER_PIECE = 128             # rows formatted between two looks at the pipe
MAX_BACKLOG = 64 << 20           # bytes read but not yet written, at most


def _read_exact(fd: int, n: int) -> bytes:
    data = b""
    while len(data) < n:
        more = os.read(fd, n - len(data))
        if not more:
            raise EOFError(f"expected {n} bytes of header, got {len(data)}")
        data += more
    return data


class _Pipe:
    """The run's end of the pipe, read without blocking when there is work to do."""

    def __init__(self, fd: int):
        self.fd, self.eof, self.backlog = fd, False, bytearray()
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
                self.backlog += data
            return
        if wait:
            select.select([self.fd], [], [])
        while not self.eof and len(self.backlog) < MAX_BACKLOG:
            try:
                data = os.read(self.fd, 1 << 20)
            except BlockingIOError:
                return
            if not data:
                self.eof = True
                return
            self.backlog += data


def _format(backlog: bytearray, n_columns: int, fmt: str) -> str:
    """Text of the whole rows at the start of ``backlog`` (at most ROWS_PER_PIECE), removed."""
    n = min(len(backlog) // (8 * n_columns), ROWS_PER_PIECE)
    if n == 0:
        return ""
    values = array("d")
    values.frombytes(bytes(backlog[:8 * n_columns * n]))
    del backlog[:8 * n_columns * n]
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
            pipe.drain(wait=len(pipe.backlog) < 8 * len(columns))
            text = _format(pipe.backlog, len(columns), fmt)
            if text:
                f.write(text)
                if len(pipe.backlog) < 8 * len(columns):     # caught up: on disk now
                    f.flush()
            elif pipe.eof:
                break
    return 0 if not pipe.backlog else 3      # a partial row: the run died in mid-write


if __name__ == "__main__":
    sys.exit(main())
