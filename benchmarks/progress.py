"""The progress bar of the long runs: tqdm when it is installed (it comes with the ``rl``
extra), else a silent stand-in (the missing tqdm logged once per bar)."""

from __future__ import annotations

import logging
from typing import Any

__all__ = ["progress_bar"]

logger = logging.getLogger(__name__)


class _NoBar:
    """Stands in for a tqdm bar when there is none."""

    def update(self, n: int = 1) -> None:
        pass

    def set_postfix(self, *args: Any, **kwargs: Any) -> None:
        pass

    def close(self) -> None:
        pass


def progress_bar(total: int, enabled: bool = True, desc: str = "episodes") -> Any:
    """A tqdm bar over ``total`` jobs, or a silent
    stand-in (disabled, or tqdm not installed: logged)."""
    if not enabled:
        return _NoBar()
    try:
        from tqdm import tqdm
    except ImportError:
        logger.info("no progress bar: tqdm is not installed (pip install tqdm)")
        return _NoBar()
    return tqdm(total=total, desc=desc, unit="ep")
