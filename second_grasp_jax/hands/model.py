"""One code path that turns a fixed-base hand MJCF into a floating-wrist HandSpec.

Given a hand file (this folder) and its `HandConstants`, `build_hand`:
1. adds the palm site and one pad site per fingertip;
2. wraps the hand's base body in a new root body `hand_root` carrying the floating
   wrist: slide joints `wrist_x, wrist_y, wrist_z` (world axes) then hinge joints
   `wrist_rx, wrist_ry, wrist_rz` (intrinsic X-Y-Z: R = Rx(a) Ry(b) Rz(c));
   the base body is placed so that, at zero wrist, the palm-site frame IS the
   hand_root frame: wrist_{x,y,z} is the palm-site position, the palm normal is
   R[:, 2] and the finger direction is R[:, 0];
3. makes every hand geom a collision primitive with contype=1, conaffinity=0:
   hand geoms collide with anything whose conaffinity has bit 0 (objects, table)
   and never with each other;
4. replaces the actuators by one position actuator per joint in qpos order
   (wrist first), keeping each finger actuator's gain and force range, with
   ctrlrange = joint range. Action index k drives qpos[k].
"""

from __future__ import annotations

import dataclasses
import functools
import math
import pathlib
import xml.etree.ElementTree as ET

import mujoco
import numpy as np

from second_grasp_jax.hands import constants as C

HERE = pathlib.Path(__file__).resolve().parent
ROOT_BODY = "hand_root"
WRIST_JOINTS = ("wrist_x", "wrist_y", "wrist_z", "wrist_rx", "wrist_ry", "wrist_rz")
# Wrist actuation: stiff enough to carry a ~1 kg hand against gravity with a few
# millimetres of sag; the env can retune through the spec.
WRIST_SLIDE_KP, WRIST_SLIDE_DAMPING, WRIST_SLIDE_FORCE = 1000.0, 60.0, 100.0
WRIST_HINGE_KP, WRIST_HINGE_DAMPING, WRIST_HINGE_FORCE = 30.0, 3.0, 10.0
HAND_GEOM_RGBA = "0.75 0.72 0.68 1"


@dataclasses.dataclass(frozen=True, eq=False)
class HandSpec:
  """A floating-wrist hand, ready to compile or attach into a scene.

  Joint order is qpos order: the six wrist joints, then the finger joints.
  The hand has only hinge/slide joints, so qpos index = dof index = joint index
  (in the hand-only model) and action k drives qpos[k].

  Attributes:
    name: "shadow" | "allegro" | "leap".
    mjcf: the MJCF XML string (no meshes, no external files).
    root_body: name of the body carrying the wrist joints ("hand_root").
    finger_names: (F,) finger names, thumb first.
    fingertip_sites: (F,) pad site names, same order.
    fingertip_bodies: (F,) distal body names, same order.
    thumb_index: index of the thumb in finger_names.
    wrist_joints: the 6 wrist joint names (x, y, z slides; rx, ry, rz hinges).
    finger_joints: (n_joints,) finger joint names, qpos order.
    joint_range: (nq, 2) float32 limits of every joint (wrist first).
    actuator_names: (nu,) actuator names; actuator_mapping: (nu,) int32, the
      qpos index actuator k drives (= arange(nu)); ctrl_range: (nu, 2).
    open_pose: (n_joints,) float32 slightly flexed open hand (IK initialisation).
    default_qpos: (nq,) float32 zero wrist + open_pose.
    palm_site: palm site name; its frame at zero wrist is the hand_root frame.
    palm_normal: (3,) out of the palm, in the palm-site frame: (0, 0, 1).
    finger_direction: (3,) wrist-to-fingers, in the palm-site frame: (1, 0, 0).
    collision_geoms: names of all hand geoms (every one collides with objects).
    source: where the model comes from.
  """
  name: str
  mjcf: str
  root_body: str
  finger_names: tuple[str, ...]
  fingertip_sites: tuple[str, ...]
  fingertip_bodies: tuple[str, ...]
  thumb_index: int
  wrist_joints: tuple[str, ...]
  finger_joints: tuple[str, ...]
  joint_range: np.ndarray
  actuator_names: tuple[str, ...]
  actuator_mapping: np.ndarray
  ctrl_range: np.ndarray
  open_pose: np.ndarray
  default_qpos: np.ndarray
  palm_site: str
  palm_normal: np.ndarray
  finger_direction: np.ndarray
  collision_geoms: tuple[str, ...]
  source: str

  @property
  def joint_names(self) -> tuple[str, ...]:
    return self.wrist_joints + self.finger_joints

  @property
  def nq(self) -> int:
    return len(self.joint_names)

  @property
  def n_joints(self) -> int:
    return len(self.finger_joints)

  @property
  def n_fingers(self) -> int:
    return len(self.finger_names)

  @property
  def finger_joint_range(self) -> np.ndarray:
    return self.joint_range[6:]

  def spec(self) -> mujoco.MjSpec:
    """A fresh MjSpec (for `MjSpec.attach` into a scene, with a prefix)."""
    return mujoco.MjSpec.from_string(self.mjcf)

  def model(self) -> mujoco.MjModel:
    """The hand alone, compiled (floating in empty space, no gravity change)."""
    return mujoco.MjModel.from_xml_string(self.mjcf)


