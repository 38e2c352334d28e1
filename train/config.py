"""The one training/pipeline config: data stages, env, PPO, networks, eval.

`default_config(preset)` returns a locked `ConfigDict` for a preset:

- `cpu-smoke`: the embedded default of `make train`; a handful of procedural
  objects, a few thousand PPO steps. The whole pipeline, compile included,
  finishes on a 2-core CPU in minutes and leaves a checkpoint, an exported policy
  and an evaluation report. Its numbers mean nothing beyond "it runs".
- `gpu`: the real run (one or more GPUs): 8192 envs, unroll 20, Playground-like
  PPO hyperparameters (peers.md), (512, 256, 128) policy.

Override any value by dotted key: `--set ppo.num_envs=4096`. The PPO section's
keys are Brax's own `ppo.train` argument names, so `ppo.brax_kwargs` maps them
one to one in a single place.
"""

from __future__ import annotations

import importlib
from typing import Any

from second_grasp_jax import config as cfglib

PRESETS = ("cpu-smoke", "gpu")

# Stage configs are owned by their stages; they are embedded here (when the stage
# is installed) so that `--set contact.<key>=...` reaches them and so that their
# values enter the stage fingerprints.
_STAGE_DEFAULTS = {
    "render": ("second_grasp_jax.contact.render", "default_config"),
    "contact": ("second_grasp_jax.contact.maps", "default_config"),
    "ik": ("second_grasp_jax.ik.pipeline", "default_config"),
}


def _stage_default(name: str) -> dict[str, Any]:
  module_name, attr = _STAGE_DEFAULTS[name]
  try:
    module = importlib.import_module(module_name)
  except ModuleNotFoundError as e:
    if e.name and module_name.startswith(e.name):
      return {}  # the stage has not landed in this checkout
    raise
  fn = getattr(module, attr, None)
  return fn().to_dict() if fn is not None else {}


