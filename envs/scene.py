"""The tabletop scene, built with MjSpec: table, object with P box slots, hand.

Collision filtering (contype/conaffinity bits): the table collides with the object
(and, optionally, the hand); the hand collides with the object; the hand never
collides with itself (its fingers are position-servoed and a self-collision pair
per finger link would dominate the contact budget). The table top is a plane at
z = 0.6 m by default (MuJoCo planes collide as infinite planes; a 1 x 1 m box is
drawn for it, and an object that leaves the 1 x 1 m top counts as out of bounds).
"""

from __future__ import annotations

import dataclasses
import warnings

import mujoco
import numpy as np

from second_grasp_jax.envs import hand as hand_lib

TABLE_BIT, OBJECT_BIT, HAND_BIT = 1, 2, 4
TABLE_HALF = (0.5, 0.5, 0.3)  # 1.0 x 1.0 x 0.6 m
OBJECT_BODY = "object"
OBJECT_JOINT = "object_root"
GOAL_SITE = "goal"


@dataclasses.dataclass(frozen=True)
class SceneIndex:
  """Indices resolved once, with NumPy, at construction (traced code only indexes).

  Attributes:
    object_body: body id of the object.
    object_geoms: (P,) geom ids of the object's box slots.
    object_qpos: first qpos index of the object's free joint (7 entries).
    object_dof: first dof index of the object's free joint (6 entries).
    wrist_qpos: (6,) qpos indices of the wrist joints.
    finger_qpos: (d_theta,) qpos indices of the finger joints.
    hand_qpos: (6 + d_theta,) wrist then finger qpos indices (the layout of h).
    hand_dof: (6 + d_theta,) the matching dof indices.
    wrist_ctrl: (6,) actuator ids driving the wrist joints.
    finger_ctrl: (d_theta,) actuator ids driving the finger joints.
    fingertip_sites: (F,) site ids; palm_site: site id; wrist_body: body id.
    tip_bodies: (F,) the fingertip sites' bodies.
    hand_geoms: (G,) the hand's collision geom ids.
  """

  object_body: int
  object_geoms: np.ndarray
  object_qpos: int
  object_dof: int
  wrist_qpos: np.ndarray
  finger_qpos: np.ndarray
  hand_qpos: np.ndarray
  hand_dof: np.ndarray
  wrist_ctrl: np.ndarray
  finger_ctrl: np.ndarray
  fingertip_sites: np.ndarray
  palm_site: int
  wrist_body: int
  tip_bodies: np.ndarray
  hand_geoms: np.ndarray
  goal_site: int


def _set_joint_range(spec: mujoco.MjSpec, name: str, lo: float, hi: float) -> None:
  """The joint's range and its position actuators' control range (in place)."""
  spec.joint(name).range = [lo, hi]
  for act in spec.actuators:
    if act.target == name:
      act.ctrlrange = [lo, hi]
      act.inheritrange = 0.0


def _configure_hand(spec: mujoco.MjSpec, hand: hand_lib.HandInfo,
                    hinge_range: float, z_max: float) -> None:
  """Sets the hand's collision bits, gravity compensation, wrist hinge range and
  the wrist z slide's upper limit (in place)."""
  for name in hand.wrist_joints[3:]:
    _set_joint_range(spec, name, -hinge_range, hinge_range)
  z_name = hand.wrist_joints[2]
  _set_joint_range(spec, z_name, float(spec.joint(z_name).range[0]), z_max)
  for geom in spec.geoms:
    if geom.contype == 0 and geom.conaffinity == 0:
      continue
    geom.contype = HAND_BIT
    geom.conaffinity = 0
    geom.condim = 3
    geom.priority = 0
  for body in spec.bodies:
    if body.name != "world":
      body.gravcomp = 1.0  # a floating servoed hand: no sag, as in the peers


