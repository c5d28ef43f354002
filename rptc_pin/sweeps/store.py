"""A sweep's files and resuming it.

``DIR/sweep_meta.json`` (the header: what the samples depend on, with its ``fingerprint``) is
written first; ``DIR/sweep_samples.jsonl`` gets one line per finished sample, fsync'ed as its
chunk completes, each carrying the fingerprint too. A rerun with the same settings and folder
keeps the records of this fingerprint and runs the others; a header or a record of another
sweep, or a file that is not one of ours, is refused in one line.
"""

from __future__ import annotations

import contextlib
import json
import os
from pathlib import Path
from typing import IO, Any

from ..errors import ResultError
from ..scenario.outdir import atomic_write, is_empty, write_json
from ..util.jsonutil import finite_json, json_default

__all__ = [
    "FORMAT",
    "HIST_FILE",
    "META_FILE",
    "RESULT_FILE",
    "SAMPLES_FILE",
    "SCATTER_FILE",
    "append_record",
    "append_records",
    "check_header",
    "count_records",
    "load_records",
]

#: Format version of sweep_meta.json / sweep_samples.jsonl.
FORMAT = 2

META_FILE = "sweep_meta.json"
SAMPLES_FILE = "sweep_samples.jsonl"
RESULT_FILE = "sweep.json"
HIST_FILE = "sweep_settling_hist.png"
SCATTER_FILE = "sweep_settling_vs_error.png"

#: Header keys that must match for a sweep to be resumed, in the order they are reported.
_SAME = (
    "format",
    "run",
    "robot",
    "seed",
    "duration",
    "velocity_box",
    "q_box",
    "random_plants",
    "config_digest",
    "fingerprint",
)


def check_header(out_dir: Path, header: dict[str, Any]) -> None:
    """Write DIR/sweep_meta.json, or check that the sweep already there has the same settings.

    Raises:
        ResultError: the folder holds other results, an unreadable header, or a sweep with other
            settings.
    """
    meta_path = out_dir / META_FILE
    if not meta_path.exists():
        if not is_empty(out_dir):
            raise ResultError(f"'{out_dir}' already holds other results (no {META_FILE}); choose another --out")
        out_dir.mkdir(parents=True, exist_ok=True)
        write_json(meta_path, header)
        return
    try:
        old = json.loads(meta_path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise ResultError(f"'{meta_path}' is not a sweep header: {' '.join(str(exc).split())}") from None
    if not isinstance(old, dict):
        raise ResultError(f"'{meta_path}' is not a sweep header (a JSON {type(old).__name__}, not an object)")
    for key in _SAME:
        if old.get(key) == finite_json(header[key]):  # as written: strict JSON, non-finite as null
            continue
        if key == "config_digest":
            raise ResultError(
                f"'{out_dir}' holds a sweep of another version of config {old.get('config')!r}; "
                "rerun with the same config to resume, or choose another --out"
            )
        raise ResultError(
            f"'{out_dir}' holds a sweep with {key} = {old.get(key)!r}, this one has {header[key]!r}; "
            "rerun with the same settings to resume, or choose another --out"
        )


def _check_record(rec: Any, path: Path, lineno: int, samples_fp: str) -> int:
    """The index of a parsed record line, checked; a foreign or broken record is refused."""
    where = f"'{path}' line {lineno}"
    if not isinstance(rec, dict):
        raise ResultError(f"{where} is not a sweep record (a JSON {type(rec).__name__}); remove the file to restart")
    for key in ("index", "fingerprint", "q0", "v0", "settling_time", "diverged"):
        if key not in rec:
            raise ResultError(f"{where}: the record has no {key!r}; the file was not written by this sweep")
    i = rec["index"]
    if isinstance(i, bool) or not isinstance(i, int) or i < 0:
        raise ResultError(f"{where}: index must be an integer ≥ 0, got {i!r}")
    if rec["fingerprint"] != samples_fp:
        raise ResultError(
            f"{where}: sample {i} belongs to another sweep (fingerprint {rec['fingerprint']!r}, this one "
            f"{samples_fp!r}); choose another --out"
        )
    return i


def load_records(path: Path, fingerprint: str) -> dict[int, dict[str, Any]]:
    """The records already written, by sample index, checked against ``fingerprint``.

    A torn last line (a crash mid-write) is dropped and the file rewritten without it, so new
    lines are never glued to half a record. Every other line must be a record of this sweep.

    Raises:
        ResultError: a line is not JSON (but the last), not a record, or of another sweep.
    """
    if not path.exists():
        return {}
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ResultError(f"cannot read '{path}': {' '.join(str(exc).split())}") from None
    stripped = text.rstrip("\x00")  # a crash can leave the file's tail as NUL bytes: torn, like a half line
    rewrite = stripped != text
    lines = stripped.splitlines(keepends=True)
    records: dict[int, dict[str, Any]] = {}
    for k, line in enumerate(lines):
        last = k == len(lines) - 1
        try:
            rec = json.loads(line)
        except ValueError:
            if last and not line.endswith("\n"):  # torn by a crash while it was written
                rewrite = True
                continue
            raise ResultError(
                f"'{path}' line {k + 1} is not JSON; the {k} record line(s) before it are intact: delete line "
                f"{k + 1} (and any line after it that is not a record) to keep them and resume, or remove the "
                "file to restart"
            ) from None
        i = _check_record(rec, path, k + 1, fingerprint)
        if not line.endswith("\n"):  # complete JSON but no newline: keep it, fix the file
            rewrite = True
        records.setdefault(i, rec)
    if rewrite:
        with atomic_write(path) as fh:
            for rec in records.values():
                fh.write(json.dumps(rec, default=json_default, allow_nan=True) + "\n")
    return records


def append_record(fh: IO[str], rec: dict[str, Any]) -> None:
    """Append one record as one line and make it durable before returning."""
    append_records(fh, [rec])


def append_records(fh: IO[str], recs: list[dict[str, Any]]) -> None:
    """Append records, one line each, and make them durable before returning (one ``fsync`` for
    all: a sweep writes a chunk's records together, and each fsync is a disk round trip).

    The bytes go straight to the file descriptor (nothing stays in a buffer to fail again at
    close); a write that fails (a full disk, a file-size limit) is cut back to the records
    before it, which stay on disk for a resume.

    Raises:
        ResultError: the records could not be written (the file keeps the earlier ones).
    """
    data = memoryview("".join(json.dumps(rec, default=json_default, allow_nan=True) + "\n" for rec in recs).encode())
    fh.flush()
    fd = fh.fileno()
    start = os.lseek(fd, 0, os.SEEK_END)
    try:
        while data:
            data = data[os.write(fd, data) :]
        os.fsync(fd)
    except OSError as exc:
        with contextlib.suppress(OSError):
            os.ftruncate(fd, start)
        raise ResultError(
            f"cannot append to '{fh.name}': {exc.strerror or exc}; the records written before are kept there: "
            "free space (or raise the file-size limit) and run the same command again to resume"
        ) from None


def count_records(path: Path) -> int:
    """How many whole lines (records kept) ``path`` holds (0 if it does not exist)."""
    if not path.exists():
        return 0
    with open(path, encoding="utf-8", errors="replace") as fh:
        return sum(1 for line in fh if line.endswith("\n"))
