"""Does each lent-GPU call fit what one call carries (64 MiB)?

A device call carries the working tree (tracked files and untracked ones git
does not ignore) plus the git-ignored folders named in `carry`. Five times
the tree grew until a warp chunk or `.whl` beside it passed the limit, and
the call was refused on the day (docs/gpu.md, "Machines without a package
index"). Run this on the CPU box before a GPU session:

    .venv/bin/python scripts/carry_check.py                   # the chunks and .whl
    .venv/bin/python scripts/carry_check.py runs/gpu_scratch  # and a run folder

Prints the tree's size and, for each carry, the call's total in MiB.
Exit status 1 when a call would pass the limit, 2 when a named carry is
missing.
"""
from __future__ import annotations

import argparse
import os
import pathlib
import subprocess
import sys

LIMIT_BYTES = 64 * 2**20
# The folders gpu_session.sh's chunk and setup calls carry, one a call.
DEFAULT_CARRIES = (".wc1", ".wc2", ".wc3", ".wc5", ".wc7", ".wc6", ".whl")


def tree_files(root: pathlib.Path) -> list[pathlib.Path]:
  """Paths (under `root`) of the files a call copies: tracked, plus untracked
  files git does not ignore. A tracked file deleted from disk is left out."""
  out = subprocess.run(
      ["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
      cwd=root, check=True, capture_output=True).stdout
  names = sorted({n for n in out.decode().split("\0") if n})
  return [root / n for n in names if (root / n).is_file()]


def folder_bytes(path: pathlib.Path) -> int:
  """Bytes of the regular files under `path`, or of `path` itself when it is
  a file (links not followed)."""
  if path.is_file():
    return path.stat().st_size
  total = 0
  for dirpath, _, files in os.walk(path):
    for f in files:
      p = pathlib.Path(dirpath) / f
      if p.is_file() and not p.is_symlink():
        total += p.stat().st_size
  return total


def check(root: pathlib.Path, carries: list[str],
          limit: int = LIMIT_BYTES) -> tuple[int, list[dict]]:
  """(tree bytes, one record per carry: name, bytes, total, fits; bytes None
  when the carry does not exist)."""
  tree = sum(p.stat().st_size for p in tree_files(root))
  rows = []
  for name in carries:
    path = root / name
    size = folder_bytes(path) if path.exists() else None
    total = None if size is None else tree + size
    rows.append({"carry": name, "bytes": size, "total": total,
                 "fits": total is not None and total <= limit})
  return tree, rows


def main(argv: list[str] | None = None) -> int:
  p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  p.add_argument("carries", nargs="*", help="carry folders besides the chunks and .whl")
  p.add_argument("--root", default=".", help="the repository root")
  p.add_argument("--only", action="store_true",
                 help="check only the named carries, not the chunks and .whl")
  args = p.parse_args(argv)
  root = pathlib.Path(args.root).resolve()
  carries = list(args.carries) if args.only else [*DEFAULT_CARRIES, *args.carries]
  tree, rows = check(root, carries, LIMIT_BYTES)
  mib = lambda b: b / 2**20
  print(f"tree: {mib(tree):.2f} MiB; a call carries at most {mib(LIMIT_BYTES):.0f} MiB")
  over = missing = False
  for r in rows:
    if r["bytes"] is None:
      named = r["carry"] in args.carries
      print(f"  {r['carry']}: missing" + (" (named)" if named else ""))
      missing |= named
      continue
    print(f"  {r['carry']}: {mib(r['bytes']):.2f} MiB, call {mib(r['total']):.2f} MiB "
          f"({mib(LIMIT_BYTES - r['total']):+.2f} left) {'ok' if r['fits'] else 'OVER'}")
    over |= not r["fits"]
  return 2 if missing else 1 if over else 0


if __name__ == "__main__":
  sys.exit(main())