def _base() -> dict[str, Any]:
  return {
      "name": "base",
      "seed": 0,
      "hand": "shadow",
      "objects": {
          # Procedural objects (objects.make_dataset) unless `import_dir` is set.
          "n_per_category": 1,
          "seed": 0,
          "categories": (),  # empty: every category
          "import_dir": "",  # a folder of user meshes (objects.import_meshes)
          "import_scale": 0.0,  # 0: keep the importer's default scaling
          # The split recorded for imported meshes; "": "train" when the run
          # trains on them (`make train OBJECTS=DIR`), "test_unseen" for
          # `make eval OBJECTS=DIR`.
          "import_split": "",
          # The importer's imports.scale_extent ("": its default, half the
          # bounding-box diagonal set to import_scale or a seeded paper scale;
          # "native": keep the meshes' own size in metres, only centred).
          "import_scale_extent": "",
          "workers": 1,  # processes for make_dataset (CoACD dominates)
          # The objects stage's collision.split_min_gain: cut a piece's box when
          # one plane saves this share of the object's box volume (0: off).
          "collision_split_min_gain": 0.0,
          # The objects stage's collision.handle_arcs: cut each loop handle (a
          # mug's, a kettle's) into this many pieces (2 to its max_pieces - 1,
          # so 2-7) along its curve so its boxes leave the loop open to a
          # finger (0: off).
          "collision_handle_arcs": 0,
      },
      "render": _stage_default("render"),
      "contact": _stage_default("contact"),
      "ik": _stage_default("ik"),
      "env": {
          # envs.load name; "": the env of `hand` (ShadowLift, AllegroLift,
          # LeapLift), so `--set hand=allegro` alone trains the Allegro hand.
          "name": "",
          # Extra dotted overrides of the env's own config, "key=value" strings.
          "overrides": (),
      },
      # The paper's guidance switches (its ablation table). contact_points picks
      # the contact-map point set the IK and the env use: "valid" (full SGCR),
      # "valid_semantic" (cross-view refinement only, no local-convexity step),
      # "valid_raw" (the lifted proposal masks).
      "guidance": {
          "pose_reward": True,
          "contact_reward": True,
          "contact_points": "valid",
      },
      "ppo": {
          # Brax ppo.train argument names (see ppo.brax_kwargs).
          "num_timesteps": 1_000_000,
          "num_envs": 256,
          "episode_length": 200,
          "action_repeat": 1,
          "unroll_length": 20,
          "batch_size": 256,
          "num_minibatches": 8,
          "num_updates_per_batch": 4,
          "learning_rate": 3e-4,
          "entropy_cost": 1e-2,
          "discounting": 0.99,
          "gae_lambda": 0.95,
          "clipping_epsilon": 0.2,
          "reward_scaling": 1.0,
          "normalize_observations": True,
          "max_grad_norm": 1.0,
          "vf_loss_coefficient": 0.5,
          "normalize_advantage": True,
          "bootstrap_on_timeout": False,
          # "" (constant) or "ADAPTIVE_KL" (UniDexGrasp's adaptive schedule).
          "learning_rate_schedule": "",
          "desired_kl": 0.016,
          "num_resets_per_eval": 0,
          "max_devices_per_host": 0,  # 0: every local device
      },
      "network": {
          "policy_hidden_layer_sizes": (512, 256, 128),
          "value_hidden_layer_sizes": (512, 256, 128),
          "activation": "swish",  # swish | elu | relu | tanh
          "policy_obs_key": "state",
          "value_obs_key": "privileged_state",
      },
      "train": {
          # Checkpoints are written every num_timesteps / num_checkpoints steps
          # (one Brax "epoch"); a killed run loses at most one interval.
          "num_checkpoints": 10,
          "keep_checkpoints": 3,
          # Progress/TensorBoard logging interval in env steps (0: 1/50 of the run).
          "log_every_steps": 0,
          # The env's sticky success flag (metrics); training adds
          # `<name>_event` (1 on the step it turns on), whose episode mean is
          # the training success rate logged as episode/success_rate.
          "success_metric": "success",
          # Wall-clock budget of the PPO stage in minutes, compile and resumed
          # segments included (0: none). Training stops at the first checkpoint
          # past it and exports that policy; a larger budget resumes the run.
          "max_minutes": 0.0,
          # Fine-tuning: a fresh run (step 0, its own schedule) whose
          # parameters (normaliser, policy, value) start from this checkpoint:
          # a step_*.npz, or the newest one of a checkpoints/, train/ or run
          # folder (checkpoint.resolve). The networks must match. "" = random init.
          "init_from": "",
      },
      "eval": {
          "splits": ("train", "test_seen", "test_unseen"),
          "seeds": (0, 1),
          "episodes_per_object": 4,  # per (object, intent) and seed
          "max_envs": 256,  # rollouts per jitted batch
          "success_radius": 0.05,  # m, object to lift goal
          "success_steps": 20,  # consecutive steps (the paper's rule)
          "isr_threshold": 0.04,  # m, SAD threshold of ISR
          # m: an object that rose more than this above its first-step height
          # counts as lifted in the failure breakdown (metrics.outcomes)
          "lift_threshold": 0.05,
          # Diagnosis (train.envio.eval_env): every object at this uniform size
          # (mass x s^3) and mass factor, only these categories (empty: all).
          "object_scale": 1.0,
          "mass_scale": 1.0,
          # > 0 (m): objects larger than this half diagonal are evaluated
          # scaled down to it first; 0.15 is the paper's protocol (objects
          # rescaled to 6-15 cm), 0 evaluates them as made.
          "max_extent": 0.0,
          # > 0 (m): every object evaluated scaled, up or down, to exactly this
          # half diagonal, e.g. one of the paper's DexGraspNet scale factors
          # 0.06, 0.08, 0.10, 0.12, 0.15 (scripts/size_sweep.py --paper runs
          # all five); exclusive with max_extent.
          "fit_extent": 0.0,
          "categories": (),
          # The physics to evaluate under ("": the env's; "jax", "warp", or
          # "c": MuJoCo's C engine, the reference both MJX impls approximate).
          "impl": "",
          "confidence": 0.95,
          "bootstrap_samples": 2000,
          "num_videos": 2,
          "video_fps": 30,
          "video_size": (240, 320),  # (H, W)
      },
      "ablate": {
          # Variant name -> dotted overrides of this config.
          "variants": {
              "task_only": ("guidance.pose_reward=False",
                            "guidance.contact_reward=False",
                            "guidance.contact_points=valid_semantic"),
              "pseudo_pose": ("guidance.contact_reward=False",
                              "guidance.contact_points=valid_semantic"),
              "contact_map": ("guidance.contact_points=valid_semantic",),
              "sgcr": (),
          },
          # Row order of the table (the paper's); variants not listed follow.
          "order": ("task_only", "pseudo_pose", "contact_map", "sgcr"),
          "num_timesteps": 0,  # 0: the preset's ppo.num_timesteps
      },
  }


