"""The hand as the environment needs it: an MjSpec with a floating, actuated wrist.

`load_hand(name)` asks `second_grasp_jax.hands.load(name)` (the IK stage's hand
models) for the hand and reduces it to a `HandInfo`: the spec to attach into the
scene plus the names the env resolves to indices once, at construction. Until the
hands package provides a model, a Shadow Hand built from MJX's test-data MJCF with
three slide and three hinge wrist joints stands in (prototyping only).
"""

from __future__ import annotations

import dataclasses
import importlib
import pathlib
from typing import Any, Sequence

import mujoco
import numpy as np

HAND_NAMES = ("shadow", "allegro", "leap")


@dataclasses.dataclass(frozen=True)
class HandInfo:
  """What the scene builder and the env need to know about a hand.

  Attributes:
    name: "shadow" | "allegro" | "leap".
    spec: the hand's MjSpec; its world body holds the hand root. Attached into the
      scene without a prefix, so every name below is valid in the scene.
    wrist_joints: the 6 floating-wrist joints, (slide x, y, z, hinge x, y, z).
    finger_joints: the actuated hand joints (d_theta of them), in the order of
      `theta` in pseudo_poses.npz.
    fingertip_sites: one site per finger (F), thumb included.
    palm_site: a site at the palm centre.
    wrist_body: the body whose frame is the wrist pose (the last body of the
      wrist chain).
    thumb_index: the thumb's index into `fingertip_sites`.
  """

  name: str
  spec: mujoco.MjSpec
  wrist_joints: tuple[str, ...]
  finger_joints: tuple[str, ...]
  fingertip_sites: tuple[str, ...]
  palm_site: str
  wrist_body: str
  thumb_index: int = 0


def _first_attr(obj: Any, names: Sequence[str], default: Any = None) -> Any:
  for n in names:
    if hasattr(obj, n):
      return getattr(obj, n)
  return default


def _from_hand_spec(name: str, hs: Any) -> HandInfo:
  """Adapts a `second_grasp_jax.hands.HandSpec` (IK stage) to a `HandInfo`."""
  spec = _first_attr(hs, ("spec", "mjspec"))
  if callable(spec):
    spec = spec()
  if spec is None:
    xml = _first_attr(hs, ("xml_path", "mjcf_path", "path", "xml"))
    if xml is None:
      raise ValueError(f"hand {name!r}: HandSpec has neither a spec nor an MJCF path")
    xml = str(xml)
    spec = (mujoco.MjSpec.from_string(xml) if xml.lstrip().startswith("<")
            else mujoco.MjSpec.from_file(xml))
  else:
    spec = spec.copy() if hasattr(spec, "copy") else spec
  wrist = tuple(_first_attr(hs, ("wrist_joint_names", "wrist_joints")))
  fingers = tuple(_first_attr(hs, ("finger_joint_names", "hand_joint_names",
                                   "joint_names")))
  fingers = tuple(j for j in fingers if j not in wrist)
  tips = tuple(_first_attr(hs, ("fingertip_site_names", "fingertip_sites",
                                "tip_sites")))
  palm = _first_attr(hs, ("palm_site_name", "palm_site"))
  wrist_body = _first_attr(hs, ("wrist_body_name", "wrist_body", "root_body"))
  if wrist_body is None:  # the body of the last wrist joint
    wrist_body = spec.joint(wrist[-1]).parent.name
  thumb = int(_first_attr(hs, ("thumb_index", "thumb_idx"), 0))
  return HandInfo(name, spec, wrist, fingers, tips, palm, wrist_body, thumb)


def _shadow_stand_in() -> HandInfo:
  """Shadow Hand from MJX's test data with a floating wrist (prototype only)."""
  xml = (pathlib.Path(mujoco.__file__).parent / "mjx" / "test_data" /
         "shadow_hand" / "right_hand.xml")
  shadow = mujoco.MjSpec.from_file(str(xml))
  shadow.meshdir = str(xml.parent / "assets")
  forearm = shadow.body("rh_forearm")
  # Fingers along world +x, palm normal (-y of the hand) down: a top-down grasp
  # pose at zero wrist angles.
  forearm.quat = [0.5, 0.5, 0.5, 0.5]
  forearm.pos = [-0.29, 0.0, 0.035]  # puts the palm centre near the wrist origin
  hand = mujoco.MjSpec()
  hand.meshdir = shadow.meshdir
  root = hand.worldbody.add_body(name="wrist")
  root.mass = 0.0  # filled by compile from the children
  axes = np.eye(3)
  wrist = []
  for kind, prefix in ((mujoco.mjtJoint.mjJNT_SLIDE, "wrist_t"),
                       (mujoco.mjtJoint.mjJNT_HINGE, "wrist_r")):
    for i, ax in enumerate("xyz"):
      jname = f"{prefix}{ax}"
      j = root.add_joint(name=jname, type=kind, axis=axes[i], damping=20.0,
                         armature=0.01)
      if kind == mujoco.mjtJoint.mjJNT_SLIDE:
        j.range = [-1.0, 1.0]
      else:
        j.range = [-np.pi, np.pi]
      wrist.append(jname)
  # The forearm's mass sits on the wrist joints; a light inertial keeps the
  # position servos fast.
  root.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.01, 0, 0], contype=0,
                conaffinity=0, mass=0.2, group=4)
  shadow.body("rh_forearm").mass = 0.2
  frame = root.add_frame()
  hand.attach(shadow, prefix="", frame=frame)
  for jname in wrist:
    kp = 300.0 if jname.startswith("wrist_t") else 30.0
    rng = [-1.0, 1.0] if jname.startswith("wrist_t") else [-np.pi, np.pi]
    act = hand.add_actuator(name=f"A_{jname}", target=jname,
                            trntype=mujoco.mjtTrn.mjTRN_JOINT)
    act.set_to_position(kp=kp)
    act.ctrlrange = rng
    act.forcerange = [-100.0, 100.0] if jname.startswith("wrist_t") else [-20.0, 20.0]
  palm = hand.body("rh_palm")
  palm.add_site(name="palm_centre", pos=[0.0, -0.01, 0.035])
  tip_bodies = ("rh_thdistal", "rh_ffdistal", "rh_mfdistal", "rh_rfdistal",
                "rh_lfdistal")
  tips = []
  for b in tip_bodies:
    sname = b.replace("distal", "tip")
    hand.body(b).add_site(name=sname, pos=[0.0, -0.005, 0.022])
    tips.append(sname)
  model = hand.compile()
  fingers = tuple(
      model.joint(model.actuator_trnid[a, 0]).name for a in range(model.nu)
      if model.joint(model.actuator_trnid[a, 0]).name not in wrist)
  return HandInfo("shadow", hand, tuple(wrist), fingers, tuple(tips),
                  "palm_centre", "wrist", thumb_index=0)


def load_hand(name: str) -> HandInfo:
  """Returns the hand named `name` as a `HandInfo`.

  Raises:
    ValueError: naming `name` when it is not a known hand or cannot be loaded.
  """
  if name not in HAND_NAMES:
    raise ValueError(f"env.hand={name!r} is not one of {HAND_NAMES}")
  try:
    hands = importlib.import_module("second_grasp_jax.hands")
  except ModuleNotFoundError:
    hands = None
  if hands is not None and hasattr(hands, "load"):
    return _from_hand_spec(name, hands.load(name))
  if name == "shadow":
    return _shadow_stand_in()
  raise ValueError(f"env.hand={name!r}: second_grasp_jax.hands.load is not "
                   "available yet; only the Shadow stand-in can be built")