def _fmt(v) -> str:
  return " ".join(f"{float(x):.9g}" for x in np.ravel(v))


def _quat_from_mat(mat: np.ndarray) -> np.ndarray:
  q = np.zeros(4)
  mujoco.mju_mat2Quat(q, np.asarray(mat, np.float64).reshape(9))
  return q


def _frame(normal, finger_dir) -> np.ndarray:
  """(3, 3) rotation whose columns are x = finger_dir, y = z cross x, z = normal."""
  z = np.asarray(normal, np.float64)
  z = z / np.linalg.norm(z)
  x = np.asarray(finger_dir, np.float64)
  x = x - z * (x @ z)
  x = x / np.linalg.norm(x)
  return np.stack([x, np.cross(z, x), z], axis=1)


def _find_body(root: ET.Element, name: str) -> ET.Element:
  for b in root.iter("body"):
    if b.get("name") == name:
      return b
  raise ValueError(f"hand MJCF has no body named {name!r}")


def _add_sites(tree_root: ET.Element, c: C.HandConstants) -> None:
  palm_rot = _frame(c.palm_normal, c.finger_direction)
  palm = _find_body(tree_root, c.palm_body)
  ET.SubElement(palm, "site", name="palm", pos=_fmt(c.palm_pos),
                xyaxes=_fmt(np.concatenate([palm_rot[:, 0], palm_rot[:, 1]])),
                size="0.005", group="4")
  for finger, body, pos in zip(c.finger_names, c.fingertip_bodies, c.fingertip_pos):
    ET.SubElement(_find_body(tree_root, body), "site", name=f"{finger}_tip",
                  pos=_fmt(pos), size="0.004", group="4")


def _base_to_palm(xml: str, c: C.HandConstants) -> tuple[np.ndarray, np.ndarray]:
  """Pose (pos, rot) of the palm site in the base body's frame."""
  m = mujoco.MjModel.from_xml_string(xml)
  d = mujoco.MjData(m)
  mujoco.mj_kinematics(m, d)
  b = m.body(c.base_body).id
  s = m.site("palm").id
  rb = d.xmat[b].reshape(3, 3)
  pos = rb.T @ (d.site_xpos[s] - d.xpos[b])
  rot = rb.T @ d.site_xmat[s].reshape(3, 3)
  return pos, rot


def _finger_actuator_params(m: mujoco.MjModel) -> dict[str, tuple[float, np.ndarray]]:
  """joint name -> (kp, forcerange) of the actuator driving it in the source file."""
  out = {}
  for a in range(m.nu):
    j = m.actuator_trnid[a, 0]
    kp = float(m.actuator_gainprm[a, 0])
    fr = (m.actuator_forcerange[a] if m.actuator_forcelimited[a]
          else np.array([-10.0, 10.0]))
    out[m.joint(j).name] = (kp, fr)
  return out