def build(hand: hand_lib.HandInfo, config) -> tuple[mujoco.MjModel, SceneIndex]:
  """Compiles the scene for `hand` and the env config `config`.

  Args:
    hand: the hand (its spec is copied, not modified).
    config: the env ConfigDict (sim, table, object and contact settings).

  Returns:
    (mj_model, SceneIndex).
  """
  spec = mujoco.MjSpec()
  spec.modelname = f"{hand.name}_lift"
  opt = spec.option
  opt.timestep = float(config.sim_dt)
  opt.iterations = int(config.solver_iterations)
  opt.ls_iterations = int(config.ls_iterations)
  opt.integrator = getattr(mujoco.mjtIntegrator,
                           f"mjINT_{config.integrator.upper()}")
  opt.cone = getattr(mujoco.mjtCone, f"mjCONE_{config.cone.upper()}")
  opt.impratio = float(config.impratio)
  opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_EULERDAMP
  if config.max_contact_points > 0:
    spec.add_numeric(name="max_contact_points", data=[config.max_contact_points])
  if config.max_geom_pairs > 0:
    spec.add_numeric(name="max_geom_pairs", data=[config.max_geom_pairs])
  spec.stat.extent = 1.0
  spec.stat.center = [0.0, 0.0, 0.6]

  # Table: a drawn 1 x 1 x 0.6 m box; collision by a plane (default) or the box.
  world = spec.worldbody
  world.add_light(pos=[0, -0.5, 2.0], dir=[0, 0.3, -1])
  top = 2 * TABLE_HALF[2]
  table_aff = OBJECT_BIT | (HAND_BIT if config.hand_table_collision else 0)
  plane = config.table_collision == "plane"
  world.add_geom(name="table", type=mujoco.mjtGeom.mjGEOM_BOX, size=TABLE_HALF,
                 pos=[0, 0, TABLE_HALF[2]], rgba=[0.55, 0.45, 0.35, 1],
                 contype=0 if plane else TABLE_BIT,
                 conaffinity=0 if plane else table_aff, condim=3, priority=1,
                 friction=[config.table_friction, 0.005, 0.0001])
  if plane:
    world.add_geom(name="table_top", type=mujoco.mjtGeom.mjGEOM_PLANE,
                   size=[TABLE_HALF[0], TABLE_HALF[1], 0.01], pos=[0, 0, top],
                   rgba=[0, 0, 0, 0], contype=TABLE_BIT, conaffinity=table_aff,
                   condim=3, priority=1,
                   friction=[config.table_friction, 0.005, 0.0001])
  world.add_site(name=GOAL_SITE, pos=[0, 0, top + config.goal_height],
                 size=[0.01, 0, 0], rgba=[0, 1, 0, 0.4], group=4)

  # Object: a free body with P box slots (sizes/poses/mass set per world).
  obj = world.add_body(name=OBJECT_BODY, pos=[0, 0, top + config.spawn_height])
  obj.add_freejoint(name=OBJECT_JOINT)
  obj.explicitinertial = True
  obj.mass = 0.1
  obj.inertia = [1e-4, 1e-4, 1e-4]
  obj.ipos = [0, 0, 0]
  for p in range(config.max_boxes):
    obj.add_geom(name=f"object_box{p}", type=mujoco.mjtGeom.mjGEOM_BOX,
                 size=[0.02, 0.02, 0.02], contype=OBJECT_BIT,
                 conaffinity=TABLE_BIT | HAND_BIT, condim=config.object_condim,
                 friction=[config.object_friction, 0.005, 0.0001],
                 rgba=[0.3, 0.6, 0.9, 1], mass=0.0)

  # Hand: attached at the world origin; its wrist joints place it.
  hand_spec = hand.spec.copy()
  _configure_hand(hand_spec, hand, config.wrist_hinge_range, config.wrist_z_max)
  frame = world.add_frame()
  with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    spec.attach(hand_spec, prefix="", frame=frame)
    model = spec.compile()
  return model, _index(model, hand, config.max_boxes)


