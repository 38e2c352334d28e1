"""The tabletop lifting task with a different object in every world (MJX).

`LiftEnv(config, bank)` follows MuJoCo Playground's contract: `reset(rng) ->
State`, `step(state, action) -> State` on ONE world (vmap for a batch; the Brax
wrappers in `envs.wrapper` do). Each world's object is a row of an `ObjectBank`
(`state.info["object_id"]`), written into the MJX model inside `reset`/`step`,
so under vmap every world simulates its own proxies, mass and inertia.

Action a in [-1, 1]^(6 + d_theta) = (dw, dphi, dtheta): increments of the
position-servo targets of the wrist slides (x `action.wrist_pos_scale` metres),
the wrist hinges (x `action.wrist_rot_scale` rad) and the finger joints
(x `action.joint_scale` of each joint's control range), clipped to the
actuators' control ranges.
"""

from __future__ import annotations

import copy
from typing import Any

from flax import struct
import jax
import jax.numpy as jnp
import mujoco
from mujoco import mjx
import numpy as np

from second_grasp_jax import config as config_lib
from second_grasp_jax.envs import hand as hand_lib
from second_grasp_jax.envs import object_bank as bank_lib
from second_grasp_jax.envs import physics_c
from second_grasp_jax.envs import rewards
from second_grasp_jax.envs import scene as scene_lib
from second_grasp_jax.progress import warn

REWARD_TERMS = ("pose", "contact", "approach", "lift", "goal", "bonus", "intent")
HAND_FOR_ENV = {"ShadowLift": "shadow", "AllegroLift": "allegro",
                "LeapLift": "leap"}


@struct.dataclass
class State:
  """Environment state (one world, or a batch under vmap)."""

  data: mjx.Data
  obs: dict[str, jax.Array]
  reward: jax.Array
  done: jax.Array
  metrics: dict[str, jax.Array]
  info: dict[str, Any]

  def tree_replace(self, params: dict[str, Any]) -> "State":
    new = self
    for k, v in params.items():
      new = _tree_replace(new, k.split("."), v)
    return new


def _tree_replace(base, attr, val):
  if not attr:
    return base
  if len(attr) == 1:
    return base.replace(**{attr[0]: val})
  return base.replace(**{attr[0]: _tree_replace(getattr(base, attr[0]), attr[1:],
                                                val)})


# Model fields `world_model` writes per row that a MuJoCo (C) copy needs; the
# rest (subtree mass, invweights) is recomputed by mj_setConst.
_ROW_FIELDS = ("geom_size", "geom_pos", "geom_quat", "geom_rbound", "body_mass",
               "body_inertia", "body_ipos", "body_iquat")


def default_config(name: str = "ShadowLift") -> config_lib.ConfigDict:
  """The env config (a locked ConfigDict; override with dotted keys)."""
  if name not in HAND_FOR_ENV:
    raise ValueError(f"unknown env {name!r}; known: {sorted(HAND_FOR_ENV)}")
  return config_lib.locked(dict(
      hand=HAND_FOR_ENV[name],
      # "jax" (CPU/GPU), "warp" (MuJoCo Warp, GPU) or "c" (MuJoCo's C engine
      # through a host callback: the reference physics, for evaluation)
      impl="jax",
      # MuJoCo Warp allocates contacts for all worlds at once (naconmax =
      # contacts_per_world * max_worlds) and constraints per world (njmax);
      # what overflows is dropped. A scripted grasp of 8-piece procedural
      # objects reaches 89 contacts / 535 rows in MuJoCo C on the 907 rows of
      # the gpu preset's 300 objects (envs/budget.py; `second-grasp env-check
      # --budget`); 48 / 192 overflowed on the GPU.
      # graph_mode: how Warp's CUDA graphs are captured (warp.JaxCallableGraphMode
      # by name: "none", "jax", "warp", "warp_staged", "warp_staged_ex"). ""
      # is "warp_staged" on a GPU and MJX's default ("jax") on the CPU. MJX's
      # GPU default, "warp", captures a new graph, allocations included,
      # whenever JAX passes new buffer addresses (NVIDIA/warp#989, #1157): a
      # run ran out of Warp memory after 142 M steps on one H100. Under
      # "warp_staged" (copies through fixed buffers) a run went to 294.6 M
      # steps on one H200 with memory flat at 26,073 MiB (docs/gpu.md, the
      # thirty-third and thirty-fourth sessions).
      warp=dict(max_worlds=16384, contacts_per_world=112, njmax=640, graph_mode=""),
      ctrl_dt=1.0 / 60.0,         # 60 Hz control, as the peers
      sim_dt=1.0 / 120.0,         # 2 substeps per control step, as the peers
      episode_length=200,
      integrator="implicitfast",
      # Friction cones: "pyramidal" (the default the policies were trained
      # with) or "elliptic" (MuJoCo's more faithful model; with MuJoCo C the
      # open-loop pseudo-pose lifts rose from 10.7 to 15.7 %, docs/benchmarks/
      # train.md). impratio > 1 stiffens friction against normal force (MuJoCo
      # applies it with either cone; at 10 with elliptic cones the C lifts
      # threw the objects away).
      cone="pyramidal",
      impratio=1.0,
      solver_iterations=4,
      ls_iterations=6,
      max_contact_points=24,      # per condim group (object-table, hand-object)
      max_geom_pairs=12,          # per geom-type group, after a sphere broadphase
      max_boxes=8,                # P: box slots of the object body
      max_points=64,              # contact-map points kept per row
      table_collision="plane",    # "plane" (fast) or "box"
      hand_table_collision=True,
      wrist_hinge_range=6.2832,   # +-rad; widened so palm-down is not at a limit
      # m, world: the wrist z slide's upper limit (the hands package's is 1.0).
      # The hand starts above tall objects (hand_init.object_clearance); at 1.0
      # a 25 cm knife standing on end (x1.25 copies) left it short by 8 cm.
      wrist_z_max=1.4,
      table_friction=1.0,
      object_friction=1.0,
      object_condim=4,
      spawn_height=0.1,           # object origin 0.1 m above the table top
      goal_height=0.3,            # lift goal 0.3 m above the table top
      spawn_xy_noise=0.02,        # metres, uniform
      spawn_yaw_noise=3.14159,    # radians, uniform
      hand_init=dict(
          palm_height=0.22,       # palm centre above the table top (m)
          palm_offset=(0.0, 0.0),  # palm xy offset from the object (m)
          # wrist hinge angles (rx, ry, rz); rx = pi turns the hands package's
          # palm-up zero pose palm-down, fingers along +x
          wrist_rot=(3.14159265, 0.0, 0.0),
          # the hand is raised in worlds whose object would reach within this
          # distance of its lowest geom (tall objects: bottles, hammers)
          object_clearance=0.02,
      ),
      action=dict(
          wrist_pos_scale=0.01,   # m per control step
          wrist_rot_scale=0.05,   # rad per control step
          joint_scale=0.1,        # fraction of the control range per step
      ),
      reward=dict(
          lambda_w=7.0, lambda_phi=2.0, lambda_theta=0.12,
          beta=0.55, beta_c=0.25,
          kappa_decay_steps=80, kappa_floor=0.15,
          region_threshold=0.02,  # fingertip within 2 cm of a contact point ...
          touch_threshold=0.01,   # ... and within 1 cm of the object's surface
          min_fingertips=1,
          lift_height=0.63, high_height=0.80,
          # weights of the terms in the total (the paper: all 1)
          pose=1.0, contact=1.0, approach=1.0, lift=1.0, goal=1.0, bonus=1.0,
          # ours, off as in the paper: the goal bonus again, weighted by
          # exp(-SAD / intent_scale) (rewards.intent_reward)
          intent=0.0, intent_scale=0.02,
          # ours, off: lift, goal and bonus times 1 - g + g exp(-SAD /
          # intent_scale), g in [0, 1] (rewards.intent_gate)
          intent_gate=0.0,
      ),
      # Domain randomisation, drawn per world at reset (a world keeps it across
      # auto-resets, as it keeps its object): the object's mass (and inertia)
      # times a log-uniform factor in [lo, hi]; (1, 1): the objects as made.
      # object_scales: each loaded (object, intent) row is repeated at each of
      # these uniform scales (object_bank.scaled_inputs); (1,): as made.
      # max_scaled_extent > 0 (m): copies whose half bounding-box diagonal
      # would exceed it are left out (object_bank.load); 0: no limit.
      # pseudo_pose_reset: the share of worlds (drawn at reset, kept across
      # auto-resets) whose hand starts at the pseudo pose's wrist orientation
      # and xy (turned with the object's spawn yaw), fingers open, raised until
      # its lowest geom clears the object. The paper
      # speaks of an IK-derived "initial hand pose"; with the default start the
      # guidance terms are near zero (docs/benchmarks/train.md). Training only:
      # evaluation starts every world at the default pose.
      # part_weights: (part, weight) pairs; the training wrapper gives each
      # row worlds in proportion to its part's weight (others weigh 1), e.g.
      # (("handle", 3.0),) trains handle rows on three times the worlds.
      randomize=dict(mass_scale=(1.0, 1.0), object_scales=(1.0,),
                     max_scaled_extent=0.0, pseudo_pose_reset=0.0,
                     part_weights=()),
      # region_in_world: the actor also sees the requested region where the
      # hand is: its centroid relative to the palm, its principal axis in the
      # world frame, each fingertip relative to the centroid and each
      # fingertip's distance to the nearest contact-map point (all from the
      # contact map, which every object has at test time). `contact_region`
      # alone is in the object frame, so the policy would have to learn the
      # rotation by the object's pose. Off: the layout of earlier policies.
      observation=dict(region_in_world=False),
      success=dict(radius=0.05, hold_steps=20),
      bounds=dict(table_margin=0.0, z_min=0.5, z_max=2.0, hand_radius=1.2,
                  max_speed=50.0),
      data=dict(
          objects_dir="", contact_dir="", pseudo_pose_dir="",
          synthetic_objects=16,   # used when no data dirs are given
          seed=0,
          # > 0 (m): objects whose half bounding-box diagonal exceeds it load
          # scaled down to it (the paper rescales its objects to 6-15 cm: 0.15)
          max_extent=0.0,
          # > 0 (m): every object loads scaled, up or down, to exactly this half
          # bounding-box diagonal (one of the paper's scale factors; exclusive
          # with max_extent)
          fit_extent=0.0,
      ),
  ))


