"""Loads an exported policy (train/export.py) and runs it, with JAX only.

No Brax, no training code: the MLP is rebuilt from `policy.npz`/`policy.json`,
so `make eval` or another project can run a policy from its folder alone::

    policy = load_policy("runs/gpu/train/policy")
    action = policy(obs)            # obs: (..., D) array or {"state": ...}
"""

from __future__ import annotations

import dataclasses
import json
import pathlib
from typing import Any, Mapping

import jax
import jax.numpy as jnp
import numpy as np

_ACTIVATIONS = {"swish": jax.nn.swish, "elu": jax.nn.elu, "relu": jax.nn.relu,
                "tanh": jnp.tanh}


@dataclasses.dataclass(frozen=True)
class Policy:
  """A deterministic MLP policy: normalise, MLP, tanh of the Gaussian mean."""
  meta: dict[str, Any]
  obs_mean: jax.Array  # (D,)
  obs_std: jax.Array  # (D,)
  kernels: tuple[jax.Array, ...]  # (in, out) each
  biases: tuple[jax.Array, ...]  # (out,) each

  @property
  def obs_key(self) -> str:
    return self.meta["obs_key"]

  @property
  def action_size(self) -> int:
    return int(self.meta["action_size"])

  def __call__(self, obs: jax.Array | Mapping[str, jax.Array]) -> jax.Array:
    return apply(self, obs)


def apply(policy: Policy, obs: jax.Array | Mapping[str, jax.Array]) -> jax.Array:
  """Deterministic actions `(..., A)` in [-1, 1] for observations `(..., D)`.

  Raises:
    ValueError: when the observation key or width does not match the policy.
  """
  if isinstance(obs, Mapping):
    if policy.obs_key not in obs:
      raise ValueError(f"observation has no key {policy.obs_key!r}; it has "
                       f"{sorted(obs)}")
    obs = obs[policy.obs_key]
  if obs.shape[-1] != policy.obs_mean.shape[0]:
    raise ValueError(f"observation width {obs.shape[-1]} != the policy's "
                     f"{policy.obs_mean.shape[0]}")
  act = _ACTIVATIONS[policy.meta["activation"]]
  x = (obs - policy.obs_mean) / policy.obs_std
  n = len(policy.kernels)
  for i, (w, b) in enumerate(zip(policy.kernels, policy.biases)):
    x = x @ w + b
    if i < n - 1:
      x = act(x)
  loc = x[..., :policy.action_size]
  return jnp.tanh(loc)


def load_policy(policy_dir: str | pathlib.Path) -> Policy:
  """Reads `policy.json` + `policy.npz` from `policy_dir`.

  Raises:
    ValueError: when the folder has no complete export or an unknown format.
  """
  policy_dir = pathlib.Path(policy_dir)
  meta_path = policy_dir / "policy.json"
  if not meta_path.exists():
    raise ValueError(f"no exported policy in {policy_dir} (policy.json missing)")
  meta = json.loads(meta_path.read_text())
  if meta.get("format") != "second-grasp-policy/1":
    raise ValueError(f"{meta_path}: unknown policy format {meta.get('format')!r}")
  with np.load(policy_dir / "policy.npz") as z:
    arrays = {k: z[k] for k in z.files}
  n = sum(1 for k in arrays if k.startswith("kernel_"))
  return Policy(meta=meta,
                obs_mean=jnp.asarray(arrays["obs_mean"]),
                obs_std=jnp.asarray(arrays["obs_std"]),
                kernels=tuple(jnp.asarray(arrays[f"kernel_{i}"]) for i in range(n)),
                biases=tuple(jnp.asarray(arrays[f"bias_{i}"]) for i in range(n)))