def build_hand(c: C.HandConstants, wrist_slide_range: float = 1.0) -> HandSpec:
  """Builds the floating-wrist HandSpec of one hand (see the module docstring)."""
  tree = ET.parse(HERE / c.xml_file)
  root = tree.getroot()
  _add_sites(root, c)
  fixed_xml = ET.tostring(root, encoding="unicode")
  src_model = mujoco.MjModel.from_xml_string(fixed_xml)
  act_params = _finger_actuator_params(src_model)
  palm_pos, palm_rot = _base_to_palm(fixed_xml, c)

  # Wrap the base body in hand_root with the six wrist joints.
  world = root.find("worldbody")
  base = _find_body(world, c.base_body)
  world.remove(base)
  hand_root = ET.SubElement(world, "body", name=ROOT_BODY)
  ET.SubElement(hand_root, "inertial", pos="0 0 0", mass="0.01",
                diaginertia="1e-6 1e-6 1e-6")
  lim = float(wrist_slide_range)
  for name, axis in zip(WRIST_JOINTS[:3], ("1 0 0", "0 1 0", "0 0 1")):
    ET.SubElement(hand_root, "joint", name=name, type="slide", axis=axis,
                  range=f"{-lim:.6g} {lim:.6g}", damping=f"{WRIST_SLIDE_DAMPING}",
                  armature="0.01")
  for name, axis in zip(WRIST_JOINTS[3:], ("1 0 0", "0 1 0", "0 0 1")):
    ET.SubElement(hand_root, "joint", name=name, type="hinge", axis=axis,
                  range=f"{-math.pi:.9g} {math.pi:.9g}",
                  damping=f"{WRIST_HINGE_DAMPING}", armature="0.001")
  # T_root_base = inverse(T_base_palm): the palm-site frame = hand_root frame.
  rot_rb = palm_rot.T
  pos_rb = -rot_rb @ palm_pos
  for k in ("pos", "quat", "euler", "axisangle", "xyaxes", "zaxis"):
    base.attrib.pop(k, None)
  base.set("pos", _fmt(pos_rb))
  base.set("quat", _fmt(_quat_from_mat(rot_rb)))
  hand_root.append(base)

  # Collision bits and names for every hand geom.
  geom_names = []
  for body in hand_root.iter("body"):
    for i, g in enumerate(body.findall("geom")):
      g.set("name", g.get("name") or f"{body.get('name')}_geom{i}")
      g.set("contype", "1")
      g.set("conaffinity", "0")
      g.set("group", "1")
      g.set("condim", "3")
      g.set("rgba", HAND_GEOM_RGBA)
      geom_names.append(g.get("name"))

  # Actuators: one position actuator per joint, qpos order, wrist first.
  for a in root.findall("actuator"):
    root.remove(a)
  finger_joints = tuple(src_model.joint(j).name for j in range(src_model.njnt))
  act = ET.SubElement(root, "actuator")
  for name in WRIST_JOINTS:
    slide = name in WRIST_JOINTS[:3]
    kp = WRIST_SLIDE_KP if slide else WRIST_HINGE_KP
    force = WRIST_SLIDE_FORCE if slide else WRIST_HINGE_FORCE
    ET.SubElement(act, "position", name=f"act_{name}", joint=name, kp=f"{kp}",
                  forcerange=f"{-force} {force}", inheritrange="1")
  for name in finger_joints:
    kp, fr = act_params.get(name, (1.0, np.array([-1.0, 1.0])))
    ET.SubElement(act, "position", name=f"act_{name}", joint=name, kp=f"{kp:.6g}",
                  forcerange=_fmt(fr), inheritrange="1")
  ET.indent(tree, "  ")
  xml = ET.tostring(root, encoding="unicode")

  m = mujoco.MjModel.from_xml_string(xml)
  if m.nq != 6 + len(finger_joints) or m.nu != m.nq:
    raise ValueError(f"hand {c.name!r}: expected nq = nu = 6 + joints, got "
                     f"nq={m.nq}, nu={m.nu}")
  joint_range = m.jnt_range.astype(np.float32)
  open_pose = np.zeros(len(finger_joints), np.float32)
  for i, name in enumerate(finger_joints):
    open_pose[i] = c.open_pose.get(name, 0.0)
  open_pose = np.clip(open_pose, joint_range[6:, 0], joint_range[6:, 1])
  return HandSpec(
      name=c.name,
      mjcf=xml,
      root_body=ROOT_BODY,
      finger_names=tuple(c.finger_names),
      fingertip_sites=tuple(f"{f}_tip" for f in c.finger_names),
      fingertip_bodies=tuple(c.fingertip_bodies),
      thumb_index=int(c.thumb_index),
      wrist_joints=WRIST_JOINTS,
      finger_joints=finger_joints,
      joint_range=joint_range,
      actuator_names=tuple(m.actuator(a).name for a in range(m.nu)),
      actuator_mapping=np.asarray([m.jnt_qposadr[m.actuator_trnid[a, 0]]
                                   for a in range(m.nu)], np.int32),
      ctrl_range=m.actuator_ctrlrange.astype(np.float32),
      open_pose=open_pose,
      default_qpos=np.concatenate([np.zeros(6, np.float32), open_pose]),
      palm_site="palm",
      palm_normal=np.array([0.0, 0.0, 1.0], np.float32),
      finger_direction=np.array([1.0, 0.0, 0.0], np.float32),
      collision_geoms=tuple(geom_names),
      source=c.source,
  )


@functools.lru_cache(maxsize=None)
def load(name: str, wrist_slide_range: float = 1.0) -> HandSpec:
  """Loads a hand by name ("shadow", "allegro", "leap"); cached per arguments.

  Raises:
    ValueError: naming the hand when it is unknown.
  """
  key = str(name).lower()
  if key not in C.HANDS:
    raise ValueError(f"unknown hand {name!r}; available: {sorted(C.HANDS)}")
  return build_hand(C.HANDS[key], wrist_slide_range=wrist_slide_range)
