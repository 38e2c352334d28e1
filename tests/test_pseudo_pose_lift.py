"""scripts/pseudo_pose_lift.py: row selection, servo targets, the table."""
import importlib.util
import json
import pathlib
import types

import mujoco
import numpy as np
import pytest

_PATH = pathlib.Path(__file__).resolve().parents[1] / "scripts" / "pseudo_pose_lift.py"
_spec = importlib.util.spec_from_file_location("pseudo_pose_lift", _PATH)
ppl = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(ppl)

# per bank row, as main() reads them from the objects manifest and the maps
# (rows: mug_0000#0, mug_0000#1, mug_0001#0, mug_0001#1, kettle_0000#2 and
# kettle_0000#2 at x1.5)
CATS = ["mug", "mug", "mug", "mug", "kettle", "kettle"]
PARTS = ["body", "handle", "body", "handle", "handle", "handle"]


def test_select_rows_caps_each_category_part():
  assert ppl.select_rows(CATS, PARTS, [], [], 1) == [0, 1, 4]
  assert ppl.select_rows(CATS, PARTS, ["mug"], ["handle"], 5) == [1, 3]
  assert ppl.select_rows(CATS, PARTS, ["kettle"], [], 5) == [4, 5]
  assert ppl.select_rows(CATS, PARTS, ["pan"], [], 5) == []


def test_actuator_lengths_are_the_joint_and_tendon_positions():
  """A position servo holding qpos has its target at the actuator length: the
  joint angle for a joint actuator, sum coef * angle for a fixed tendon."""
  m = mujoco.MjModel.from_xml_string("""
  <mujoco><worldbody><body><joint name="a" axis="0 1 0"/><geom size=".01"/>
    <body pos="0 0 .1"><joint name="b" axis="0 1 0"/><geom size=".01"/></body>
  </body></worldbody>
  <tendon><fixed name="t"><joint joint="a" coef="1"/><joint joint="b" coef="0.5"/></fixed></tendon>
  <actuator><position joint="a" kp="10"/><position tendon="t" kp="10"/></actuator></mujoco>""")
  q = np.array([0.3, -0.8])
  np.testing.assert_allclose(ppl.actuator_lengths(m, q), [0.3, 0.3 - 0.4], atol=1e-12)


def test_summarise_counts_lifts_and_lifts_on_the_part():
  rows = [{"row": 1, "finite": True, "lifted": True, "sad_cm": 1.0, "touching_closed": 3,
           "opposition": 0.9, "rise_m": 0.12, "stalled_cm": 0.2, "pushed_cm": 0.5},
          {"row": 3, "finite": True, "lifted": True, "sad_cm": 6.0, "touching_closed": 1,
           "opposition": None, "rise_m": 0.08, "stalled_cm": 4.0, "pushed_cm": 2.5},
          {"row": 0, "finite": True, "lifted": False, "sad_cm": 9.0, "touching_closed": 2,
           "rise_m": -0.12, "stalled_cm": 0.0, "pushed_cm": 18.0},
          {"row": 4, "finite": False, "lifted": False, "sad_cm": None, "rise_m": None}]
  table = ppl.summarise(rows, CATS, PARTS)
  assert table["mug:handle"] == {"rows": 2, "lifted": 2, "lifted_pct": 100.0,
                                 "lifted_on_part_pct": 50.0,
                                 "median_sad_cm_lifted": 3.5, "nonfinite": 0,
                                 "closed_on_object_pct": 50.0, "thumb_opposed_pct": 50.0}
  assert table["mug:body"]["lifted_pct"] == 0.0
  assert table["mug:body"]["median_sad_cm_lifted"] is None
  assert table["mug:body"]["closed_on_object_pct"] == 100.0
  assert table["kettle:handle"]["nonfinite"] == 1
  total = ppl.overall(rows)
  assert total["rows"] == 4 and total["lifted_pct"] == 50.0
  assert total["thumb_opposed_pct"] == 25.0
  assert (total["lifted_pct_opposed"], total["rows_opposed"]) == (100.0, 1)
  assert total["lifted_pct_not_opposed"] == pytest.approx(100.0 / 3)
  assert total["median_sad_closed_cm"] is None  # no row recorded it
  # stopped 1 cm above the pose; pushed 2 cm across; ended 3 cm below (the
  # non-finite row counts as none of them)
  assert (total["stalled_pct"], total["pushed_pct"], total["fell_pct"]) == (25.0, 50.0, 25.0)
  md = ppl.markdown(table, total, ppl.parse_args([str(_PATH.parent), "/tmp/unused"]))
  assert "| mug:handle | 2 | 50 | 50 | 100 | 50 | 3.5 |" in md
  assert "| kettle:handle | 1 | 0 | 0 | 0 | 0 | - |" in md
  assert "All 4 rows: thumb opposed 25.0 %" in md
  assert "above the pose in 25.0 % of rows" in md and "table in 50.0 %" in md
  assert "Lifted: 50.0 % of the pushed rows, 50.0 % of the others" in md
  assert "the lift starts from the pose height" in md