WARP_GRAPH_MODES = ("", "none", "jax", "warp", "warp_staged", "warp_staged_ex")


WARP_GPU_ONLY_GRAPH_MODES = ("warp", "warp_staged", "warp_staged_ex")


def warp_graph_mode(name: str, backend: str):
  """`warp.JaxCallableGraphMode` of an `env.warp.graph_mode` name. "" is
  WARP_STAGED on a GPU (see the config's comment) and None on the CPU (MJX
  picks "jax" there).

  Raises:
    ValueError: for a mode Warp captures itself on the CPU backend, where its
      FFI calls refuse it at the first step.
  """
  if not name:
    if backend == "cpu":
      return None
    name = "warp_staged"
  if backend == "cpu" and name in WARP_GPU_ONLY_GRAPH_MODES:
    raise ValueError(f"env config warp.graph_mode={name!r}: Warp captures "
                     "CUDA graphs only on a GPU; on the CPU use '', 'jax' or 'none'")
  import warp  # pylint: disable=g-import-not-at-top  (only with impl="warp")
  return warp.JaxCallableGraphMode[name.upper()]


def validate_config(cfg: config_lib.ConfigDict) -> None:
  """Raises ValueError naming the first bad key."""
  def bad(key, why):
    raise ValueError(f"env config {key}={cfg_get(key)!r}: {why}")

  def cfg_get(key):
    node = cfg
    for p in key.split("."):
      node = node[p]
    return node

  if cfg.hand not in hand_lib.HAND_NAMES:
    bad("hand", f"not one of {hand_lib.HAND_NAMES}")
  if cfg.impl not in ("jax", "warp", "c"):
    bad("impl", "must be 'jax', 'warp' or 'c'")
  if cfg.impl == "c" and cfg.randomize.mass_scale[0] != cfg.randomize.mass_scale[1]:
    bad("randomize.mass_scale", "impl='c' (for evaluation) caches one C model "
        "per row: give one mass factor (lo == hi)")
  for key in ("warp.max_worlds", "warp.contacts_per_world", "warp.njmax"):
    if not cfg_get(key) >= 1:
      bad(key, "must be >= 1")
  if cfg.warp.graph_mode not in WARP_GRAPH_MODES:
    bad("warp.graph_mode", f"not one of {WARP_GRAPH_MODES} ('' = warp_staged on a GPU)")
  if not cfg.wrist_z_max > 0.9:
    bad("wrist_z_max", "must be above the lift goal (> 0.9 m)")
  for key in ("ctrl_dt", "sim_dt"):
    if not cfg_get(key) > 0:
      bad(key, "must be > 0")
  n = cfg.ctrl_dt / cfg.sim_dt
  if abs(n - round(n)) > 1e-6 or round(n) < 1:
    bad("ctrl_dt", f"must be a whole multiple of sim_dt={cfg.sim_dt}")
  if cfg.integrator.lower() not in ("euler", "implicitfast"):
    bad("integrator", "must be 'euler' or 'implicitfast'")
  if cfg.cone not in ("pyramidal", "elliptic"):
    bad("cone", "must be 'pyramidal' or 'elliptic'")
  if not cfg_get("impratio") >= 1.0:
    bad("impratio", "must be >= 1")
  if cfg.table_collision not in ("plane", "box"):
    bad("table_collision", "must be 'plane' or 'box'")
  for key in ("episode_length", "max_boxes", "max_points", "solver_iterations",
              "ls_iterations", "success.hold_steps"):
    if not (isinstance(cfg_get(key), int) and cfg_get(key) >= 1):
      bad(key, "must be an int >= 1")
  if cfg.object_condim not in (1, 3, 4, 6):
    bad("object_condim", "must be 1, 3, 4 or 6")
  if not cfg.success.radius > 0:
    bad("success.radius", "must be > 0")
  if not 0 <= cfg.reward.kappa_floor <= 1:
    bad("reward.kappa_floor", "must be in [0, 1]")
  if not cfg.reward.intent_scale > 0:
    bad("reward.intent_scale", "must be > 0 (m)")
  if not 0.0 <= cfg.reward.intent_gate <= 1.0:
    bad("reward.intent_gate", "must be a share in [0, 1]")
  if len(cfg.hand_init.wrist_rot) != 3:
    bad("hand_init.wrist_rot", "needs 3 angles")
  if not cfg.hand_init.object_clearance >= 0:
    bad("hand_init.object_clearance", "must be >= 0 (m)")
  ms = tuple(cfg.randomize.mass_scale)
  if len(ms) != 2 or not 0 < ms[0] <= ms[1]:
    bad("randomize.mass_scale", "needs (lo, hi) with 0 < lo <= hi")
  if not 0.0 <= cfg.randomize.pseudo_pose_reset <= 1.0:
    bad("randomize.pseudo_pose_reset", "must be a share in [0, 1]")
  scales = tuple(cfg.randomize.object_scales)
  if not scales or not all(isinstance(v, (int, float)) and 0.2 <= v <= 5
                           for v in scales):
    bad("randomize.object_scales", "needs one or more scales in [0.2, 5]")
  if not cfg.data.max_extent >= 0:
    bad("data.max_extent", "must be >= 0 (m; 0: objects as made)")
  if not cfg.data.fit_extent >= 0:
    bad("data.fit_extent", "must be >= 0 (m; 0: objects as made)")
  if cfg.data.fit_extent > 0 and cfg.data.max_extent > 0:
    bad("data.fit_extent", "set it or data.max_extent, not both")
  if not cfg.randomize.max_scaled_extent >= 0:
    bad("randomize.max_scaled_extent", "must be >= 0 (m; 0: no limit)")
  pw = cfg.randomize.part_weights
  if not (isinstance(pw, (tuple, list)) and all(
      isinstance(e, (tuple, list)) and len(e) == 2 and isinstance(e[0], str)
      and isinstance(e[1], (int, float)) and e[1] > 0 for e in pw)):
    bad("randomize.part_weights", "needs (part name, weight > 0) pairs, "
        "e.g. (('handle', 3.0),)")


