"""An MCAP output that any reader can open at every moment, even after the process is killed.

A standard MCAP reader looks for the footer at the end of the file first; a file cut short by a
crash has none, and the ``mcap`` library's readers then fail or read nothing. This stream holds
what the writer produces until the recorder commits (after each tick), then writes it together
with a provisional end of file — a ``DataEnd`` and a ``Footer`` that announce no summary, and
the closing magic — in one ``pwrite`` at the end of the data so far. The next commit writes over
that provisional end. On disk the file is therefore always a complete, summary-less MCAP file
that ends after the last committed tick; readers scan it from the start. ``finish`` writes the
writer's real summary and footer in place of the provisional end.

One ``pwrite`` of a regular file is not cut short by a signal, so a SIGKILL leaves the file as it
was after the last commit (a power cut may still tear it: ``staxbt.debug --recover`` reads
such a file and writes a complete, indexed copy).
"""

from __future__ import annotations

import os
from pathlib import Path

from mcap.data_stream import RecordBuilder
from mcap.records import DataEnd, Footer
from mcap.writer import MCAP0_MAGIC


def _provisional_end() -> bytes:
    builder = RecordBuilder()
    DataEnd(data_section_crc=0).write(builder)
    Footer(summary_start=0, summary_offset_start=0, summary_crc=0).write(builder)
    return builder.end() + MCAP0_MAGIC


class CommittedFile:
    """A write-only byte stream for ``mcap.writer.Writer``, committed explicitly."""

    def __init__(self, path: str | Path) -> None:
        self._fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        self._committed = 0  # bytes of the file that hold committed data
        self._pending = bytearray()
        self._end = _provisional_end()

    # --- what the mcap writer calls ---------------------------------------------------------

    def write(self, data: bytes) -> int:
        self._pending += data
        return len(data)

    def tell(self) -> int:
        return self._committed + len(self._pending)

    def flush(self) -> None:
        """The writer's flush: nothing reaches the disk before :meth:`commit`."""

    # --- what the recorder calls ------------------------------------------------------------

    def commit(self) -> None:
        """Write what is pending and a provisional end after it, in one write."""
        self._write_at_end(bytes(self._pending) + self._end)
        self._committed += len(self._pending)
        self._pending.clear()

    def close(self) -> None:
        """Write what is pending (the writer's real summary and footer) and close the file."""
        if self._fd < 0:
            return
        data = bytes(self._pending)
        self._write_at_end(data)
        os.ftruncate(self._fd, self._committed + len(data))
        os.close(self._fd)
        self._fd = -1

    def _write_at_end(self, data: bytes) -> None:
        view = memoryview(data)
        offset = self._committed
        while view:  # a regular file takes it in one go; loop for the rare short write
            written = os.pwrite(self._fd, view, offset)
            view, offset = view[written:], offset + written
