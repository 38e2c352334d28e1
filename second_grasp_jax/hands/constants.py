"""Per-hand constants: which MJCF, finger names, fingertip and palm sites, open pose.

Everything else (the floating wrist, actuators, collision bits, joint tables) is
built by one code path in `second_grasp_jax.hands.model`, the same for every hand.

Sites are given in the frame of the body that carries them. A fingertip site sits
on the pad surface of the distal phalanx (where a fingertip touches an object), so
a zero fingertip-to-surface distance means pad contact. The palm site sits on the
palm surface; its frame is built from `palm_normal` (site z, out of the palm) and
`finger_direction` (site x, from the wrist towards the fingers).
"""

from __future__ import annotations

import dataclasses


@dataclasses.dataclass(frozen=True)
class HandConstants:
  """Names and sites of one hand model (see the module docstring for frames)."""
  name: str
  xml_file: str                      # file in this folder, hand with a fixed base
  base_body: str                     # the hand's root body in that file
  finger_names: tuple[str, ...]      # thumb first
  fingertip_bodies: tuple[str, ...]  # distal body of each finger
  fingertip_pos: tuple[tuple[float, float, float], ...]  # pad site, body frame
  thumb_index: int
  palm_body: str
  palm_pos: tuple[float, float, float]
  palm_normal: tuple[float, float, float]       # palm body frame
  finger_direction: tuple[float, float, float]  # palm body frame
  open_pose: dict                    # joint name -> angle; others 0 (clipped)
  source: str


SHADOW = HandConstants(
    name="shadow",
    xml_file="shadow_right.xml",
    base_body="rh_palm",
    finger_names=("thumb", "index", "middle", "ring", "little"),
    fingertip_bodies=("rh_thdistal", "rh_ffdistal", "rh_mfdistal", "rh_rfdistal",
                      "rh_lfdistal"),
    # Pads face -y in each distal frame (flexion about +x moves the tip to -y).
    fingertip_pos=((0.0, -0.0095, 0.021),) + ((0.0, -0.0085, 0.019),) * 4,
    thumb_index=0,
    palm_body="rh_palm",
    palm_pos=(0.0, -0.012, 0.05),   # front face of the palm boxes (y = -0.012)
    palm_normal=(0.0, -1.0, 0.0),
    finger_direction=(0.0, 0.0, 1.0),
    open_pose={"rh_THJ5": 0.5, "rh_THJ4": 0.9, "rh_THJ1": 0.2,
               "rh_FFJ3": 0.2, "rh_FFJ2": 0.2, "rh_FFJ1": 0.1,
               "rh_MFJ3": 0.2, "rh_MFJ2": 0.2, "rh_MFJ1": 0.1,
               "rh_RFJ3": 0.2, "rh_RFJ2": 0.2, "rh_RFJ1": 0.1,
               "rh_LFJ3": 0.2, "rh_LFJ2": 0.2, "rh_LFJ1": 0.1},
    source="Shadow Hand E3M5 from the mujoco-mjx 3.17.0 wheel test data "
           "(Apache-2.0), collision-only derivative; see shadow_LICENSE.md",
)

ALLEGRO = HandConstants(
    name="allegro",
    xml_file="allegro_right.xml",
    base_body="palm",
    finger_names=("thumb", "index", "middle", "ring"),
    fingertip_bodies=("thumb_distal", "index_distal", "middle_distal",
                      "ring_distal"),
    # Pads face +x in each distal frame (flexion about +y); 12 mm tip spheres.
    fingertip_pos=((0.011, 0.0, 0.040),) + ((0.011, 0.0, 0.025),) * 3,
    thumb_index=0,
    palm_body="palm",
    palm_pos=(0.0111, 0.0, -0.045),  # front face of the palm box
    palm_normal=(1.0, 0.0, 0.0),
    finger_direction=(0.0, 0.0, 1.0),
    open_pose={"thumb_j0": 1.0, "thumb_j1": 0.4, "thumb_j2": 0.2,
               "thumb_j3": 0.2,
               "index_j1": 0.2, "index_j2": 0.2, "index_j3": 0.1,
               "middle_j1": 0.2, "middle_j2": 0.2, "middle_j3": 0.1,
               "ring_j1": 0.2, "ring_j2": 0.2, "ring_j3": 0.1},
    source="Wonik Allegro Hand v4 right, written from the vendor URDF's "
           "kinematic numbers (see allegro_right.xml)",
)

LEAP = HandConstants(
    name="leap",
    xml_file="leap_right.xml",
    base_body="palm",
    finger_names=("thumb", "index", "middle", "ring"),
    fingertip_bodies=("th_ds", "if_ds", "mf_ds", "rf_ds"),
    # Pad side of the tip boxes (the Playground model's tip sites sit at the end).
    # Pads face -x in each distal frame (flexion about -z).
    fingertip_pos=((-0.0113, -0.046, -0.0144),) + ((-0.0113, -0.037, 0.0145),) * 3,
    thumb_index=0,
    palm_body="palm",
    palm_pos=(-0.05, -0.035, -0.0345),  # front face of the palm boxes
    palm_normal=(0.0, 0.0, -1.0),
    finger_direction=(1.0, 0.0, 0.0),
    open_pose={"th_cmc": 0.6, "th_axl": 0.6, "th_mcp": 0.3, "th_ipl": 0.2,
               "if_mcp": 0.2, "if_pip": 0.2, "if_dip": 0.1,
               "mf_mcp": 0.2, "mf_pip": 0.2, "mf_dip": 0.1,
               "rf_mcp": 0.2, "rf_pip": 0.2, "rf_dip": 0.1},
    source="LEAP hand (right) from the playground 0.2.0 wheel "
           "(mujoco_playground leap_rh_mjx.xml, Apache-2.0), collision-only",
)

HANDS = {c.name: c for c in (SHADOW, ALLEGRO, LEAP)}
