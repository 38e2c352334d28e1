"""Evaluation metrics against plain NumPy/Python references on synthetic episodes."""

import itertools
import math

import numpy as np
import pytest
from scipy import stats

from second_grasp_jax.train import evaluate, metrics


def _hold_reference(dist, alive, radius, k):
  out = []
  for d, a in zip(dist, alive):
    best = run = 0
    for x, live in zip(d, a):
      run = run + 1 if (x < radius and live) else 0
      best = max(best, run)
    out.append(best >= k)
  return np.array(out)


@pytest.fixture(scope="module")
def episodes():
  rng = np.random.default_rng(0)
  e, t = 60, 50
  dist = rng.uniform(0.0, 0.12, (e, t))
  # Some episodes hold near the goal for a long stretch, some only flicker.
  for i in range(0, e, 3):
    s = rng.integers(0, 25)
    dist[i, s:s + rng.integers(15, 25)] = 0.01
  alive = np.ones((e, t), bool)
  for i in range(0, e, 7):
    alive[i, rng.integers(10, t):] = False
  sad = rng.uniform(0.0, 0.08, e)
  joints = rng.normal(size=(e, 5))
  return dist, alive, sad, joints


def test_hold_and_latched_rules_match_a_python_loop(episodes):
  dist, alive, _, _ = episodes
  got = metrics.hold_success(dist, alive, 0.05, 20)
  np.testing.assert_array_equal(got, _hold_reference(dist, alive, 0.05, 20))
  assert 0 < got.sum() < len(got)  # both outcomes occur
  latched = metrics.latched_success(dist, alive, 0.05)
  ref = np.array([any(x < 0.05 and a for x, a in zip(d, al))
                  for d, al in zip(dist, alive)])
  np.testing.assert_array_equal(latched, ref)
  assert np.all(latched >= got) and latched.sum() > got.sum()


def test_dead_steps_do_not_count():
  dist = np.zeros((1, 30))
  alive = np.zeros((1, 30), bool)
  alive[0, :19] = True
  assert not metrics.hold_success(dist, alive, 0.05, 20)[0]
  alive[0, :20] = True
  assert metrics.hold_success(dist, alive, 0.05, 20)[0]


def test_summary_matches_numpy_references(episodes):
  dist, alive, sad, joints = episodes
  succ = _hold_reference(dist, alive, 0.05, 20)
  latched = metrics.latched_success(dist, alive, 0.05)
  seeds = np.arange(len(succ)) % 2
  s = metrics.summarize(succ, latched, sad, joints, seed_index=seeds,
                        bootstrap_samples=300)
  assert s["gsr"]["value"] == pytest.approx(succ.mean())
  assert s["gsr_latched"]["value"] == pytest.approx(latched.mean())
  assert s["msad_cm"]["value"] == pytest.approx(100 * sad[succ].mean())
  isr = np.mean([g and d < 0.04 for g, d in zip(succ, sad)])
  assert s["isr"]["value"] == pytest.approx(isr)
  q = joints[succ]
  sd = np.mean([np.linalg.norm(a - b) for a, b in itertools.combinations(q, 2)])
  assert s["sd"]["value"] == pytest.approx(sd, rel=1e-9)
  lo, hi = s["sd"]["ci"]
  assert lo < sd < hi
  x = 100 * sad[succ]
  ref_t = stats.t.interval(0.95, len(x) - 1, loc=x.mean(), scale=stats.sem(x))
  np.testing.assert_allclose(s["msad_cm"]["ci"], ref_t, rtol=1e-9)
  assert s["per_seed_gsr"] == pytest.approx([succ[seeds == 0].mean(),
                                             succ[seeds == 1].mean()])


def test_wilson_interval_known_values():
  # Wilson score interval for 8/10 at 95 %: (0.4902, 0.9433) (textbook value).
  lo, hi = metrics.wilson_interval(8, 10, 0.95)
  assert lo == pytest.approx(0.4902, abs=1e-4) and hi == pytest.approx(0.9433, abs=1e-4)
  lo, hi = metrics.wilson_interval(0, 20)
  assert lo == 0.0 and hi == pytest.approx(0.1611, abs=1e-4)
  assert all(math.isnan(v) for v in metrics.wilson_interval(0, 0))