def wrist_fk(chain: scene_lib.WristChain, q: jax.Array):
  """Forward kinematics of the wrist chain, as mj_kinematics does it.

  Args:
    chain: the chain from the world to the wrist body.
    q: (6,) wrist joint values (slides x, y, z, hinges).

  Returns:
    (pos (3,), quat (4,)) of the wrist body in the chain's root frame (the world,
    or the object frame for a pseudo pose).
  """
  pos = jnp.zeros(3, q.dtype)
  quat = jnp.array([1.0, 0.0, 0.0, 0.0], q.dtype)
  for b in range(len(chain.joints)):
    pos = pos + rewards.quat_rotate(quat, jnp.asarray(chain.body_pos[b], q.dtype))
    quat = rewards.quat_mul(quat, jnp.asarray(chain.body_quat[b], q.dtype))
    for jtype, axis, jpos, k in chain.joints[b]:
      axis = jnp.asarray(axis, q.dtype)
      jpos = jnp.asarray(jpos, q.dtype)
      if jtype == mujoco.mjtJoint.mjJNT_SLIDE:
        pos = pos + rewards.quat_rotate(quat, axis) * q[k]
      elif jtype == mujoco.mjtJoint.mjJNT_HINGE:
        anchor = pos + rewards.quat_rotate(quat, jpos)
        half = 0.5 * q[k]
        qloc = jnp.concatenate([jnp.cos(half)[None], jnp.sin(half) * axis])
        quat = rewards.quat_mul(quat, qloc)
        quat = quat / jnp.linalg.norm(quat)
        pos = anchor - rewards.quat_rotate(quat, jpos)
      else:
        raise ValueError("the wrist chain may only hold slide and hinge joints")
  return pos, quat


def _rot6d(quat: jax.Array) -> jax.Array:
  mat = rewards.quat_to_mat(quat)
  return jnp.concatenate([mat[:, 0], mat[:, 1]])