def _index(model: mujoco.MjModel, hand: hand_lib.HandInfo,
           max_boxes: int) -> SceneIndex:
  def jid(name):
    i = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
    if i < 0:
      raise ValueError(f"hand {hand.name!r}: joint {name!r} not in the model")
    return i

  def sid(name):
    i = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, name)
    if i < 0:
      raise ValueError(f"hand {hand.name!r}: site {name!r} not in the model")
    return i

  if len(hand.wrist_joints) != 6:
    raise ValueError(f"hand {hand.name!r}: needs 6 wrist joints, got "
                     f"{hand.wrist_joints}")
  joint_to_act = {}
  for a in range(model.nu):
    if model.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT:
      joint_to_act[int(model.actuator_trnid[a, 0])] = a

  def act(name):
    j = jid(name)
    if j not in joint_to_act:
      raise ValueError(f"hand {hand.name!r}: joint {name!r} has no actuator")
    return joint_to_act[j]

  wrist_j = [jid(n) for n in hand.wrist_joints]
  finger_j = [jid(n) for n in hand.finger_joints]
  body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, OBJECT_BODY)
  obj_joint = jid(OBJECT_JOINT)
  geoms = np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM,
                                      f"object_box{p}") for p in range(max_boxes)])
  tips = np.array([sid(n) for n in hand.fingertip_sites])
  hand_geoms = np.where(model.geom_contype == HAND_BIT)[0]
  return SceneIndex(
      object_body=body, object_geoms=geoms,
      object_qpos=int(model.jnt_qposadr[obj_joint]),
      object_dof=int(model.jnt_dofadr[obj_joint]),
      wrist_qpos=model.jnt_qposadr[wrist_j].astype(np.int32),
      finger_qpos=model.jnt_qposadr[finger_j].astype(np.int32),
      hand_qpos=model.jnt_qposadr[wrist_j + finger_j].astype(np.int32),
      hand_dof=model.jnt_dofadr[wrist_j + finger_j].astype(np.int32),
      wrist_ctrl=np.array([act(n) for n in hand.wrist_joints], np.int32),
      finger_ctrl=np.array([act(n) for n in hand.finger_joints], np.int32),
      fingertip_sites=tips, palm_site=sid(hand.palm_site),
      wrist_body=mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY,
                                   hand.wrist_body),
      tip_bodies=model.site_bodyid[tips].astype(np.int32),
      hand_geoms=hand_geoms.astype(np.int32), goal_site=sid(GOAL_SITE))


@dataclasses.dataclass(frozen=True)
class WristChain:
  """The kinematic chain world -> wrist body, for FK of a pseudo pose (NumPy).

  Attributes:
    body_pos: (B, 3), body_quat: (B, 4) each chain body's offset from its parent.
    joints: per body, a tuple of (type, axis (3,), pos (3,), index into the
      6 wrist values) in the body's joint order.
  """

  body_pos: np.ndarray
  body_quat: np.ndarray
  joints: tuple


def wrist_chain(model: mujoco.MjModel, index: SceneIndex) -> WristChain:
  """Extracts the chain from the world to the wrist body.

  Raises:
    ValueError: if a chain body has a joint that is not one of the wrist joints.
  """
  wrist_qpos = [int(a) for a in index.wrist_qpos]
  chain = []
  b = index.wrist_body
  while b != 0:
    chain.append(b)
    b = int(model.body_parentid[b])
  chain = chain[::-1]
  joints = []
  for b in chain:
    js = []
    for j in range(model.body_jntadr[b], model.body_jntadr[b] + model.body_jntnum[b]):
      adr = int(model.jnt_qposadr[j])
      if adr not in wrist_qpos:
        raise ValueError(f"body {model.body(b).name!r} on the wrist chain has the "
                         f"non-wrist joint {model.joint(j).name!r}")
      js.append((int(model.jnt_type[j]), model.jnt_axis[j].copy(),
                 model.jnt_pos[j].copy(), wrist_qpos.index(adr)))
    joints.append(tuple(js))
  return WristChain(model.body_pos[chain].copy(), model.body_quat[chain].copy(),
                    tuple(joints))
