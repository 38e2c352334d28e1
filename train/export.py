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
  names = sorted(layers, key=lambda n: int(n.split("_")[-1]))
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
