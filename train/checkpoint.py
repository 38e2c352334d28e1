"""Atomic PPO checkpoints: parameters as npz leaves, metadata as JSON.

A checkpoint is `checkpoints/step_<012d>.npz` (the flattened pytree
`(normalizer_params, policy_params, value_params)`, keyed by tree paths) plus
`step_<012d>.json` (step, config, git revision, fingerprint, wall time). The JSON
is written after the npz, so a checkpoint counts only once both exist; both are
written atomically, so a run killed at any instant leaves only whole files.
"""

from __future__ import annotations

import os
import pathlib
import re
import subprocess
from typing import Any

import jax
import numpy as np

from second_grasp_jax import io

_NAME = re.compile(r"^step_(\d{12})\.json$")


def _path_key(path) -> str:
  return jax.tree_util.keystr(path)


def flatten(tree: Any) -> dict[str, np.ndarray]:
  """Pytree -> {tree path: numpy array}."""
  leaves, _ = jax.tree_util.tree_flatten_with_path(tree)
  return {_path_key(p): np.asarray(v) for p, v in leaves}


def unflatten(template: Any, arrays: dict[str, np.ndarray]) -> Any:
  """Fills `template`'s structure with `arrays` (from `flatten`).

  Raises:
    ValueError: naming the first leaf that is missing or has the wrong shape.
  """
  leaves, treedef = jax.tree_util.tree_flatten_with_path(template)
  out = []
  for path, leaf in leaves:
    key = _path_key(path)
    if key not in arrays:
      raise ValueError(f"checkpoint lacks parameter {key!r}")
    value = arrays[key]
    leaf = np.asarray(leaf)
    if value.shape != leaf.shape:
      raise ValueError(f"checkpoint parameter {key!r} has shape {value.shape}, "
                       f"the network needs {leaf.shape}")
    out.append(value.astype(leaf.dtype))
  return jax.tree_util.tree_unflatten(treedef, out)


def git_revision() -> str:
  """The repository's HEAD (with `-dirty` when files changed), or 'unknown'."""
  here = pathlib.Path(__file__).resolve().parent
  try:
    rev = subprocess.run(["git", "rev-parse", "HEAD"], cwd=here, check=True,
                         capture_output=True, text=True, timeout=10).stdout.strip()
    dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                           cwd=here, capture_output=True, text=True,
                           timeout=10).stdout.strip()
    return rev + ("-dirty" if dirty else "")
  except (OSError, subprocess.SubprocessError):
    return "unknown"


def save(ckpt_dir: io.PathLike, step: int, params: Any,
         meta: dict[str, Any], keep: int = 3) -> pathlib.Path:
  """Writes checkpoint `step` and prunes all but the newest `keep`."""
  ckpt_dir = pathlib.Path(ckpt_dir)
  stem = ckpt_dir / f"step_{int(step):012d}"
  io.write_npz(stem.with_suffix(".npz"), **flatten(params))
  io.write_json(stem.with_suffix(".json"), {**meta, "step": int(step)})
  for old in list_steps(ckpt_dir)[:-keep] if keep > 0 else []:
    for suffix in (".json", ".npz"):  # json first: the checkpoint stops counting
      p = ckpt_dir / f"step_{old:012d}{suffix}"
      if p.exists():
        os.unlink(p)
  return stem.with_suffix(".npz")


def list_steps(ckpt_dir: io.PathLike) -> list[int]:
  """Steps of complete checkpoints (json and npz present), ascending."""
  ckpt_dir = pathlib.Path(ckpt_dir)
  if not ckpt_dir.is_dir():
    return []
  steps = []
  for p in ckpt_dir.iterdir():
    m = _NAME.match(p.name)
    if m and p.with_suffix(".npz").exists():
      steps.append(int(m.group(1)))
  return sorted(steps)


def latest(ckpt_dir: io.PathLike) -> tuple[dict[str, Any], pathlib.Path] | None:
  """(metadata, npz path) of the newest complete checkpoint, or None."""
  steps = list_steps(ckpt_dir)
  if not steps:
    return None
  stem = pathlib.Path(ckpt_dir) / f"step_{steps[-1]:012d}"
  return io.read_json(stem.with_suffix(".json")), stem.with_suffix(".npz")


def load(npz_path: io.PathLike, template: Any) -> Any:
  return unflatten(template, io.read_npz(npz_path))


def resolve(path: io.PathLike) -> pathlib.Path:
  """The checkpoint `.npz` a path names: the file itself, or the newest complete
  checkpoint of a `checkpoints/` folder, a run's `train/` folder or a run folder,
  or else the `policy.npz` of an exported `policy/` folder (`export.import_policy`).

  Raises:
    FileNotFoundError: naming `path` when it holds no checkpoint.
  """
  p = pathlib.Path(path)
  if p.is_file():
    if p.suffix != ".npz":
      raise FileNotFoundError(f"{path}: a checkpoint is a step_*.npz file")
    return p
  for folder in (p, p / "checkpoints", p / "train" / "checkpoints"):
    found = latest(folder) if folder.is_dir() else None
    if found is not None:
      return found[1]
  if (p / "policy.json").is_file() and (p / "policy.npz").is_file():
    return p / "policy.npz"
  raise FileNotFoundError(f"{path}: no checkpoint (step_*.json + .npz) in it, "
                          "its checkpoints/ or its train/checkpoints/, and no "
                          "exported policy (policy.json + policy.npz)")