def test_thumb_opposition_tells_a_pinch_from_a_spread_and_a_push():
  # a 2 cm slab between x = 0 and x = 0.02: thumb on the face at x = 0, two
  # fingers on the face at x = 0.02
  points = np.array([[0.0, 0, 0], [0.02, -0.005, 0], [0.02, 0.005, 0], [5, 5, 5]])
  valid = np.array([True, True, True, False])
  targets = np.array([[0.001, 0, 0], [0.019, -0.005, 0], [0.019, 0.005, 0]])  # thumb first
  pinch = np.array([[-1.0, 0, 0], [1, 0, 0], [1, 0, 0], [0, 0, 1]])     # outward
  assert ppl.thumb_opposition(targets, points, pinch, valid) == pytest.approx(1.0, abs=0.01)
  spread = -pinch                        # the faces of a gap, facing each other
  assert ppl.thumb_opposition(targets, points, spread, valid) == pytest.approx(-1.0, abs=0.01)
  across = np.array([[0.0, 0, 1], [0, 0, 1], [0, 0, 1], [1, 0, 0]])     # all facing up
  assert ppl.thumb_opposition(targets, points, across, valid) == pytest.approx(0.0, abs=0.01)
  # the invalid point is never the nearest, however close a target is to it
  far = targets.copy()
  far[1] = [4.9, 5, 5]
  assert ppl.thumb_opposition(far, points, pinch, valid) > 0.5
  # the thumb need not be finger 0
  assert ppl.thumb_opposition(targets[::-1], points, pinch, valid, thumb=2) == \
      pytest.approx(1.0, abs=0.01)


def test_a_missing_run_folder_is_named(tmp_path, capsys):
  with pytest.raises(SystemExit):
    ppl.parse_args([str(tmp_path / "nope"), str(tmp_path / "out")])
  assert "nope" in capsys.readouterr().err


def test_trace_line_names_the_hand_bodies_touching_the_object():
  """A box resting on the floor (the world body: the table) and a finger pad
  pressed on it: only the pad is listed."""
  m = mujoco.MjModel.from_xml_string("""
  <mujoco><worldbody><geom type="plane" size="1 1 .1"/>
    <body name="wrist"><joint name="z" type="slide" axis="0 0 1"/>
      <body name="rh_ffdistal" pos="0 0 .095"><geom size=".01"/></body></body>
    <body name="object" pos="0 0 .05"><freejoint/><geom type="box" size=".05 .05 .05"/></body>
  </worldbody><actuator><position joint="z" kp="10"/></actuator></mujoco>""")
  d = mujoco.MjData(m)
  mujoco.mj_forward(m, d)
  idx = types.SimpleNamespace(object_body=m.body("object").id, wrist_qpos=np.array([0, 0, 0]))
  obj_q = int(m.jnt_qposadr[m.body_jntadr[idx.object_body]])
  line = ppl.trace_line(m, d, idx, obj_q, 0, "close", 0.3)
  assert line.startswith("  close    0.3 s  object (+0.000, +0.000, 0.050) m")
  assert line.endswith("touching: rh_ffdistal")
  d.qpos[0] = 0.2  # the pad lifted clear
  mujoco.mj_forward(m, d)
  assert ppl.trace_line(m, d, idx, obj_q, 0, "lift", 1.0).endswith("touching: -")


def test_descent_waypoints_back_off_along_the_palm_normal():
  start = np.array([0.0, 0.0, 0.5, 0.0, 0.0, 0.0])
  goal = np.array([0.1, 0.0, 0.2, 0.0, np.pi / 2, 0.0])  # Ry(90 deg): normal +x
  np.testing.assert_allclose(ppl.approach_direction(goal), [1.0, 0.0, 0.0], atol=1e-6)
  assert len(ppl.descent_waypoints(start, goal, 0.0)) == 2
  _, over, pre, end = ppl.descent_waypoints(start, goal, 0.05)
  np.testing.assert_allclose(pre[:3], [0.05, 0.0, 0.2], atol=1e-6)  # 5 cm back
  np.testing.assert_allclose(over[:3], [0.05, 0.0, 0.5], atol=1e-6)  # at start height
  np.testing.assert_allclose(end, goal)
  legs = [start, over, pre, goal]
  np.testing.assert_allclose(ppl.along_waypoints(legs, 0.0), start)
  np.testing.assert_allclose(ppl.along_waypoints(legs, 0.5), 0.5 * (over + pre))
  np.testing.assert_allclose(ppl.along_waypoints(legs, 1.0), goal)


