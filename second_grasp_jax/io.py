"""Atomic, inspectable outputs: every stage writes npz/json/png through these.

A file is written to a temporary sibling and renamed into place, so an interrupted
run never leaves a half-written file that a later run would trust.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import pathlib
import tempfile
from typing import Any, Iterator

import numpy as np

PathLike = str | os.PathLike


@contextlib.contextmanager
def atomic_path(path: PathLike, suffix: str = "") -> Iterator[pathlib.Path]:
  """Yields a temporary path beside `path`; renames it onto `path` on success.

  `suffix` is kept on the temporary name so libraries that pick a format by
  extension (np.savez, cv2.imwrite, imageio) still see it.
  """
  path = pathlib.Path(path)
  path.parent.mkdir(parents=True, exist_ok=True)
  suffix = suffix or "".join(path.suffixes)
  fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp" + suffix,
                             dir=path.parent)
  os.close(fd)
  tmp = pathlib.Path(tmp)
  try:
    yield tmp
    os.replace(tmp, path)
  finally:
    if tmp.exists():
      tmp.unlink()


def write_bytes(path: PathLike, data: bytes) -> None:
  with atomic_path(path) as tmp:
    tmp.write_bytes(data)


def write_text(path: PathLike, text: str) -> None:
  write_bytes(path, text.encode("utf-8"))


def _json_default(o: Any):
  if isinstance(o, np.generic):
    return o.item()
  if isinstance(o, np.ndarray):
    return o.tolist()
  if isinstance(o, pathlib.PurePath):
    return str(o)
  raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def write_json(path: PathLike, obj: Any) -> None:
  write_text(path, json.dumps(obj, indent=2, sort_keys=True,
                              default=_json_default) + "\n")


def read_json(path: PathLike) -> Any:
  with open(path, "r", encoding="utf-8") as f:
    return json.load(f)


def write_npz(path: PathLike, **arrays: np.ndarray) -> None:
  """Writes arrays to a compressed npz, atomically."""
  with atomic_path(path, suffix=".npz") as tmp:
    np.savez_compressed(tmp, **{k: np.asarray(v) for k, v in arrays.items()})


def read_npz(path: PathLike) -> dict[str, np.ndarray]:
  with np.load(path, allow_pickle=False) as z:
    return {k: z[k] for k in z.files}


def file_sha256(path: PathLike) -> str:
  h = hashlib.sha256()
  with open(path, "rb") as f:
    for chunk in iter(lambda: f.read(1 << 20), b""):
      h.update(chunk)
  return h.hexdigest()


def tree_fingerprint(*items: Any) -> str:
  """Stable short hash of JSON-able items (configs, input hashes): a cache key."""
  blob = json.dumps(items, sort_keys=True, default=_json_default).encode()
  return hashlib.sha256(blob).hexdigest()[:16]


# Where `--quick` benchmark runs write: a smoke run must not replace the
# published figures under docs/ (`make bench ARGS=--quick` once did).
QUICK_BENCH_DIR = "runs/bench-quick"


def bench_output(given: PathLike | None, published: str, quick: bool,
                 root: PathLike = ".") -> pathlib.Path:
  """A benchmark's output path.

  Args:
    given: the path the user passed (wins), or None.
    published: the docs/-relative default, e.g. "docs/results/ik.json".
    quick: the run was `--quick`: the default moves to runs/bench-quick/
      (e.g. runs/bench-quick/results/ik.json).
    root: what `published` is relative to (the repository or the cwd).
  """
  if given is not None:
    return pathlib.Path(given)
  rel = pathlib.PurePosixPath(published)
  if quick:
    rel = pathlib.PurePosixPath(QUICK_BENCH_DIR, *rel.parts[1:])
  return pathlib.Path(root) / rel
