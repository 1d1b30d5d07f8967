"""Telling a record's format from its file name or its first bytes."""

from __future__ import annotations

import os
import re

from ..errors import RecordError

SUPPORTED_FORMATS = ("csv", "npy", "wav", "f32le", "json", "uff", "tdms", "hdf5", "mat", "mdf")
"""Record formats :func:`model.io.records.read_record` reads."""

#: File-name extensions that name a format (lower case, with the dot).
EXTENSIONS = {
    ".csv": "csv",
    ".txt": "csv",
    ".tsv": "csv",
    ".npy": "npy",
    ".wav": "wav",
    ".wave": "wav",
    ".f32": "f32le",
    ".f32le": "f32le",
    ".json": "json",
    ".uff": "uff",
    ".unv": "uff",
    ".uf": "uff",
    ".tdms": "tdms",
    ".h5": "hdf5",
    ".hdf5": "hdf5",
    ".hdf": "hdf5",
    ".mat": "mat",
    ".mf4": "mdf",
    ".mdf": "mdf",
}


SNIFF_BYTES = 65536
UFF_LEAD = re.compile(rb"\A(?:[ \t]*\r?\n)*    -1[ \t]*\r?\n {0,5}\d{1,6}")


def looks_like_text(head: bytes) -> str | None:
    """The decoded head of ``data`` if it reads as UTF-8 text, else None."""
    if b"\x00" in head:
        return None
    try:
        text = head.decode("utf-8")
    except UnicodeDecodeError as exc:
        if exc.start < len(head) - 3:  # not just a character cut at the end
            return None
        text = head[: exc.start].decode("utf-8")
    text = text.lstrip("\ufeff")
    if not text.strip():
        return None
    printable = sum(ch.isprintable() or ch in "\r\n\t" for ch in text)
    return text if printable >= 0.99 * len(text) else None


def sniff(data: bytes) -> str | None:
    """The format the content looks like, or None."""
    head = data[:SNIFF_BYTES]
    if head.startswith(b"\x93NUMPY"):
        return "npy"
    if head[:4] in (b"RIFF", b"RIFX", b"RF64") and head[8:12] == b"WAVE":
        return "wav"
    if head.startswith(b"TDSm"):
        return "tdms"
    if head.startswith(b"\x89HDF\r\n\x1a\n"):
        return "hdf5"
    if head.startswith((b"MATLAB 5.0 MAT-file", b"MATLAB 7.3 MAT-file")):
        return "mat"
    if head.startswith(b"MDF     "):
        return "mdf"
    if UFF_LEAD.match(head):
        return "uff"
    text = looks_like_text(head)
    if text is None:
        return None
    first = text.lstrip()[:1]
    if first in ("{", "["):
        return "json"
    if any(ch.isdigit() for ch in text):
        return "csv"
    return None


def detect_format(data: bytes, filename: str | None = None) -> str:
    """Tell the format of a record from its file name, else its content.

    Parameters
    ----------
    data : bytes
        The raw record.
    filename : str, optional
        Its name; a known extension (see :data:`EXTENSIONS`) decides the
        format without looking at the content.

    Returns
    -------
    str
        One of :data:`SUPPORTED_FORMATS`.

    Raises
    ------
    RecordError
        Field ``"format"`` when neither the name nor the content tells.

    Notes
    -----
    Content sniffing recognises the npy magic ``b"\\x93NUMPY"``, RIFF/WAVE,
    the TDMS lead-in ``b"TDSm"``, a universal-file ``"    -1"`` line followed
    by a dataset number, JSON starting with ``{`` (or ``[``) and other UTF-8
    text with digits as csv. Raw float32 has no signature: pass
    ``format="f32le"``.
    """
    if filename:
        ext = os.path.splitext(str(filename))[1].lower()
        if ext in EXTENSIONS:
            return EXTENSIONS[ext]
    fmt = sniff(bytes(data[:SNIFF_BYTES]))
    if fmt is not None:
        return fmt
    named = f"{filename!r}" if filename else "the record (no file name)"
    raise RecordError(
        "format",
        f"cannot tell the format of {named} from its name or content; pass "
        f"format= one of {', '.join(SUPPORTED_FORMATS)} (for raw little-endian "
        f"float32 samples without a header pass format=f32le)",
    )
