"""Teacher training with Brax PPO: config -> `ppo.train`, checkpoints, logs.

What Brax's own restore does (brax 0.14.2, `ppo.train`): `restore_params` /
`restore_checkpoint_path` set the observation normaliser and the policy and value
parameters only. The optimiser (Adam moments), the env-step counter, the env
states and the PRNG stream all start afresh, and `progress_fn` steps restart at 0.
So resume here:

- splits the run into `train.num_checkpoints` Brax epochs of equal size and
  writes a checkpoint after each one (from `policy_params_fn`), atomically;
- on `resume`, restores normaliser + policy + value from the newest checkpoint,
  runs only the remaining epochs (same epoch size, so the checkpoint interval is
  unchanged), offsets every logged step by the checkpoint's step, and seeds the
  new segment with `seed + epochs_done` so it does not replay old rollouts;
- Adam's moments restart (Brax exposes no optimiser state to callbacks): with
  bias correction the first updates after a resume are sign-like steps of size
  `learning_rate`; this is documented, and the tests check what is restored.

A run killed with SIGKILL therefore loses at most one checkpoint interval.
Several local GPUs are used through Brax's pmap (num_envs must be divisible by
the device count).
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import os
import pathlib
import time
from typing import Any, Callable

import jax
import jax.numpy as jnp
import numpy as np

from second_grasp_jax import compat
from second_grasp_jax import config as cfglib
from second_grasp_jax import io
from second_grasp_jax.progress import warn
from second_grasp_jax.train import checkpoint

compat.install()  # jax.device_put_replicated, with the sharding pmap outputs have
compat.install_serial_episode_logging()  # one log per step with several devices

from brax.training.acme import running_statistics  # noqa: E402
from brax.training.acme import specs  # noqa: E402
from brax.training.agents.ppo import networks as ppo_networks  # noqa: E402
from brax.training.agents.ppo import train as brax_ppo  # noqa: E402
from flax import linen  # noqa: E402

ACTIVATIONS = {"swish": linen.swish, "elu": linen.elu, "relu": linen.relu,
               "tanh": jnp.tanh}


def network_factory(net_cfg: cfglib.ConfigDict) -> Callable[..., Any]:
  """`make_ppo_networks` with the config's sizes and asymmetric obs keys."""
  return functools.partial(
      ppo_networks.make_ppo_networks,
      policy_hidden_layer_sizes=tuple(net_cfg.policy_hidden_layer_sizes),
      value_hidden_layer_sizes=tuple(net_cfg.value_hidden_layer_sizes),
      activation=ACTIVATIONS[net_cfg.activation],
      policy_obs_key=net_cfg.policy_obs_key,
      value_obs_key=net_cfg.value_obs_key,
  )


def brax_kwargs(cfg: cfglib.ConfigDict) -> dict[str, Any]:
  """The one place that turns the config into Brax `ppo.train` keywords.

  Per-segment values (num_timesteps, num_evals, seed, callbacks, restore) are
  added by `train`.
  """
  p = cfg.ppo
  return dict(
      num_envs=p.num_envs,
      episode_length=p.episode_length,
      action_repeat=p.action_repeat,
      unroll_length=p.unroll_length,
      batch_size=p.batch_size,
      num_minibatches=p.num_minibatches,
      num_updates_per_batch=p.num_updates_per_batch,
      learning_rate=p.learning_rate,
      entropy_cost=p.entropy_cost,
      discounting=p.discounting,
      gae_lambda=p.gae_lambda,
      clipping_epsilon=p.clipping_epsilon,
      reward_scaling=p.reward_scaling,
      normalize_observations=p.normalize_observations,
      max_grad_norm=p.max_grad_norm or None,
      vf_loss_coefficient=p.vf_loss_coefficient,
      normalize_advantage=p.normalize_advantage,
      bootstrap_on_timeout=p.bootstrap_on_timeout,
      learning_rate_schedule=p.learning_rate_schedule or None,
      desired_kl=p.desired_kl,
      num_resets_per_eval=p.num_resets_per_eval,
      max_devices_per_host=p.max_devices_per_host or None,
      network_factory=network_factory(cfg.network),
      # Evaluation is ours (evaluate.py); training curves come from the
      # training episodes, so Brax's evaluator is switched off.
      run_evals=False,
      log_training_metrics=True,
      deterministic_eval=True,
  )


def env_steps_per_training_step(ppo_cfg: cfglib.ConfigDict) -> int:
  p = ppo_cfg
  return p.batch_size * p.unroll_length * p.num_minibatches * p.action_repeat


