"""Sequential reading of MCAP files, complete or cut short: the one MCAP stream reader of the package.

Part of the algorithmic core: no rclpy. mcap's ``StreamReader`` yields only records whose bytes are all
present and whose CRCs check out, so a file cut mid-way (a killed recorder) gives every record written
before the cut. :mod:`.read` uses it to read unfinished bags, :mod:`.recovery` to rebuild them.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from pathlib import Path
from typing import Any

from mcap.exceptions import EndOfFile
from mcap.records import Footer
from mcap.stream_reader import StreamReader

__all__ = ["MCAP_MAGIC", "is_complete_mcap", "is_mcap", "stream_records"]

#: The 8 bytes an MCAP file starts and ends with.
MCAP_MAGIC = b"\x89MCAP0\r\n"
_FOOTER_AND_MAGIC = 37  # footer record (opcode, length, 3 fields) + closing magic


def is_mcap(path: Path) -> bool:
    """True when the file starts with the MCAP magic."""
    try:
        with path.open("rb") as stream:
            return stream.read(len(MCAP_MAGIC)) == MCAP_MAGIC
    except OSError:
        return False


def is_complete_mcap(path: Path) -> bool:
    """True when the file ends with a footer + magic (the summary was written)."""
    try:
        size = path.stat().st_size
        if size < len(MCAP_MAGIC) + _FOOTER_AND_MAGIC:
            return False
        with path.open("rb") as f:
            if f.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
                return False
            f.seek(-_FOOTER_AND_MAGIC, 2)
            tail = f.read(_FOOTER_AND_MAGIC)
        return tail[-len(MCAP_MAGIC) :] == MCAP_MAGIC and tail[0] == 0x02
    except OSError:
        return False


def stream_records(path: Path, on_record: Callable[[Any], None]) -> str | None:
    """Feed every complete, CRC-checked record of an MCAP file to ``on_record``, in file order.

    Returns ``None`` when the file reads to its footer, else why it stopped early (truncated, a CRC or
    parse error, no footer). Exceptions of ``on_record`` end the stream the same way.
    """
    footer = False
    try:
        with path.open("rb") as stream:
            for record in StreamReader(stream, validate_crcs=True, record_size_limit=1 << 31).records:
                if isinstance(record, Footer):
                    footer = True
                on_record(record)
    except (EndOfFile, EOFError, struct.error):
        return "file ends mid-record (truncated)"
    except Exception as err:  # noqa: BLE001 - corrupt data ends the stream at that point
        return f"{type(err).__name__}: {err}" if str(err) else type(err).__name__
    return None if footer else "no footer (recording not closed)"
