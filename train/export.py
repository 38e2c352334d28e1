"""Exports a trained PPO policy as plain arrays + JSON (no training code needed).

`policy/policy.npz`: `obs_mean (D,)`, `obs_std (D,)` (the running normaliser of
the policy's observation key; identity when normalisation is off) and, for each
dense layer i, `kernel_{i} (in, out)` and `bias_{i} (out,)`; the last layer has
`2 * action_size` outputs (the tanh-normal's loc and scale).
`policy/policy.json`: format, obs key and size, action size, hidden sizes,
activation, the observation layout (when the env describes it), the config.
`train.policy.load_policy` rebuilds the MLP from these in plain JAX.
"""

from __future__ import annotations

import pathlib
from typing import Any

import numpy as np

from second_grasp_jax import io

FORMAT = "second-grasp-policy/1"


def _layer_names(layers: dict[str, Any]) -> list[str]:
  """The MLP's dense layers (`hidden_0`, `hidden_1`, ...) in order: layer i is
  `kernel_{i}` / `bias_{i}` of an export."""
  return sorted(layers, key=lambda n: int(n.split("_")[-1]))


def export_policy(out_dir: io.PathLike, params: Any, cfg, obs_shapes,
                  action_size: int, obs_layout: dict[str, Any] | None = None,
                  extra: dict[str, Any] | None = None) -> pathlib.Path:
  """Writes policy.npz + policy.json; returns the folder.

  Args:
    out_dir: the folder to write (`<run>/train/policy`).
    params: Brax's `(normalizer_params, policy_params, value_params)`.
    cfg: the full config (network and ppo sections are read).
    obs_shapes: the env's observation shapes, `{key: (D,)}`.
    action_size: the action dimension.
    obs_layout: optional `{name: [start, stop]}` slices of the policy obs.
    extra: more JSON metadata (fingerprint, git revision, steps).
  """
  out_dir = pathlib.Path(out_dir)
  key = cfg.network.policy_obs_key
  normalizer, policy_params = params[0], params[1]
  dim = int(obs_shapes[key][-1])
  if cfg.ppo.normalize_observations:
    mean = np.asarray(normalizer.mean[key], np.float32)
    std = np.asarray(normalizer.std[key], np.float32)
  else:
    mean, std = np.zeros(dim, np.float32), np.ones(dim, np.float32)
  layers = policy_params["params"]
  names = _layer_names(layers)
  arrays = {"obs_mean": mean, "obs_std": std}
  for i, name in enumerate(names):
    arrays[f"kernel_{i}"] = np.asarray(layers[name]["kernel"], np.float32)
    arrays[f"bias_{i}"] = np.asarray(layers[name]["bias"], np.float32)
  if arrays[f"kernel_{len(names) - 1}"].shape[1] != 2 * action_size:
    raise ValueError("policy's last layer does not match 2 * action_size: "
                     "only the tanh-normal MLP policy can be exported")
  meta = {
      "format": FORMAT,
      "obs_key": key,
      "obs_size": dim,
      "action_size": int(action_size),
      "hidden_layer_sizes": list(cfg.network.policy_hidden_layer_sizes),
      "activation": cfg.network.activation,
      "distribution": "tanh_normal",
      "normalize_observations": bool(cfg.ppo.normalize_observations),
      "obs_layout": obs_layout or {},
      "config": cfg.to_dict(),
      **(extra or {}),
  }
  io.write_npz(out_dir / "policy.npz", **arrays)
  io.write_json(out_dir / "policy.json", meta)  # last: marks the export complete
  return out_dir


def is_export(npz_path: io.PathLike) -> bool:
  """Whether `npz_path` is an exported `policy.npz` (its policy.json beside it)."""
  meta = pathlib.Path(npz_path).with_name("policy.json")
  return (pathlib.Path(npz_path).name == "policy.npz" and meta.is_file()
          and io.read_json(meta).get("format") == FORMAT)


def _slices(layout: Any) -> dict[str, tuple[int, int]]:
  """`[(name, start, stop), ...]` -> {name: (start, stop)}."""
  return {str(n): (int(a), int(b)) for n, a, b in (layout or ())}


def import_policy(npz_path: io.PathLike, template: Any,
                  obs_layout: dict[str, Any] | None = None) -> Any:
  """An exported policy as Brax's `(normalizer, policy, value)`, for fine-tuning.

  The export keeps no value network and only the policy key's normaliser, so:
  the value network is `template`'s (fresh); the normaliser's statistics of
  the policy key are the export's, and every other key (the critic's) takes
  them for each part it shares by name and width with the policy key
  (`obs_layout` is the env's `{key: [(name, start, stop), ...]}`), mean 0 and
  std 1 elsewhere. The statistics weigh as many samples as the exporting run
  trained steps (`num_steps`), so they drift as slowly as a resumed run's.

  Args:
    npz_path: the export's `policy.npz` (its `policy.json` beside it).
    template: `ppo.param_template`'s pytree for this config.
    obs_layout: the env's observation layout; None fills only the policy key.

  Raises:
    ValueError: naming the export and what does not fit (layer count or shape,
      observation size).
  """
  npz_path = pathlib.Path(npz_path)
  meta = io.read_json(npz_path.with_name("policy.json"))
  arrays = io.read_npz(npz_path)
  normalizer, policy_t, value_t = template
  layers = policy_t["params"]
  names = _layer_names(layers)
  n_export = sum(k.startswith("kernel_") for k in arrays)
  if n_export != len(names):
    raise ValueError(f"{npz_path}: {n_export} layers, the network has {len(names)}")
  policy = {"params": {}}
  for i, name in enumerate(names):
    layer = {}
    for part in ("kernel", "bias"):
      value, want = arrays[f"{part}_{i}"], np.asarray(layers[name][part])
      if value.shape != want.shape:
        raise ValueError(f"{npz_path}: {part}_{i} has shape {value.shape}, the "
                         f"network's {name} needs {want.shape}")
      layer[part] = value.astype(want.dtype)
    policy["params"][name] = layer

  key = meta["obs_key"]
  if key not in normalizer.mean:
    raise ValueError(f"{npz_path}: exported for observation key {key!r}, the "
                     f"env has {sorted(normalizer.mean)}")
  src_mean, src_std = arrays["obs_mean"], arrays["obs_std"]
  if src_mean.shape != np.shape(normalizer.mean[key]):
    raise ValueError(f"{npz_path}: observation size {src_mean.shape[0]}, the env's "
                     f"{key!r} has {np.shape(normalizer.mean[key])[0]}")
  src_parts = _slices(meta.get("obs_layout", {}).get(key))
  layout = obs_layout or {}
  means, stds = {}, {}
  for k, m in normalizer.mean.items():
    mean, std = np.zeros(np.shape(m), np.float32), np.ones(np.shape(m), np.float32)
    if k == key:
      mean, std = src_mean.copy(), src_std.copy()
    else:
      for name, (a, b) in _slices(layout.get(k)).items():
        if name in src_parts and src_parts[name][1] - src_parts[name][0] == b - a:
          s0, s1 = src_parts[name]
          mean[a:b], std[a:b] = src_mean[s0:s1], src_std[s0:s1]
    means[k], stds[k] = mean, std
  count = int(meta.get("num_steps") or 0) or 1_000_000
  # Brax keeps the count as a UInt64 of two uint32 halves (hi, lo).
  normalizer = normalizer.replace(
      count=type(normalizer.count)(hi=count >> 32, lo=count & 0xFFFFFFFF),
      mean=means, std=stds,
      summed_variance={k: (stds[k] ** 2 * count).astype(np.float32) for k in stds})
  return normalizer, policy, value_t