def epoch_plan(cfg: cfglib.ConfigDict) -> tuple[int, int]:
  """(env steps per epoch = per checkpoint, number of epochs)."""
  per_step = env_steps_per_training_step(cfg.ppo)
  n = int(cfg.train.num_checkpoints)
  steps_per_epoch = math.ceil(cfg.ppo.num_timesteps / (n * per_step)) * per_step
  return steps_per_epoch, n


def observation_shapes(env) -> tuple[dict[str, tuple[int, ...]] | tuple[int, ...], int]:
  """(observation shapes, action size) of an unwrapped env, without running it."""
  state = jax.eval_shape(env.reset, jax.random.PRNGKey(0))
  obs = jax.tree_util.tree_map(lambda x: tuple(x.shape), state.obs,
                               is_leaf=lambda x: hasattr(x, "shape"))
  return obs, int(env.action_size)


def param_template(cfg: cfglib.ConfigDict, obs_shapes, action_size: int):
  """A `(normalizer, policy, value)` pytree with the structure Brax trains."""
  normalize = (running_statistics.normalize if cfg.ppo.normalize_observations
               else (lambda x, y: x))
  net = network_factory(cfg.network)(obs_shapes, action_size,
                                     preprocess_observations_fn=normalize)
  k1, k2 = jax.random.split(jax.random.PRNGKey(0))
  spec = jax.tree_util.tree_map(lambda s: specs.Array(s[-1:], jnp.dtype("float32")),
                                obs_shapes, is_leaf=lambda s: isinstance(s, tuple))
  normalizer = running_statistics.init_state(spec)
  return normalizer, net.policy_network.init(k1), net.value_network.init(k2)


def make_inference_fn(cfg: cfglib.ConfigDict, obs_shapes, action_size: int):
  """Brax's `make_policy(params, deterministic)` for this config's networks."""
  normalize = (running_statistics.normalize if cfg.ppo.normalize_observations
               else (lambda x, y: x))
  net = network_factory(cfg.network)(obs_shapes, action_size,
                                     preprocess_observations_fn=normalize)
  return ppo_networks.make_inference_fn(net)


class SuccessEventEnv:
  """Adds metric `<key>_event`: 1 on the step the env's sticky `<key>` turns on.

  Brax sums each metric over an episode and averages the sums over finished
  episodes; a sticky success flag would sum to "steps since success", the event
  sums to 0 or 1, so its average is the training success rate.
  """

  def __init__(self, env, key: str):
    self._env, self._key = env, key

  def __getattr__(self, name):
    return getattr(self._env, name)

  @property
  def unwrapped(self):
    return getattr(self._env, "unwrapped", self._env)

  def _with_zero_event(self, state):
    metrics = dict(state.metrics)
    metrics[self._key + "_event"] = jnp.zeros_like(metrics[self._key])
    return state.replace(metrics=metrics)

  def reset(self, rng):
    return self._with_zero_event(self._env.reset(rng))

  def reset_with_object(self, rng, row):
    """For wrappers that pick each world's object (envs.LiftEnv)."""
    return self._with_zero_event(self._env.reset_with_object(rng, row))

  def step(self, state, action):
    prev = state.metrics[self._key]
    nstate = self._env.step(state, action)
    metrics = dict(nstate.metrics)
    now = metrics[self._key]
    metrics[self._key + "_event"] = ((now > 0.5) & (prev <= 0.5)).astype(now.dtype)
    return nstate.replace(metrics=metrics)


def with_success_event(env, key: str):
  """Wraps `env` when its metrics have a sticky `key` flag; else returns it."""
  if not key or key.endswith("_event"):
    return env
  shapes = jax.eval_shape(env.reset, jax.random.PRNGKey(0))
  return SuccessEventEnv(env, key) if key in shapes.metrics else env


def hardware() -> str:
  """GPU name, or the CPU model on a CPU-only machine."""
  dev = jax.devices()[0]
  if dev.platform != "cpu":
    return f"{dev.device_kind} ({dev.platform})"
  from second_grasp_jax.hardware import cpu_description  # pylint: disable=g-import-not-at-top
  return cpu_description()


@dataclasses.dataclass
class TrainResult:
  params: Any  # (normalizer_params, policy_params, value_params)
  make_policy: Callable[..., Any]
  num_steps: int
  metrics: dict[str, float]
  out_dir: pathlib.Path