def test_pose_penetration_finds_the_deepest_hand_geom_and_skips_the_table():
  """A two-geom 'hand' (a fingertip and a palm body) over a box object."""
  m = mujoco.MjModel.from_xml_string("""
  <mujoco><worldbody><geom type="plane" size="1 1 .1"/>
    <body name="obj" pos="0 0 .05"><freejoint/><geom type="box" size=".05 .05 .05"/></body>
    <body name="wrist"><joint type="slide" axis="1 0 0"/><joint type="slide" axis="0 1 0"/>
      <joint type="slide" axis="0 0 1"/><joint axis="1 0 0"/><joint axis="0 1 0"/>
      <joint axis="0 0 1"/><geom name="palm" size=".01" pos="0 0 .1"/>
      <body name="tip"><joint name="f" type="slide" axis="0 0 1"/>
        <geom size=".01" pos=".03 0 .1"/><site name="pad" pos=".03 0 .1"/></body>
    </body></worldbody></mujoco>""")
  idx = types.SimpleNamespace(object_body=m.body("obj").id, wrist_qpos=np.arange(7, 13),
                              finger_qpos=np.array([13]),
                              fingertip_sites=np.array([m.site("pad").id]))
  qpos = np.zeros(m.nq)
  qpos[:7] = [0, 0, 0.05, 1, 0, 0, 0]
  # wrist at the object's origin + (0, 0, 0.003): the palm sphere (z 0.103,
  # r 0.01) is 7 mm into the box top (z 0.1 world); the tip lowered 2 cm more
  tip, hand, per_tip = ppl.pose_penetration(
      m, idx, qpos, np.array([0, 0, -0.047, 0, 0, 0.0]), np.array([-0.02]))
  assert hand == pytest.approx(0.007, abs=1e-4)
  assert tip == pytest.approx(0.027, abs=1e-4)
  assert per_tip == [tip]
  # the object sunk 1 cm into the table, the hand clear of it: the
  # object-table contact is not counted
  sunk = qpos.copy()
  sunk[2] = 0.04
  tip, hand, per_tip = ppl.pose_penetration(
      m, idx, sunk, np.array([0, 0, 0.2, 0, 0, 0.0]), np.array([0.0]))
  assert (tip, hand, per_tip) == (0.0, 0.0, [0.0])


def test_option_overrides_parse_and_apply():
  assert ppl.parse_option("cone=1") == ("cone", 1.0)
  for bad in ("cone", "no_such_field=1", "gravity=1", "cone=1.5"):  # gravity: a vector
    with pytest.raises(ValueError, match="MjOption"):
      ppl.parse_option(bad)
  m = mujoco.MjModel.from_xml_string("<mujoco/>")
  ppl.apply_options(m, {"cone": 1.0, "impratio": 10.0})
  assert m.opt.cone == 1 and m.opt.impratio == 10.0


def test_hand_holds_needs_a_hand_body_on_the_object():
  m = mujoco.MjModel.from_xml_string("""
  <mujoco><worldbody><geom type="plane" size="1 1 .1"/>
    <body name="obj" pos="0 0 .05"><freejoint/><geom type="box" size=".05 .05 .05"/></body>
    <body name="palm" pos="0 0 .2"><joint type="slide" axis="0 0 1"/><geom size=".01"/></body>
  </worldbody></mujoco>""")
  d = mujoco.MjData(m)
  mujoco.mj_forward(m, d)
  assert not ppl.hand_holds(m, d, m.body("obj").id)  # on the table only
  d.qpos[7] = -0.105  # the palm sphere's centre 5 mm under the box top
  mujoco.mj_forward(m, d)
  assert ppl.hand_holds(m, d, m.body("obj").id)


def test_resume_needs_the_same_settings(tmp_path):
  a = ppl.parse_args([str(_PATH.parent), str(tmp_path)])
  settings = ppl.run_settings(a)
  assert ppl.resume_problem(tmp_path, settings) is None  # nothing kept yet
  (tmp_path / "rows.jsonl").write_text('{"row": 0}\n')
  assert "older version" in ppl.resume_problem(tmp_path, settings)
  (tmp_path / ppl.SETTINGS_FILE).write_text(json.dumps(settings))
  # the defaults (a tuple for --seconds) survive the JSON round trip
  assert ppl.resume_problem(tmp_path, ppl.run_settings(a)) is None
  # rows are chosen, not made, by these: a resume may change them
  more = ppl.parse_args([str(_PATH.parent), str(tmp_path), "--per-group", "2",
                         "--categories", "mug"])
  assert ppl.resume_problem(tmp_path, ppl.run_settings(more)) is None
  other = ppl.parse_args([str(_PATH.parent), str(tmp_path), "--approach", "0.05"])
  assert "approach" in ppl.resume_problem(tmp_path, ppl.run_settings(other))
