"""Progress bars for long work (stderr, so stdout stays machine-readable)."""

from __future__ import annotations

import sys
from typing import Iterable, TypeVar

from tqdm.auto import tqdm

T = TypeVar("T")


def progress(items: Iterable[T], desc: str, total: int | None = None,
             unit: str = "it") -> Iterable[T]:
  return tqdm(items, desc=desc, total=total, unit=unit, file=sys.stderr,
              dynamic_ncols=True, mininterval=1.0)


def warn(msg: str) -> None:
  print(f"warning: {msg}", file=sys.stderr, flush=True)