class _RunLog:
  """Progress bar, TensorBoard scalars and metrics.jsonl, with a step offset."""

  def __init__(self, out_dir: pathlib.Path, total: int, offset: int,
               prior_time_s: float, success_metric: str):
    from tqdm.auto import tqdm
    import sys
    self.out_dir = out_dir
    self.offset = offset
    self.prior_time_s = prior_time_s
    self.start = time.time()
    self.success_metric = success_metric
    self.last: dict[str, float] = {}
    self.bar = tqdm(total=total, initial=offset, desc="ppo", unit="step",
                    unit_scale=True, file=sys.stderr, dynamic_ncols=True,
                    mininterval=1.0)
    self.tb = None
    try:
      from tensorboardX import SummaryWriter
      self.tb = SummaryWriter(str(out_dir / "tb"))
    except ImportError:  # logging is optional, training is not
      warn("tensorboardX missing: no TensorBoard logs")
    self.jsonl = out_dir / "metrics.jsonl"

  def elapsed_s(self) -> float:
    return self.prior_time_s + time.time() - self.start

  def __call__(self, local_step: int, metrics: dict[str, Any]) -> None:
    step = self.offset + int(local_step)
    scalars = {}
    for k, v in metrics.items():
      try:
        scalars[k] = float(np.mean(np.asarray(v)))
      except (TypeError, ValueError):
        continue
    ep = f"episode/{self.success_metric}_event"
    if ep not in scalars:
      ep = f"episode/{self.success_metric}"
    if ep in scalars:
      scalars["episode/success_rate"] = scalars[ep]
    self.last.update(scalars)
    record = {"step": step, "time_s": round(self.elapsed_s(), 3), **scalars}
    with open(self.jsonl, "a", encoding="utf-8") as f:
      f.write(json.dumps(record) + "\n")
    if self.tb is not None:
      for k, v in scalars.items():
        self.tb.add_scalar(k, v, step)
      self.tb.flush()
    self.bar.n = max(self.bar.n, step)
    post = {}
    if "episode/sps" in scalars:
      post["sps"] = f"{scalars['episode/sps']:.0f}"
    if "episode/sum_reward" in scalars:
      post["R"] = f"{scalars['episode/sum_reward']:.2f}"
    if "episode/success_rate" in scalars:
      post["succ"] = f"{scalars['episode/success_rate']:.2f}"
    self.bar.set_postfix(post, refresh=False)
    self.bar.refresh()

  def close(self) -> None:
    self.bar.close()
    if self.tb is not None:
      self.tb.close()


def _truncate_jsonl(path: pathlib.Path, max_step: int) -> None:
  """Drops log records newer than the checkpoint a resumed run restarts from."""
  if not path.exists():
    return
  keep = [line for line in path.read_text().splitlines()
          if line.strip() and json.loads(line).get("step", 0) <= max_step]
  io.write_text(path, "".join(line + "\n" for line in keep))


def initial_params(cfg: cfglib.ConfigDict, template: Any,
                   obs_layout: dict[str, Any] | None = None
                   ) -> tuple[Any, dict[str, str]] | tuple[None, None]:
  """`train.init_from`'s parameters shaped like `template` and a provenance
  record `{"path", "sha256"}` of the checkpoint; (None, None) when unset.

  A checkpoint gives all three networks' parameters; an exported `policy/`
  gives the policy and its normaliser, with a fresh value network
  (`export.import_policy`, which reads `obs_layout`).

  Raises:
    FileNotFoundError / ValueError: naming the checkpoint that is missing or
      does not fit this config's networks.
  """
  if not cfg.train.init_from:
    return None, None
  npz = checkpoint.resolve(cfg.train.init_from)
  from second_grasp_jax.train import export
  try:
    if export.is_export(npz):
      params = export.import_policy(npz, template, obs_layout)
      print("the value network starts fresh: an exported policy has none", flush=True)
    else:
      params = checkpoint.load(npz, template)
  except ValueError as e:
    raise ValueError(f"train.init_from={cfg.train.init_from!r} ({npz}) does not "
                     f"fit this config's networks: {e}") from None
  print(f"initialised from {npz}", flush=True)
  return params, {"path": str(npz), "sha256": io.file_sha256(npz)}


def resumable_checkpoint(ckpt_dir: pathlib.Path, fingerprint: str,
                         steps_per_epoch: int):
  """(meta, npz) of the newest checkpoint this run may resume, or None.

  A checkpoint of another fingerprint (other config or data) or another epoch
  size is never resumed: mixing two runs would silently corrupt both.
  """
  found = checkpoint.latest(ckpt_dir)
  if found is None:
    return None
  meta, _ = found
  if meta.get("fingerprint") != fingerprint:
    warn(f"checkpoints in {ckpt_dir} belong to another config/data "
         f"(fingerprint {meta.get('fingerprint')} != {fingerprint}); starting fresh")
    return None
  if meta.get("steps_per_epoch") != steps_per_epoch:
    warn(f"checkpoints in {ckpt_dir} use {meta.get('steps_per_epoch')} steps per "
         f"epoch, this config {steps_per_epoch}; starting fresh")
    return None
  return found