def _cpu_smoke(d: dict[str, Any]) -> None:
  d["name"] = "cpu-smoke"
  # Two seen categories (train + test_seen instances) and one unseen.
  d["objects"].update(n_per_category=2, categories=("mug", "bottle", "kettle"))
  # The whole pipeline, compile included, must fit 15 minutes on 2 CPU cores:
  # the MJX step dominates, so the smoke run trains 1024 env steps only.
  d["ppo"].update(num_timesteps=1024, num_envs=8, episode_length=48,
                  unroll_length=8, batch_size=8, num_minibatches=4,
                  num_updates_per_batch=2)
  d["network"].update(policy_hidden_layer_sizes=(64, 64),
                      value_hidden_layer_sizes=(64, 64))
  d["train"].update(num_checkpoints=2)
  d["eval"].update(seeds=(0,), episodes_per_object=1, max_envs=8,
                   num_videos=1, video_size=(240, 320))
  d["ablate"].update(num_timesteps=512)
  if "batch_size" in d["ik"]:  # a few dozen rows: do not pad them to 1024
    d["ik"]["batch_size"] = 32


def _gpu(d: dict[str, Any]) -> None:
  d["name"] = "gpu"
  d["objects"].update(n_per_category=20, workers=8)
  # MuJoCo Warp on the GPU (impl="jax" stays the CPU default); contacts are
  # allocated for envs.lift's default warp.max_worlds, >= num_envs below.
  # Mass randomisation x [0.5, 3] (log-uniform, per world; evaluation uses the
  # true masses): the seen categories weigh 0.02-0.54 kg, household objects
  # (the unseen kettles: 1.2-1.5 kg) more. Each training row also comes at
  # x0.8, x1.25 and x1.5 size (constant density): the 5.2-minute policy failed
  # on the unseen kettles for their size, not their mass (docs/benchmarks/
  # train.md), and a jar or can at x1.5 is kettle-sized.
  # Half the training worlds start at the pseudo pose's wrist (the paper's
  # IK-derived initial hand pose; evaluation always starts at the default
  # pose), the goal bonus is paid again weighted by how close the fingertips
  # hold the requested part (reward.intent), and the actor sees that part
  # relative to the hand: on one H200 at 9 minutes these lifted unseen GSR
  # from 77 to 88 % and unseen ISR from 48 to 65 % (docs/benchmarks/train.md).
  d["env"].update(overrides=("impl=warp", "randomize.mass_scale=(0.5, 3.0)",
                             "randomize.object_scales=(0.8, 1.0, 1.25, 1.5)",
                             "randomize.pseudo_pose_reset=0.5",
                             "reward.intent=2.0",
                             "observation.region_in_world=True"))
  # Playground LEAP-like settings (peers.md): 8192 envs, unroll 20-40, 32
  # minibatches, 4 updates per batch, gamma 0.99, lr 3e-4, entropy 1e-2.
  d["ppo"].update(num_timesteps=400_000_000, num_envs=8192, episode_length=200,
                  unroll_length=20, batch_size=256, num_minibatches=32,
                  num_updates_per_batch=4)
  d["network"].update(policy_hidden_layer_sizes=(512, 256, 128),
                      value_hidden_layer_sizes=(1024, 512, 256))
  d["train"].update(num_checkpoints=40)
  d["eval"].update(seeds=(0, 1, 2), episodes_per_object=16, max_envs=4096,
                   num_videos=4)
  d["ablate"].update(num_timesteps=100_000_000)