def test_sd_and_msad_need_successes():
  s = metrics.summarize(np.zeros(4, bool), np.zeros(4, bool), np.full(4, 0.01),
                        np.ones((4, 3)))
  assert math.isnan(s["sd"]["value"]) and math.isnan(s["msad_cm"]["value"])
  assert s["isr"]["value"] == 0.0


def test_episode_records_take_the_last_live_step():
  class C:  # the config fields episode_records reads
    class eval:
      success_radius, success_steps, isr_threshold = 0.05, 2, 0.04
  alive = np.array([[1, 1, 1, 0], [1, 1, 1, 1]], bool)
  raw = {"alive": alive, "goal_dist": np.array([[0.1, 0.0, 0.0, 0.0],
                                                [0.0, 0.1, 0.0, 0.1]]),
         "sad": np.array([[9, 8, 0.03, 5], [1, 2, 3, 0.05]]),
         "joint_pos": np.arange(16.0).reshape(2, 4, 2)}
  rec = evaluate.episode_records(raw, C)
  np.testing.assert_array_equal(rec["success"], [True, False])
  np.testing.assert_array_equal(rec["success_latched"], [True, True])
  np.testing.assert_allclose(rec["sad"], [0.03, 0.05])
  np.testing.assert_allclose(rec["joints"], [[4, 5], [14, 15]])
  np.testing.assert_array_equal(rec["touched"], [True, False])


def test_episode_records_fall_back_to_the_env_success_flags():
  class C:
    class eval:
      success_radius, success_steps, isr_threshold = 0.05, 2, 0.04
  alive = np.array([[1, 1, 1, 0], [1, 1, 1, 1]], bool)
  raw = {"alive": alive, "success": np.array([[0, 0, 1, 0], [0, 0, 0, 0]]),
         "success_latched": np.array([[0, 1, 1, 1], [0, 1, 1, 1]]),
         "touched": np.array([[0, 0, 1, 0], [1, 1, 1, 0]])}
  rec = evaluate.episode_records(raw, C)
  np.testing.assert_array_equal(rec["success"], [True, False])
  np.testing.assert_array_equal(rec["success_latched"], [True, True])
  np.testing.assert_array_equal(rec["touched"], [True, False])
  assert np.isnan(rec["sad"]).all()


def test_outcomes_split_failures_by_where_they_stopped():
  """One episode per outcome, checked against the rule written out by hand."""
  alive = np.ones((5, 6), bool)
  alive[4, 3:] = False  # dies before it could be held
  far, near = 0.2, 0.01
  goal = np.array([[far, near, near, near, far, far],   # held 3 steps: success
                   [far] * 6,                            # never lifted
                   [far] * 6,                            # lifted, never near
                   [far, near, far, near, far, far],     # reached, not held
                   [far, far, far, near, near, near]])  # near only after death
  height = np.array([[0.1, 0.2, 0.4, 0.4, 0.4, 0.4],
                     [0.1, 0.1, 0.12, 0.11, 0.1, 0.1],   # rose 2 cm < 5 cm
                     [0.1, 0.2, 0.3, 0.2, 0.1, 0.1],
                     [0.1, 0.4, 0.4, 0.4, 0.4, 0.4],
                     [0.1, 0.1, 0.1, 0.4, 0.4, 0.4]])    # rise after death ignored
  codes = metrics.outcomes(goal, height, alive, radius=0.05, hold_steps=3,
                           lift_threshold=0.05)
  names = [metrics.OUTCOMES[c] for c in codes]
  assert names == ["success", "not_lifted", "lifted_not_reached",
                   "reached_not_held", "not_lifted"]
  shares = metrics.outcome_shares(codes)
  assert shares == {"success": 0.2, "not_lifted": 0.4, "lifted_not_reached": 0.2,
                    "reached_not_held": 0.2}


def test_episode_records_carry_outcomes_when_the_env_reports_height():
  class C:
    class eval:
      success_radius, success_steps, isr_threshold, lift_threshold = 0.05, 2, 0.04, 0.05
  alive = np.ones((2, 4), bool)
  raw = {"alive": alive, "goal_dist": np.array([[0.1, 0.0, 0.0, 0.0],
                                                [0.1, 0.1, 0.1, 0.1]]),
         "object_height": np.array([[0.1, 0.3, 0.4, 0.4], [0.1, 0.1, 0.1, 0.1]])}
  rec = evaluate.episode_records(raw, C)
  np.testing.assert_array_equal(rec["outcome"], [0, 1])
  assert "outcome" not in evaluate.episode_records(
      {k: v for k, v in raw.items() if k != "object_height"}, C)