class _TimeBudgetReached(Exception):
  """Raised from the progress callback at the first logged step past the
  checkpoint where `train.max_minutes` ran out."""

  def __init__(self, step: int):
    super().__init__(f"time budget reached at step {step}")
    self.step = step


def _set_aside(out_dir: pathlib.Path) -> None:
  """Moves a previous run's checkpoints and logs to `<out>/previous/` (one kept)."""
  import shutil
  old = [out_dir / n for n in ("checkpoints", "metrics.jsonl", "tb")
         if (out_dir / n).exists()]
  if not old:
    return
  prev = out_dir / "previous"
  shutil.rmtree(prev, ignore_errors=True)
  prev.mkdir()
  for p in old:
    os.replace(p, prev / p.name)


def train(env, cfg: cfglib.ConfigDict, out_dir: io.PathLike, *,
          wrap_env_fn: Callable[..., Any] | None = None,
          resume: bool = True,
          fingerprint: str = "",
          obs_layout: dict[str, Any] | None = None,
          on_checkpoint: Callable[[int], None] | None = None,
          policy_params_hook: Callable[[int, Any], None] | None = None,
          ) -> TrainResult:
  """Trains a PPO teacher on `env`, checkpointing and resuming in `out_dir`.

  Args:
    env: an unwrapped env (`reset(rng)`, `step(state, action)`, dict obs with
      the config's policy/value keys).
    cfg: the full config (`train.config.default_config`).
    out_dir: the run's `train/` folder: config.json, checkpoints/, tb/,
      metrics.jsonl, curves.png, policy/.
    wrap_env_fn: Brax training wrapper (`envs.wrap_for_brax_training` for
      Playground-style envs; None: Brax's own, for envs with `pipeline_state`).
    resume: continue from the newest checkpoint of the same fingerprint.
    fingerprint: identifies the training inputs; checkpoints of another
      fingerprint are never resumed.
    obs_layout: optional description of the observation vector, exported.
    on_checkpoint: called with the global step after each checkpoint.
    policy_params_hook: called with (global step, params) whenever Brax hands
      over parameters (also once at the start of every segment).

  Returns:
    TrainResult with the final params and Brax's `make_policy`.
  """
  from second_grasp_jax.train import export
  out_dir = pathlib.Path(out_dir)
  out_dir.mkdir(parents=True, exist_ok=True)
  ckpt_dir = out_dir / "checkpoints"
  io.write_text(out_dir / "config.json", cfglib.to_json(cfg) + "\n")

  n_dev = jax.local_device_count()
  if cfg.ppo.max_devices_per_host:
    n_dev = min(n_dev, cfg.ppo.max_devices_per_host)
  if cfg.ppo.num_envs % n_dev:
    raise ValueError(f"ppo.num_envs={cfg.ppo.num_envs} must be divisible by the "
                     f"{n_dev} local devices Brax will pmap over")

  obs_shapes, action_size = observation_shapes(env)
  for key in (cfg.network.policy_obs_key, cfg.network.value_obs_key):
    if not isinstance(obs_shapes, dict) or key not in obs_shapes:
      raise ValueError(f"env observation has no key {key!r} "
                       f"(network.policy_obs_key/value_obs_key); it has "
                       f"{list(obs_shapes) if isinstance(obs_shapes, dict) else obs_shapes}")
  template = param_template(cfg, obs_shapes, action_size)
  make_policy = make_inference_fn(cfg, obs_shapes, action_size)
  steps_per_epoch, n_epochs = epoch_plan(cfg)
  total = steps_per_epoch * n_epochs

  restored, offset, prior_time = None, 0, 0.0
  initial = None  # train.init_from's parameters (a fresh run only)
  init_record = None  # where they came from, kept by every checkpoint and export
  found = resumable_checkpoint(ckpt_dir, fingerprint, steps_per_epoch) if resume else None
  if found is not None:
    meta, npz = found
    restored = checkpoint.load(npz, template)
    offset, prior_time = int(meta["step"]), float(meta.get("time_s", 0.0))
    init_record = meta.get("init_from")
    print(f"resuming from {npz.name} (step {offset})", flush=True)
    _truncate_jsonl(out_dir / "metrics.jsonl", offset)
  else:
    # Loaded before the folder is set aside, which could move the file away.
    initial, init_record = initial_params(cfg, template, obs_layout)
    _set_aside(out_dir)

  epochs_done = offset // steps_per_epoch
  remaining = n_epochs - epochs_done
  log = _RunLog(out_dir, total, offset, prior_time, cfg.train.success_metric)
  git_rev = checkpoint.git_revision()
  start_params = restored if restored is not None else initial  # None: random init
  final_params = start_params
  # Wall-clock budget over all segments (compile included): training stops at
  # the first checkpoint past it and exports that policy.
  budget_s = 60.0 * float(cfg.train.max_minutes)
  over_budget = lambda: budget_s > 0 and log.elapsed_s() >= budget_s
  stopped_at = None
  pending_stop = None  # the checkpoint step past the budget, until it is logged

  def progress_fn(local_step, metrics):
    # Brax hands over a checkpoint's params before it evaluates and logs that
    # step, so the stop waits for the log line of the same step.
    log(local_step, metrics)
    if pending_stop is not None and offset + int(local_step) >= pending_stop:
      raise _TimeBudgetReached(pending_stop)

  def policy_params_fn(local_step, _make_policy, params):
    nonlocal final_params, pending_stop
    step = offset + int(local_step)
    final_params = params
    if policy_params_hook is not None:
      policy_params_hook(step, params)
    if local_step == 0:
      return  # the segment's starting point: already saved (or random init)
    meta = {"fingerprint": fingerprint, "git_revision": git_rev,
            "config": cfg.to_dict(), "init_from": init_record,
            "steps_per_epoch": steps_per_epoch,
            "num_epochs": n_epochs, "time_s": log.elapsed_s(),
            "metrics": {k: v for k, v in log.last.items()}}
    checkpoint.save(ckpt_dir, step, params, meta,
                    keep=cfg.train.keep_checkpoints)
    if on_checkpoint is not None:
      on_checkpoint(step)
    if over_budget():
      pending_stop = step

  metrics: dict[str, float] = {}
  try:
    if remaining > 0 and restored is not None and over_budget():
      stopped_at = offset
      print(f"train.max_minutes={cfg.train.max_minutes} already spent "
            f"({log.elapsed_s() / 60:.1f} min, step {offset})", flush=True)
    elif remaining > 0:
      kwargs = brax_kwargs(cfg)
      log_every = cfg.train.log_every_steps or max(
          total // 50, env_steps_per_training_step(cfg.ppo))
      _, params, metrics = brax_ppo.train(
          environment=with_success_event(env, cfg.train.success_metric),
          num_timesteps=remaining * steps_per_epoch,
          num_evals=remaining + 1,
          seed=int(cfg.seed) + epochs_done,
          wrap_env_fn=wrap_env_fn,
          progress_fn=progress_fn,
          policy_params_fn=policy_params_fn,
          restore_params=start_params,
          training_metrics_steps=log_every,
          **kwargs)
      final_params = params
    else:
      print(f"training already complete ({offset} steps)", flush=True)
  except _TimeBudgetReached as stop:
    stopped_at = stop.step
    print(f"train.max_minutes={cfg.train.max_minutes} reached after "
          f"{log.elapsed_s() / 60:.1f} min at step {stopped_at} of {total}; "
          "exporting that checkpoint's policy", flush=True)
  finally:
    log.close()
  if stopped_at is not None and stopped_at >= total:
    stopped_at = None  # the run ended anyway
  trained_steps = total if stopped_at is None else stopped_at

  from second_grasp_jax.train import curves
  curves.plot(out_dir / "metrics.jsonl", out_dir / "curves.png")
  export.export_policy(out_dir / "policy", final_params, cfg, obs_shapes,
                       action_size, obs_layout=obs_layout,
                       extra={"fingerprint": fingerprint, "git_revision": git_rev,
                              "init_from": init_record,
                              "num_steps": trained_steps,
                              "planned_steps": total,
                              "stopped_at_time_budget": stopped_at is not None,
                              "device": jax.devices()[0].device_kind,
                              "hardware": hardware(),
                              "num_devices": n_dev})
  metrics = {k: float(np.mean(np.asarray(v))) for k, v in (metrics or {}).items()
             if np.asarray(v).size}
  return TrainResult(params=final_params, make_policy=make_policy,
                     num_steps=trained_steps, metrics=metrics or dict(log.last),
                     out_dir=out_dir)
