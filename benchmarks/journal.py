"""The finished jobs of a long run, kept on disk as they finish, so that an interrupted run
keeps what it finished and ``--resume`` runs only the rest.

A journal is an append-only file of pickled ``(key, result)`` records after a header; each
record is flushed and synced to disk before the next job's result is taken, so a kill loses
at most the record being written: a torn last record is dropped (and cut off) when the file is
read. The key of a job is the SHA-256 of its pickle (jobs are frozen dataclasses or tuples of
plain values), so a job is found again only if every field is the same: a resumed run with
other settings simply finds nothing to skip. A new (not resumed) run replaces the file
atomically (:mod:`asv_gym.atomic`). A journal file runs code when read, like every pickle:
resume only from your own runs' files.
"""

from __future__ import annotations

import hashlib
import logging
import os
import pickle
from pathlib import Path
from typing import Any

from asv_gym.atomic import atomic_write_bytes

__all__ = ["HEADER", "Journal", "JournalError", "job_key", "journal_beside"]

logger = logging.getLogger(__name__)

#: The first record of every journal file.
HEADER = ("asv-safety-gym journal", 1)


class JournalError(ValueError):
    """A file that is not a journal of this project (or of another format version)."""


def journal_beside(output: str | os.PathLike[str]) -> Path:
    """The journal of the run that writes the file ``output``: ``<output>.journal``."""
    p = Path(output)
    return p.with_name(p.name + ".journal")


def job_key(job: Any) -> str:
    """The key of ``job``: the SHA-256 (hex) of its pickle."""
    return hashlib.sha256(pickle.dumps(job, protocol=5)).hexdigest()


class Journal:
    """Results of finished jobs in ``path``; ``resume``: keep (and read) the file's records,
    else start a new file (see the module docstring)."""

    def __init__(self, path: str | os.PathLike[str], resume: bool = False) -> None:
        self.path = Path(path)
        self._done: dict[str, Any] = {}
        if resume and self.path.exists():
            good = self._read()
            with open(self.path, "r+b") as fh:  # cut off a torn last record
                fh.truncate(good)
            logger.info("%s: %d finished jobs to skip", self.path, len(self._done))
        else:
            if resume:
                logger.warning("%s: no journal to resume from; running every job", self.path)
            atomic_write_bytes(self.path, pickle.dumps(HEADER, protocol=5))
        self._fh = open(self.path, "ab")  # closed in close()

    def _read(self) -> int:
        """Load the records; returns the byte length of the complete ones."""
        with open(self.path, "rb") as fh:
            try:
                header = pickle.load(fh)
            except Exception:
                header = None
            if header != HEADER:
                raise JournalError(f"{str(self.path)!r} is not a journal of {HEADER[0]} "
                                   f"(format {HEADER[1]})")  # fmt: skip
            good = fh.tell()
            while True:
                try:
                    key, result = pickle.load(fh)
                except EOFError:
                    break
                except Exception:  # a record torn by a kill: the end of the journal
                    logger.warning("%s: dropped a torn record at byte %d", self.path, good)
                    break
                self._done[key] = result
                good = fh.tell()
        return good

    def __len__(self) -> int:
        return len(self._done)

    def __contains__(self, job: Any) -> bool:
        return job_key(job) in self._done

    def __getitem__(self, job: Any) -> Any:
        return self._done[job_key(job)]

    def add(self, job: Any, result: Any) -> None:
        """Record ``job``'s result, on disk before this returns."""
        key = job_key(job)
        self._done[key] = result
        self._fh.write(pickle.dumps((key, result), protocol=5))
        self._fh.flush()
        os.fsync(self._fh.fileno())

    def close(self) -> None:
        if not self._fh.closed:
            self._fh.close()

    def remove(self) -> None:
        """Close and delete the file (the run's results are complete elsewhere)."""
        self.close()
        self.path.unlink(missing_ok=True)

    def __enter__(self) -> Journal:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
