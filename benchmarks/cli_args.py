"""Command-line pieces shared by the benchmark scripts: a parser whose errors are one line
(exit status 2), typed value parsers, the check of an output path before a long run, and the
engine options (``--backend``, ``--address``, ``--resume``) of the long runs."""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import NoReturn

from asv_gym.atomic import check_writable_dir
from benchmarks.backend import BACKENDS, Backend, BackendError
from benchmarks.journal import JournalError

__all__ = [
    "OneLineParser",
    "add_backend_options",
    "at_least",
    "backend_from_args",
    "check_output",
    "cores",
    "engine_errors",
    "nonnegative",
    "positive",
]


class OneLineParser(argparse.ArgumentParser):
    """argparse whose errors are one line, ``<prog>: error: <message>``, with exit status 2
    (``--help`` still prints the usage)."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message}\n")


def at_least(lo: int) -> Callable[[str], int]:
    """Parser of an integer >= ``lo``."""

    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if v < lo:
            raise argparse.ArgumentTypeError(f"must be >= {lo}, got {v}")
        return v

    return parse


def positive(what: str) -> Callable[[str], float]:
    """Parser of a finite number > 0 (``what`` names it in the error, e.g. "seconds")."""

    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number of {what}, got {text!r}") from None
        if not math.isfinite(v) or v <= 0.0:
            raise argparse.ArgumentTypeError(f"must be a positive number of {what}, got {text!r}")
        return v

    return parse


def nonnegative(what: str) -> Callable[[str], float]:
    """Parser of a finite number >= 0 (``what`` names its unit in the error)."""

    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number in {what}, got {text!r}") from None
        if not math.isfinite(v) or v < 0.0:
            raise argparse.ArgumentTypeError(f"must be a number >= 0 {what}, got {text!r}")
        return v

    return parse


def check_output(parser: argparse.ArgumentParser, option: str, path: str | Path) -> None:
    """Fail now (one line, exit 2) when the file ``path`` could not be written after the run;
    creates its missing parent directories."""
    try:
        check_writable_dir(path)
    except OSError as exc:
        parser.error(f"{option} {str(path)!r} cannot be written: {exc}")


def add_backend_options(parser: argparse.ArgumentParser, resume: str | None = None) -> None:
    """``--backend`` and ``--address`` (:mod:`benchmarks.backend`; the parser has its own
    ``--workers``), and with ``resume`` (what is kept, for the help) ``--resume``."""
    parser.add_argument(
        "--backend",
        choices=BACKENDS,
        default=BACKENDS[0],
        help="process: --workers local processes (default); ray: Ray tasks, on a new local "
        "Ray instance of --workers CPUs or on the cluster of --address",
    )
    parser.add_argument(
        "--address",
        default=None,
        metavar="ADDR",
        help="with --backend ray: an existing Ray cluster, 'auto' (the one this machine "
        "belongs to) or HOST:PORT of its head node (default: start a local instance)",
    )
    if resume is not None:
        parser.add_argument(
            "--resume",
            action="store_true",
            help=f"skip the jobs an interrupted run of the same command finished ({resume})",
        )


def backend_from_args(parser: argparse.ArgumentParser, args: argparse.Namespace) -> Backend:
    """The engine of the parsed options, checked now (ray installed, the cluster's head node
    reachable); a bad one ends the program in one line with exit status 2."""
    try:
        backend = Backend(args.backend, args.workers, args.address)
        backend.check()
    except BackendError as exc:
        parser.error(str(exc))
    return backend


@contextlib.contextmanager
def engine_errors(prog: str) -> Iterator[None]:
    """Inside: a :class:`benchmarks.backend.BackendError` (a cluster that cannot be joined)
    or a :class:`benchmarks.journal.JournalError` (a ``--resume`` file that is no journal)
    ends the program like a bad argument, ``<prog>: error: <message>``, exit status 2."""
    try:
        yield
    except (BackendError, JournalError) as exc:
        sys.stderr.write(f"{prog}: error: {exc}\n")
        raise SystemExit(2) from None


def cores() -> int:
    """The cores this process may run on (the default worker count of the CLIs)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1