def default_config(preset: str = "cpu-smoke") -> cfglib.ConfigDict:
  """Returns the locked config of a preset.

  Raises:
    ValueError: naming `preset` when it is not one of PRESETS.
  """
  if preset not in PRESETS:
    raise ValueError(f"unknown config preset {preset!r}; presets: {PRESETS}")
  d = _base()
  {"cpu-smoke": _cpu_smoke, "gpu": _gpu}[preset](d)
  return cfglib.locked(d)


def _deep_update(base: dict[str, Any], saved: dict[str, Any]) -> dict[str, Any]:
  """`base` with `saved`'s values over it, section by section (new dict)."""
  out = dict(base)
  for key, value in saved.items():
    # ablate.variants is a user mapping, not a section: the saved one wins whole
    if (key != "variants" and isinstance(value, dict)
        and isinstance(out.get(key), dict)):
      out[key] = _deep_update(out[key], value)
    else:
      out[key] = value
  return out


def load(preset_or_path: str, overrides=None) -> cfglib.ConfigDict:
  """A preset name, a saved config.json or an exported policy.json (the config
  it was trained with), with dotted overrides applied."""
  if preset_or_path.endswith(".json"):
    from second_grasp_jax import io
    saved = io.read_json(preset_or_path)
    if str(saved.get("format", "")).startswith("second-grasp-policy/"):
      saved = saved["config"]
    # On top of its preset's defaults: keys added since it was saved exist
    # (with their defaults), so --set reaches them.
    preset = saved.get("name") if saved.get("name") in PRESETS else "cpu-smoke"
    base = cfglib.from_dict(_deep_update(default_config(preset).to_dict(), saved))
  else:
    base = default_config(preset_or_path)
  cfg = cfglib.apply_overrides(base, overrides)
  validate(cfg)
  return cfg


def validate(cfg: cfglib.ConfigDict) -> None:
  """Checks the PPO batch arithmetic Brax asserts on, with readable errors.

  Raises:
    ValueError: naming the offending keys.
  """
  p = cfg.ppo
  for key in ("num_envs", "batch_size", "num_minibatches", "unroll_length",
              "episode_length", "num_timesteps"):
    if int(p[key]) <= 0:
      raise ValueError(f"ppo.{key} must be positive, got {p[key]}")
  if (p.batch_size * p.num_minibatches) % p.num_envs:
    raise ValueError(
        f"ppo.batch_size * ppo.num_minibatches ({p.batch_size} * "
        f"{p.num_minibatches}) must be a multiple of ppo.num_envs ({p.num_envs})")
  if cfg.train.num_checkpoints < 1:
    raise ValueError("train.num_checkpoints must be >= 1")
  # the objects stage checks it too, but only once it runs, by its own key
  from second_grasp_jax.objects import collision, dataset
  collision.check_handle_arcs(cfg.objects.collision_handle_arcs,
                              dataset.default_config().collision.max_pieces,
                              key="objects.collision_handle_arcs")
  if cfg.network.activation not in ("swish", "elu", "relu", "tanh"):
    raise ValueError(f"network.activation {cfg.network.activation!r} unknown")
  if cfg.guidance.contact_points not in ("valid", "valid_semantic", "valid_raw"):
    raise ValueError(f"guidance.contact_points {cfg.guidance.contact_points!r}: "
                     "use valid | valid_semantic | valid_raw")
  if cfg.eval.success_steps < 1:
    raise ValueError("eval.success_steps must be >= 1")
  if cfg.eval.impl not in ("", "jax", "warp", "c"):
    raise ValueError(f"eval.impl {cfg.eval.impl!r}: use '' (the env's) | jax | warp | c")
  if not cfg.eval.max_extent >= 0:
    raise ValueError(f"eval.max_extent {cfg.eval.max_extent!r}: needs metres >= 0 "
                     "(0: the objects as made)")
  if not cfg.eval.fit_extent >= 0:
    raise ValueError(f"eval.fit_extent {cfg.eval.fit_extent!r}: needs metres >= 0 "
                     "(0: the objects as made)")
  if cfg.eval.fit_extent > 0 and cfg.eval.max_extent > 0:
    raise ValueError("eval.fit_extent and eval.max_extent: set one of them, not both")