class LiftEnv:
  """Grasp-and-lift with per-world objects; one world per call (vmap to batch)."""

  def __init__(self, config: config_lib.ConfigDict | None = None,
               bank: bank_lib.ObjectBank | None = None,
               hand: hand_lib.HandInfo | None = None):
    """Builds the scene, the MJX model and the object bank.

    Args:
      config: `default_config(...)` with overrides; validated here.
      bank: an ObjectBank; when None it is loaded from config.data.* dirs, or
        made synthetic (config.data.synthetic_objects rows) if they are empty.
      hand: a HandInfo; when None, `hand.load_hand(config.hand)`.

    Raises:
      ValueError: naming the bad config key or input.
    """
    config = config or default_config()
    validate_config(config)
    self._config = config
    self._hand = hand or hand_lib.load_hand(config.hand)
    self._mj_model, self._idx = scene_lib.build(self._hand, config)
    self._chain = scene_lib.wrist_chain(self._mj_model, self._idx)
    if config.impl == "warp":
      try:
        import mujoco_warp  # noqa: F401  pylint: disable=g-import-not-at-top,unused-import
      except ImportError as e:
        raise ValueError(
            "env.impl='warp' needs MuJoCo Warp, which needs warp-lang: pip "
            "install -e '.[warp]' (warp-lang==1.19.0; fast on a GPU, also runs "
            f"on the CPU), or use impl='jax' ({type(e).__name__}: {e})") from e
    # impl="c": C steps the physics; MJX's jax impl computes the rest.
    mjx_impl = "jax" if config.impl == "c" else config.impl
    warp_args = ({"graph_mode": warp_graph_mode(config.warp.graph_mode,
                                                jax.default_backend())}
                 if mjx_impl == "warp" else {})
    self._mjx_model = mjx.put_model(self._mj_model, impl=mjx_impl, **warp_args)
    self._n_substeps = int(round(config.ctrl_dt / config.sim_dt))
    self._c_substeps = (physics_c.CSubsteps(self.mj_model_for_row, self._n_substeps)
                        if config.impl == "c" else None)
    self.row_names: list[str] = []
    self.skipped: list[str] = []
    nq_hand = len(self._idx.hand_qpos)
    num_tips = len(self._idx.fingertip_sites)
    if bank is None:
      d = config.data
      if d.objects_dir or d.contact_dir or d.pseudo_pose_dir:
        bank, self.row_names, self.skipped = bank_lib.load(
            d.objects_dir, d.contact_dir, d.pseudo_pose_dir, config.max_boxes,
            nq_hand, num_tips, max_points=config.max_points,
            scales=tuple(float(v) for v in config.randomize.object_scales),
            max_scaled_extent=float(config.randomize.max_scaled_extent),
            max_extent=float(d.max_extent), fit_extent=float(d.fit_extent))
      else:
        bank = bank_lib.synthetic(d.synthetic_objects, config.max_boxes, nq_hand,
                                  num_tips, seed=d.seed)
    self._check_bank(bank, nq_hand, num_tips)
    self._bank = bank
    self.row_weights = self._row_weights(bank)
    if not self.row_names:
      self.row_names = [f"row{k}" for k in range(bank.size)]
    self._setup_init_pose()
    self._warn_hand_starts_inside()
    self._pseudo_low = None
    if config.randomize.pseudo_pose_reset > 0:
      self._check_wrist_chain_is_xyz()
      self._pseudo_low = self._pseudo_pose_low()
      self._warn_pseudo_starts_inside()

  def _row_weights(self, bank: bank_lib.ObjectBank) -> np.ndarray | None:
    """(K,) training weights from `randomize.part_weights`; None: all equal."""
    part_weights = tuple(self._config.randomize.part_weights)
    if not part_weights:
      return None
    contact_dir = self._config.data.contact_dir
    parts = (bank_lib.row_parts(contact_dir, np.asarray(bank.object_index),
                                np.asarray(bank.intent_index))
             if contact_dir else [""] * bank.size)
    return bank_lib.part_row_weights(parts, part_weights)

  # --------------------------------------------------------------------------
  # Properties (Playground names).

  @property
  def mj_model(self) -> mujoco.MjModel:
    return self._mj_model

  @property
  def mjx_model(self) -> mjx.Model:
    return self._mjx_model

  @property
  def config(self) -> config_lib.ConfigDict:
    return self._config

  @property
  def bank(self) -> bank_lib.ObjectBank:
    return self._bank

  @property
  def index(self) -> scene_lib.SceneIndex:
    return self._idx

  @property
  def dt(self) -> float:
    return self._config.ctrl_dt

  @property
  def action_size(self) -> int:
    return 6 + len(self._idx.finger_ctrl)

  @property
  def observation_size(self) -> dict[str, tuple[int, ...]]:
    abstract = jax.eval_shape(self.reset, jax.random.PRNGKey(0))
    return jax.tree_util.tree_map(lambda x: x.shape, abstract.obs)

  @property
  def obs_layout(self) -> dict[str, tuple[tuple[str, int, int], ...]]:
    """Per observation key, (name, start, end) slices of its vector."""
    if not hasattr(self, "_layout"):
      jax.eval_shape(self.reset, jax.random.PRNGKey(0))
    out = {}
    for key, parts in self._layout.items():
      start, rows = 0, []
      for name, n in parts:
        rows.append((name, start, start + n))
        start += n
      out[key] = tuple(rows)
    return out

  @property
  def backend(self) -> str:
    return "mjx"

  @property
  def unwrapped(self) -> "LiftEnv":
    return self

  # --------------------------------------------------------------------------
  # Construction helpers.

  def _check_bank(self, bank, nq_hand, num_tips):
    if bank.max_boxes != self._config.max_boxes:
      raise ValueError(f"bank has {bank.max_boxes} box slots but env.max_boxes="
                       f"{self._config.max_boxes}")
    if bank.pseudo_h.shape[1] != nq_hand:
      raise ValueError(f"bank pseudo_h has {bank.pseudo_h.shape[1]} columns; hand "
                       f"{self._hand.name!r} needs 6 + {nq_hand - 6}")
    if bank.fingertip_targets.shape[1] != num_tips:
      raise ValueError(f"bank fingertip_targets has {bank.fingertip_targets.shape[1]}"
                       f" fingers; hand {self._hand.name!r} has {num_tips}")

  def _setup_init_pose(self):
    """Initial qpos/ctrl: open hand, palm `hand_init.palm_height` above the table."""
    m, idx, cfg = self._mj_model, self._idx, self._config
    d = mujoco.MjData(m)
    qpos = m.qpos0.copy()
    jnt_of_qpos = {int(m.jnt_qposadr[j]): j for j in range(m.njnt)}
    for adr in idx.finger_qpos:  # zero clipped into the joint range
      j = jnt_of_qpos[int(adr)]
      lo, hi = m.jnt_range[j] if m.jnt_limited[j] else (-np.inf, np.inf)
      qpos[adr] = np.clip(0.0, lo, hi)
    qpos[idx.wrist_qpos[3:]] = np.asarray(cfg.hand_init.wrist_rot)
    qpos[idx.wrist_qpos[:3]] = 0.0
    d.qpos[:] = qpos
    mujoco.mj_kinematics(m, d)
    top = 2 * scene_lib.TABLE_HALF[2]
    target = np.array([cfg.hand_init.palm_offset[0], cfg.hand_init.palm_offset[1],
                       top + cfg.hand_init.palm_height])
    qpos[idx.wrist_qpos[:3]] = target - d.site_xpos[idx.palm_site]
    d.qpos[:] = qpos
    mujoco.mj_kinematics(m, d)
    err = np.linalg.norm(d.site_xpos[idx.palm_site] - target)
    if err > 0.01:
      raise ValueError(f"hand {self._hand.name!r}: the wrist slides are not "
                       "world-aligned; cannot place the palm (error "
                       f"{err:.3f} m)")
    ctrl = np.zeros(m.nu)
    act_qpos = m.jnt_qposadr[m.actuator_trnid[:, 0]]
    ctrl[:] = qpos[act_qpos]
    ctrl = np.clip(ctrl, m.actuator_ctrlrange[:, 0], m.actuator_ctrlrange[:, 1])
    self._qpos0 = jnp.asarray(qpos, jnp.float32)
    self._ctrl0 = jnp.asarray(ctrl, jnp.float32)
    # The open hand's lowest point above the table top (geom centre minus its
    # bounding radius, conservative), for raising it over tall objects.
    g = np.asarray(idx.hand_geoms)
    self._hand_low = float(np.min(d.geom_xpos[g, 2] - m.geom_rbound[g]) - top)
    z_slide = int(idx.wrist_qpos[2])
    j = jnt_of_qpos[z_slide]
    self._wrist_z_max = float(m.jnt_range[j][1]) if m.jnt_limited[j] else np.inf
    lo, hi = m.actuator_ctrlrange[:, 0], m.actuator_ctrlrange[:, 1]
    self._ctrl_lo = jnp.asarray(lo, jnp.float32)
    self._ctrl_hi = jnp.asarray(hi, jnp.float32)
    scale = np.zeros(m.nu)
    scale[idx.wrist_ctrl[:3]] = cfg.action.wrist_pos_scale
    scale[idx.wrist_ctrl[3:]] = cfg.action.wrist_rot_scale
    scale[idx.finger_ctrl] = cfg.action.joint_scale * (hi - lo)[idx.finger_ctrl]
    self._action_scale = jnp.asarray(scale, jnp.float32)
    # action index -> actuator id (wrist 6, then fingers)
    self._action_to_ctrl = np.concatenate([idx.wrist_ctrl, idx.finger_ctrl])
    self._data0 = self._make_data()

  def _make_data(self) -> mjx.Data:
    cfg = self._config
    if cfg.impl == "warp":
      return mjx.make_data(
          self._mj_model, impl="warp",
          naconmax=cfg.warp.contacts_per_world * cfg.warp.max_worlds,
          njmax=cfg.warp.njmax)
    return mjx.make_data(self._mjx_model)

  # --------------------------------------------------------------------------
  # Per-world model.

  def world_model(self, row: jax.Array,
                  mass_scale: jax.Array | float = 1.0) -> mjx.Model:
    """The MJX model holding bank row `row` as its object (mass times
    `mass_scale`)."""
    return bank_lib.write_object(self._mjx_model, self._bank, row,
                                 self._idx.object_geoms, self._idx.object_body,
                                 self._idx.object_dof, mass_scale)

  def _draw_mass_scale(self, key: jax.Array) -> jax.Array:
    """() log-uniform factor in `randomize.mass_scale`."""
    lo, hi = (float(v) for v in self._config.randomize.mass_scale)
    return jnp.exp(jax.random.uniform(key, (), minval=np.log(lo), maxval=np.log(hi)))

  def mj_model_for_row(self, row: int, mass_scale: float = 1.0) -> mujoco.MjModel:
    """A MuJoCo (C) copy of the scene holding bank row `row` as its object
    (mass times `mass_scale`).

    The object fields come from `world_model`, the one place that writes a
    row into a model; `mj_setConst` recomputes what derives from them. For
    rendering a world and for C-side checks (`envs.budget`).
    """
    world = self.world_model(jnp.asarray(row, jnp.int32), mass_scale)
    m = copy.deepcopy(self._mj_model)
    for field in _ROW_FIELDS:
      getattr(m, field)[:] = np.asarray(getattr(world, field))
    # The compiled object body has its inertial frame on the body frame; a bank
    # row moves it, so C must stop taking that shortcut.
    b = int(self._idx.object_body)
    m.body_sameframe[b] = 0
    m.body_simple[b] = 0
    mujoco.mj_setConst(m, mujoco.MjData(m))
    return m

  # --------------------------------------------------------------------------
  # Reset / step.

  def reset(self, rng: jax.Array) -> State:
    """Resets one world with an object row drawn from `rng`."""
    rng, key = jax.random.split(rng)
    row = jax.random.randint(key, (), 0, self._bank.size)
    return self.reset_with_object(rng, row)

  def _pseudo_pose_low(self) -> jax.Array:
    """(R,) per bank row: the lowest hand point (geom centre minus bounding
    radius) relative to the wrist z slide, with the wrist at the row's pseudo
    pose and the fingers open (MuJoCo C, once; translation-invariant because
    the wrist slides are world-aligned)."""
    m, idx = self._mj_model, self._idx
    d = mujoco.MjData(m)
    g = np.asarray(idx.hand_geoms)
    qpos = np.asarray(self._qpos0, np.float64).copy()
    h = np.asarray(self._bank.pseudo_h, np.float64)
    low = np.empty(len(h), np.float32)
    for r, wrist in enumerate(h[:, :6]):
      qpos[idx.wrist_qpos] = wrist
      d.qpos[:] = qpos
      mujoco.mj_kinematics(m, d)
      low[r] = np.min(d.geom_xpos[g, 2] - m.geom_rbound[g]) - wrist[2]
    return jnp.asarray(low)

  def _warn_pseudo_starts_inside(self) -> None:
    """Names the rows whose pseudo-pose start the wrist z limit keeps too low."""
    rows = jnp.arange(self._bank.size)
    spawn_z, _ = self._spawn_z_and_hand_lift(rows)
    # a turn about z leaves the wrist's height: yaw 0 gives every row's need
    z = self._pseudo_start_z(rows, spawn_z, self._bank.pseudo_h[:, 2] + spawn_z)
    self._warn_short_of_clearing(np.asarray(z), "randomize.pseudo_pose_reset: ")

  def _warn_short_of_clearing(self, wrist_z: np.ndarray, prefix: str = "") -> None:
    """Names the rows whose hand start `wrist_z` (R,) is above the wrist z limit,
    so that the hand starts lower, short of clearing the object."""
    short = wrist_z - self._wrist_z_max
    bad = np.flatnonzero(short > 1e-3)
    if bad.size:
      names = ", ".join(self.row_names[k] for k in bad[:5])
      warn(f"{prefix}{bad.size} bank rows start with the hand up to "
           f"{1000 * short.max():.0f} mm short of clearing the object "
           f"(wrist_z_max={self._wrist_z_max:g} m): {names}"
           + (", ..." if bad.size > 5 else ""))

  def _check_wrist_chain_is_xyz(self) -> None:
    """pseudo_pose_reset composes the object's yaw into the wrist hinges, which
    assumes one wrist body at the origin with slides x, y, z, then hinges x, y,
    z about the origin (every bundled hand)."""
    c = self._chain
    axes = [(int(t), tuple(np.round(a, 9)), tuple(np.round(p, 9)))
            for b in c.joints for t, a, p, _ in b]
    eye = [tuple(float(v) for v in row) for row in np.eye(3)]
    want = ([(int(mujoco.mjtJoint.mjJNT_SLIDE), e, (0.0,) * 3) for e in eye]
            + [(int(mujoco.mjtJoint.mjJNT_HINGE), e, (0.0,) * 3) for e in eye])
    if (len(c.joints) != 1 or np.any(np.asarray(c.body_pos) != 0)
        or np.any(np.asarray(c.body_quat) != [1, 0, 0, 0]) or axes != want):
      raise ValueError(f"env config randomize.pseudo_pose_reset: hand "
                       f"{self._hand.name!r} needs a wrist of slides x, y, z then "
                       "hinges x, y, z at the origin")

  def _yawed_wrist(self, h6: jax.Array, yaw: jax.Array):
    """(6,) wrist joints placing the object-frame pseudo pose `h6` on an object
    turned by `yaw` about z (positions relative to its origin), and whether
    they reach it (False only near the hinges' gimbal lock).

    The hinges give R = Rx(a) Ry(b) Rz(c); Rz(yaw) R is decomposed the same way.
    """
    c, s = jnp.cos(yaw), jnp.sin(yaw)
    rz = jnp.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    _, quat = wrist_fk(self._chain, h6)
    r = rz @ rewards.quat_to_mat(quat)
    angles = jnp.stack([jnp.arctan2(-r[1, 2], r[2, 2]),
                        jnp.arctan2(r[0, 2], jnp.hypot(r[0, 0], r[0, 1])),
                        jnp.arctan2(-r[0, 1], r[0, 0])])
    q = jnp.concatenate([rz @ h6[:3], angles])
    yaw_quat = jnp.array([jnp.cos(yaw / 2), 0.0, 0.0, jnp.sin(yaw / 2)])
    _, got = wrist_fk(self._chain, q)
    ok = rewards.rotation_angle(got, rewards.quat_mul(yaw_quat, quat)) < 1e-3
    return q, ok

  def _pseudo_start_z(self, row, spawn_z, wrist_z):
    """Wrist z slide of a pseudo-pose start (before the z limit): `wrist_z`,
    raised until the open hand's lowest geom clears the object's top."""
    clear = spawn_z + self._bank.top[row] + self._config.hand_init.object_clearance
    return wrist_z + jnp.maximum(0.0, clear - (wrist_z + self._pseudo_low[row]))

  def _pseudo_pose_start(self, row, obj_pos, yaw, qpos, ctrl):
    """qpos/ctrl with the wrist at the row's pseudo pose on the object at
    `obj_pos` turned by `yaw`, raised until the open hand clears the object's
    top, and whether the hinges reach that orientation."""
    idx = self._idx
    wrist, ok = self._yawed_wrist(self._bank.pseudo_h[row, :6], yaw)
    # a turn about z leaves every geom's height, so _pseudo_low still holds
    wrist = wrist.at[:3].add(obj_pos)
    z = self._pseudo_start_z(row, obj_pos[2], wrist[2])
    wrist = wrist.at[2].set(jnp.minimum(z, self._wrist_z_max))
    qpos = qpos.at[idx.wrist_qpos].set(wrist)
    lo, hi = self._ctrl_lo[idx.wrist_ctrl], self._ctrl_hi[idx.wrist_ctrl]
    ctrl = ctrl.at[idx.wrist_ctrl].set(jnp.clip(wrist, lo, hi))
    return qpos, ctrl, ok

  def _spawn_z_and_hand_lift(self, row):
    """(spawn z of the object's origin, rise of the hand's start) for bank rows.

    The origin starts `spawn_height` above the table top, higher if the object
    would otherwise start less than 1 cm above it. The hand rises where the
    object's top would come within `hand_init.object_clearance` of the open
    hand's lowest point (no start inside the object). `row`: () or (R,) ints.
    """
    cfg = self._config
    top = 2 * scene_lib.TABLE_HALF[2]
    spawn_z = top + jnp.maximum(cfg.spawn_height, 0.01 - self._bank.bottom[row])
    lift = jnp.maximum(0.0, spawn_z + self._bank.top[row]
                       + cfg.hand_init.object_clearance - (top + self._hand_low))
    return spawn_z, lift

  def _warn_hand_starts_inside(self) -> None:
    """Names the rows whose hand start the wrist z limit keeps too low."""
    _, lift = self._spawn_z_and_hand_lift(jnp.arange(self._bank.size))
    z0 = float(self._qpos0[self._idx.wrist_qpos[2]])
    self._warn_short_of_clearing(np.asarray(z0 + lift))

  def reset_with_object(self, rng: jax.Array, row: jax.Array) -> State:
    """Resets one world holding bank row `row` (() int32)."""
    cfg = self._config
    idx = self._idx
    row = jnp.asarray(row, jnp.int32)
    rng, k_xy, k_yaw, k_mass = jax.random.split(rng, 4)
    mass_scale = self._draw_mass_scale(k_mass)
    model = self.world_model(row, mass_scale)
    xy = jax.random.uniform(k_xy, (2,), minval=-cfg.spawn_xy_noise,
                            maxval=cfg.spawn_xy_noise)
    yaw = jax.random.uniform(k_yaw, (), minval=-cfg.spawn_yaw_noise,
                             maxval=cfg.spawn_yaw_noise)
    spawn_z, lift = self._spawn_z_and_hand_lift(row)
    obj_pos = jnp.stack([xy[0], xy[1], spawn_z])
    obj_quat = jnp.array([jnp.cos(yaw / 2), 0.0, 0.0, jnp.sin(yaw / 2)])
    qpos = self._qpos0
    qpos = qpos.at[idx.object_qpos:idx.object_qpos + 3].set(obj_pos)
    qpos = qpos.at[idx.object_qpos + 3:idx.object_qpos + 7].set(obj_quat)
    qpos = qpos.at[idx.wrist_qpos[:2]].add(xy)  # the hand follows the object
    ctrl = self._ctrl0.at[idx.wrist_ctrl[:2]].add(xy)
    z = jnp.minimum(qpos[idx.wrist_qpos[2]] + lift, self._wrist_z_max)
    qpos = qpos.at[idx.wrist_qpos[2]].set(z)
    ctrl = ctrl.at[idx.wrist_ctrl[2]].set(
        jnp.clip(z, self._ctrl_lo[idx.wrist_ctrl[2]], self._ctrl_hi[idx.wrist_ctrl[2]]))
    pseudo_share = float(cfg.randomize.pseudo_pose_reset)
    if pseudo_share > 0:  # static: the default graph is unchanged
      rng, k_pp = jax.random.split(rng)
      q_pp, c_pp, reached = self._pseudo_pose_start(row, obj_pos, yaw, qpos, ctrl)
      # where the hinges cannot reach the pose: the default start
      from_pseudo = (jax.random.uniform(k_pp) < pseudo_share) & reached
      qpos = jnp.where(from_pseudo, q_pp, qpos)
      ctrl = jnp.where(from_pseudo, c_pp, ctrl)
    data = self._data0.replace(qpos=qpos, qvel=jnp.zeros_like(self._data0.qvel),
                               ctrl=ctrl)
    # Kinematics is all the observation needs (step runs the full pipeline);
    # it keeps reset cheap to compile. MuJoCo Warp gets the full forward.
    if cfg.impl != "warp":
      data = mjx.kinematics(model, data)
    else:
      data = mjx.forward(model, data)
    goal = jnp.array([xy[0], xy[1], 2 * scene_lib.TABLE_HALF[2] + cfg.goal_height])
    n_fingers = len(idx.finger_ctrl)
    info = {
        "rng": rng,
        "object_id": row,
        "mass_scale": mass_scale,
        "goal": goal,
        "qpos0": qpos,
        "ctrl0": ctrl,
        "t": jnp.zeros((), jnp.float32),
        "hold_steps": jnp.zeros(()),
        "success": jnp.zeros(()),
        "success_latched": jnp.zeros(()),
        "sad": jnp.zeros(()),
        "sad_at_success": jnp.full((), -1.0, jnp.float32),  # -1: none yet
        "goal_dist": jnp.zeros(()),
        "theta": qpos[idx.finger_qpos],
        "theta_at_success": jnp.zeros(n_fingers),
        "last_action": jnp.zeros(self.action_size),
        "nan_resets": jnp.zeros(()),
    }
    quantities = self._quantities(data, info)
    info["goal_dist"] = quantities["goal_dist"]
    obs = self._observe(data, info, quantities)
    metrics = {f"reward/{k}": jnp.zeros(()) for k in REWARD_TERMS}
    metrics.update({
        "reward/track": jnp.zeros(()), "track/dw": jnp.zeros(()),
        "track/dphi": jnp.zeros(()), "track/dtheta": jnp.zeros(()),
        "contact/b": jnp.zeros(()), "contact/sad": jnp.zeros(()),
        "success": jnp.zeros(()), "success_latched": jnp.zeros(()),
        "object_height": jnp.zeros(()), "nan_resets": jnp.zeros(()),
        "goal_dist": jnp.zeros(()),
    })
    return State(data, obs, jnp.zeros(()), jnp.zeros(()), metrics, info)

  def step(self, state: State, action: jax.Array) -> State:
    """Advances one world by one control step (ctrl_dt / sim_dt substeps)."""
    cfg = self._config
    idx = self._idx
    info = dict(state.info)
    row = info["object_id"]
    model = self.world_model(row, info["mass_scale"])
    action = jnp.clip(jnp.nan_to_num(action), -1.0, 1.0)
    data = state.data
    ctrl = data.ctrl.at[self._action_to_ctrl].add(
        action * self._action_scale[self._action_to_ctrl])
    ctrl = jnp.clip(ctrl, self._ctrl_lo, self._ctrl_hi)
    data = data.replace(ctrl=ctrl)
    if self._c_substeps is not None:
      data = physics_c.step(self._c_substeps, model, data, row, info["mass_scale"])
    else:
      data = jax.lax.fori_loop(0, self._n_substeps,
                               lambda _, d: mjx.step(model, d), data)

    q = self._quantities(data, info)
    terms, extras = self._reward_terms(q, info, action)
    rc = cfg.reward
    reward = sum(getattr(rc, k) * terms[k] for k in REWARD_TERMS)

    hold, success, latched = rewards.success_update(
        info["hold_steps"], info["success"], info["success_latched"],
        q["goal_dist"], cfg.success.radius, cfg.success.hold_steps)
    first_success = (success > 0) & (info["success"] <= 0)
    theta = data.qpos[idx.finger_qpos]
    info.update(
        t=info["t"] + 1.0, hold_steps=hold, success=success,
        success_latched=latched, sad=extras["sad"], theta=theta,
        goal_dist=q["goal_dist"],
        sad_at_success=jnp.where(first_success, extras["sad"],
                                 info["sad_at_success"]),
        theta_at_success=jnp.where(first_success, theta,
                                   info["theta_at_success"]),
        last_action=action)

    bad = self._is_bad(data, q)
    obs = self._observe(data, info, q)
    obs = jax.tree_util.tree_map(
        lambda x: jnp.where(bad, 0.0, jnp.nan_to_num(x, posinf=0.0, neginf=0.0)),
        obs)
    reward = jnp.where(bad, 0.0, reward)
    data, info = self._reset_bad(data, info, bad)

    metrics = {f"reward/{k}": jnp.where(bad, 0.0, getattr(rc, k) * terms[k])
               for k in REWARD_TERMS}
    metrics.update({
        "reward/track": extras["track"], "track/dw": extras["dw"],
        "track/dphi": extras["dphi"], "track/dtheta": extras["dtheta"],
        "contact/b": extras["b"], "contact/sad": extras["sad"],
        "success": success, "success_latched": latched,
        "object_height": q["object_pos"][2] - 2 * scene_lib.TABLE_HALF[2],
        "nan_resets": bad.astype(jnp.float32),
        "goal_dist": q["goal_dist"],
    })
    metrics = {k: jnp.where(bad, 0.0, jnp.nan_to_num(v)) if k != "nan_resets"
               else v for k, v in metrics.items()}
    done = bad.astype(jnp.float32)
    return state.replace(data=data, obs=obs, reward=reward, done=done,
                         metrics=metrics, info=info)

  # --------------------------------------------------------------------------
  # Internals.

  def _quantities(self, data: mjx.Data, info: dict) -> dict[str, jax.Array]:
    """World-frame quantities the reward and the observation share."""
    idx = self._idx
    b = self._bank
    row = info["object_id"]
    obj_pos = data.xpos[idx.object_body]
    obj_quat = data.xquat[idx.object_body]
    tips = data.site_xpos[idx.fingertip_sites]
    obj_conj = rewards.quat_conj(obj_quat)
    tips_obj = rewards.quat_rotate(obj_conj[None], tips - obj_pos)
    h_ref = b.pseudo_h[row]
    ref_pos_obj, ref_quat_obj = wrist_fk(self._chain, h_ref[:6])
    ref_pos = obj_pos + rewards.quat_rotate(obj_quat, ref_pos_obj)
    ref_quat = rewards.quat_mul(obj_quat, ref_quat_obj)
    region_dist = rewards.region_distance(tips_obj, b.contact_points[row],
                                          b.contact_valid[row])
    surface_dist = rewards.box_sdf(tips_obj, b.box_center[row], b.box_quat[row],
                                   b.box_half[row], b.box_valid[row])
    obj_vel = data.qvel[idx.object_dof:idx.object_dof + 6]
    return {
        "object_pos": obj_pos, "object_quat": obj_quat,
        "object_linvel": obj_vel[:3],
        "object_angvel": rewards.quat_rotate(obj_quat, obj_vel[3:]),
        "tips": tips, "tips_obj": tips_obj,
        "palm": data.site_xpos[idx.palm_site],
        "wrist_pos": data.xpos[idx.wrist_body],
        "wrist_quat": data.xquat[idx.wrist_body],
        "ref_pos": ref_pos, "ref_quat": ref_quat, "ref_theta": h_ref[6:],
        "theta": data.qpos[idx.finger_qpos],
        "region_dist": region_dist, "surface_dist": surface_dist,
        "goal_dist": jnp.linalg.norm(obj_pos - info["goal"]),
    }

  def _reward_terms(self, q, info, action):
    rc = self._config.reward
    dw, dphi, dtheta = rewards.track_errors(q["wrist_pos"], q["wrist_quat"],
                                            q["theta"], q["ref_pos"],
                                            q["ref_quat"], q["ref_theta"])
    track = rewards.track_score(dw, dphi, dtheta, rc.lambda_w, rc.lambda_phi,
                                rc.lambda_theta)
    kappa = rewards.pose_weight(info["t"], rc.kappa_decay_steps, rc.kappa_floor)
    b, on_region, touching = rewards.contact_indicator(
        q["region_dist"], q["surface_dist"], rc.region_threshold,
        rc.touch_threshold, rc.min_fingertips)
    task = rewards.task_terms(q["tips"], q["palm"], q["object_pos"], info["goal"],
                              action[2], rc.lift_height, rc.high_height,
                              success_radius=self._config.success.radius)
    sad = rewards.success_affordance_distance(q["region_dist"], touching)
    held_pay = rewards.intent_gate(sad, rc.intent_gate, rc.intent_scale)
    terms = {
        "pose": rewards.pose_reward(track, kappa, rc.beta),
        "contact": rewards.contact_reward(track, b, rc.beta_c),
        "approach": task["approach"], "lift": held_pay * task["lift"],
        "goal": held_pay * task["goal"], "bonus": held_pay * task["bonus"],
        # the ungated bonus: this term is already weighted by the SAD
        "intent": rewards.intent_reward(task["bonus"], sad, rc.intent_scale),
    }
    extras = {"track": track, "dw": dw, "dphi": dphi, "dtheta": dtheta, "b": b,
              "on_region": on_region, "touching": touching, "gate": task["gate"],
              "sad": sad}
    return terms, extras

  def _observe(self, data, info, q) -> dict[str, jax.Array]:
    """Actor ("state") and critic ("privileged_state") observations."""
    idx, b, cfg = self._idx, self._bank, self._config
    row = info["object_id"]
    obj = q["object_pos"]
    ctrl_mid = 0.5 * (self._ctrl_hi + self._ctrl_lo)
    ctrl_half = jnp.maximum(0.5 * (self._ctrl_hi - self._ctrl_lo), 1e-6)
    ctrl_norm = ((data.ctrl - ctrl_mid) / ctrl_half)[self._action_to_ctrl]
    table_top = 2 * scene_lib.TABLE_HALF[2]
    actor_parts = [
        ("finger_qpos", data.qpos[idx.finger_qpos]),
        ("wrist_qpos", data.qpos[idx.wrist_qpos]),
        ("fingertips_rel_object", (q["tips"] - obj).ravel()),
        ("wrist_rel_object", q["wrist_pos"] - obj),
        ("wrist_rot6d", _rot6d(q["wrist_quat"])),
        ("palm_rel_object", q["palm"] - obj),
        ("object_pos", obj - jnp.array([0.0, 0.0, table_top])),
        ("object_rot6d", _rot6d(q["object_quat"])),
        ("object_linvel", q["object_linvel"]),
        ("object_angvel", q["object_angvel"]),
        ("goal_rel_object", info["goal"] - obj),
        ("x_geo", b.geo[row]),
        ("contact_region", b.region[row]),
        ("ctrl_targets", ctrl_norm),
        ("last_action", info["last_action"]),
        ("progress", (info["t"] / cfg.episode_length)[None]),
    ]
    if cfg.observation.region_in_world:
      actor_parts += self._region_in_world(q, b.region[row])
    targets_world = obj + rewards.quat_rotate(q["object_quat"][None],
                                              b.fingertip_targets[row])
    rc = cfg.reward
    dw, dphi, dtheta = rewards.track_errors(q["wrist_pos"], q["wrist_quat"],
                                            q["theta"], q["ref_pos"],
                                            q["ref_quat"], q["ref_theta"])
    critic_parts = actor_parts + [
        ("pseudo_pose", b.pseudo_h[row]),
        ("ref_wrist_rel_wrist", q["ref_pos"] - q["wrist_pos"]),
        ("track_errors", jnp.stack([dw, dphi, dtheta])),
        *([] if cfg.observation.region_in_world else [
            ("fingertip_region_dist", jnp.minimum(q["region_dist"], 1.0))]),
        ("fingertip_surface_dist", jnp.clip(q["surface_dist"], -1.0, 1.0)),
        ("fingertip_touch", (q["surface_dist"] < rc.touch_threshold).astype(
            jnp.float32)),
        ("ik_targets_rel_fingertips", (targets_world - q["tips"]).ravel()),
        ("object_mass", (b.mass[row] * info["mass_scale"])[None]),
        ("hand_qvel", data.qvel[idx.hand_dof] * 0.1),
        ("success", info["success"][None]),
        ("hold_fraction", info["hold_steps"][None] / cfg.success.hold_steps),
    ]
    self._layout = {k: tuple((n, int(v.shape[-1])) for n, v in parts)
                    for k, parts in (("state", actor_parts),
                                     ("privileged_state", critic_parts))}
    actor = jnp.concatenate([v for _, v in actor_parts])
    critic = jnp.concatenate([v for _, v in critic_parts])
    return {"state": actor, "privileged_state": critic}

  @staticmethod
  def _region_in_world(q, region) -> list[tuple[str, jax.Array]]:
    """Actor parts locating the requested region relative to the hand.

    Args:
      q: `_quantities` of this step; region: (9,) `object_bank.region_summary`
        (centroid, principal axis, extent; object frame).
    """
    centroid = q["object_pos"] + rewards.quat_rotate(q["object_quat"], region[:3])
    return [
        ("region_rel_palm", centroid - q["palm"]),
        ("region_axis_world", rewards.quat_rotate(q["object_quat"], region[3:6])),
        ("fingertips_rel_region", (q["tips"] - centroid).ravel()),
        ("fingertip_region_dist", jnp.minimum(q["region_dist"], 1.0)),
    ]

  def _is_bad(self, data, q) -> jax.Array:
    """A world that went NaN/inf, unstable or out of bounds."""
    bc = self._config.bounds
    finite = jnp.all(jnp.isfinite(data.qpos)) & jnp.all(jnp.isfinite(data.qvel))
    obj = q["object_pos"]
    half = scene_lib.TABLE_HALF
    off_table = ((jnp.abs(obj[0]) > half[0] + bc.table_margin) |
                 (jnp.abs(obj[1]) > half[1] + bc.table_margin))
    z_bad = (obj[2] < bc.z_min) | (obj[2] > bc.z_max)
    hand_far = jnp.linalg.norm(q["wrist_pos"] - jnp.array([0.0, 0.0, 0.6])) > bc.hand_radius
    fast = jnp.max(jnp.abs(data.qvel)) > bc.max_speed * 100.0
    obj_fast = jnp.linalg.norm(q["object_linvel"]) > bc.max_speed
    bad = ~finite | off_table | z_bad | hand_far | fast | obj_fast
    return jnp.where(jnp.isnan(obj).any(), True, bad)

  def _reset_bad(self, data, info, bad):
    """Puts bad worlds back at their episode's initial state (counted)."""
    idx = self._idx
    sel = lambda a, b: jnp.where(bad, a, b)
    data = data.replace(
        qpos=sel(info["qpos0"], data.qpos),
        qvel=sel(jnp.zeros_like(data.qvel), data.qvel),
        ctrl=sel(info["ctrl0"], data.ctrl),
        qacc_warmstart=sel(jnp.zeros_like(data.qacc_warmstart),
                           data.qacc_warmstart))
    info = dict(info)
    info["nan_resets"] = info["nan_resets"] + bad.astype(jnp.float32)
    for k in ("t", "hold_steps", "success", "success_latched"):
      info[k] = sel(jnp.zeros_like(info[k]), info[k])
    info["sad_at_success"] = sel(jnp.full((), -1.0, jnp.float32),
                                 info["sad_at_success"])
    info["sad"] = sel(jnp.zeros(()), jnp.nan_to_num(info["sad"]))
    info["goal_dist"] = sel(jnp.zeros(()), jnp.nan_to_num(info["goal_dist"]))
    info["theta"] = sel(info["qpos0"][idx.finger_qpos], jnp.nan_to_num(info["theta"]))
    return data, info