def test_eval_batch_is_capped_on_the_cpu_only(capsys):
  assert evaluate.eval_batch(4096, "gpu") == 4096
  assert evaluate.eval_batch(8, "cpu") == 8
  assert evaluate.eval_batch(64, "cpu") == evaluate.CPU_MAX_EVAL_ENVS
  assert "lowered" in capsys.readouterr().err


def test_intent_rows_pool_by_category_and_part():
  from second_grasp_jax.train import config as train_config
  from second_grasp_jax.train import evaluate
  cfg = train_config.load("cpu-smoke")
  thr = cfg.eval.isr_threshold
  # mug 0 and mug 1: body / handle; bottle 2: neck / "neck 2"; 2 episodes each.
  obj = np.array([0, 0, 0, 0, 1, 1, 1, 1, 2, 2, 2, 2])
  intent = np.array([0, 0, 1, 1, 0, 0, 1, 1, 0, 0, 1, 1])
  touched = np.array([1, 1, 0, 1, 1, 0, 0, 0, 1, 1, 1, 0], bool)
  success = np.array([1, 1, 1, 1, 1, 1, 1, 0, 1, 1, 1, 1], bool)
  sad = np.array([.01, .01, .05, .02, .01, .09, .08, .01, .01, np.nan, .03, .02])
  rec = {"object_index": obj, "intent_index": intent, "touched": touched,
         "success": success, "sad": sad, "success_latched": success,
         "joints": np.zeros((12, 2)), "seed": np.zeros(12, int)}
  cats = {0: "mug", 1: "mug", 2: "bottle"}
  names = {(0, 0): "body", (0, 1): "handle", (1, 0): "body", (1, 1): "handle",
           (2, 0): "neck", (2, 1): "neck 2"}
  out = evaluate.breakdown(rec, cfg, cats, names,
                          {0: "mug_0", 1: "mug_1", 2: "bottle_0"})
  parts = out["intent_parts"]
  assert set(parts) == {"mug:body", "mug:handle", "bottle:neck"}
  # each object's own rows are named by its id
  assert "mug_1:handle" in out["intents"] and "bottle_0:neck 2" in out["intents"]
  assert out["intents"]["mug_1:handle"]["object_index"] == 1
  handle = parts["mug:handle"]  # episodes 2, 3, 6, 7
  assert handle["episodes"] == 4
  assert handle["touched_requested_part"]["value"] == pytest.approx(1 / 4)
  # ISR: success and SAD < threshold; episode 7 has SAD 0.01 but failed.
  assert handle["isr"] == pytest.approx(np.mean([.05 < thr, .02 < thr, .08 < thr, False]))
  assert handle["gsr"] == pytest.approx(3 / 4)
  neck = parts["bottle:neck"]  # "neck 2" pools with "neck"; a nan SAD is no hit
  assert neck["episodes"] == 4 and neck["isr"] == pytest.approx(3 / 4)
  md = evaluate.markdown_table({"splits": {"train": {
      "overall": evaluate.summarize_records(rec, cfg), "per_category": {},
      "intents": {}, "intent_parts": parts}}})
  assert "| mug:handle | 4 | 25.0 [" in md


def test_conditions_name_what_departs_from_the_objects_as_made():
  from second_grasp_jax.train import config as train_config
  assert evaluate.conditions(train_config.load("cpu-smoke").eval) == []
  ev = train_config.load("cpu-smoke", ["eval.max_extent=0.15", "eval.object_scale=0.8",
                                       "eval.mass_scale=0.25",
                                       "eval.categories=('kettle',)"]).eval
  assert evaluate.conditions(ev) == [
      "objects larger than 0.15 m (half diagonal) scaled down to it (eval.max_extent)",
      "every object at x0.8 size (eval.object_scale)", "masses x0.25 (eval.mass_scale)",
      "categories kettle only (eval.categories)"]
  fit = train_config.load("cpu-smoke", ["eval.fit_extent=0.06"]).eval
  assert evaluate.conditions(fit) == [
      "every object scaled to a 0.06 m half diagonal (eval.fit_extent)"]
