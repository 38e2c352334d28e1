"""The env bench's report table (envs/bench.py), without running an env."""

from second_grasp_jax.envs import bench


def _lift(sps):
  return {"steps_per_s": sps, "distinct_objects": 4, "rollout_compile_s": 1.0,
          "nan_resets": 0.0}


def _report(**extra):
  r = {"command": "x", "machine": "m", "devices": ["cpu:0"], "impl": "warp",
       "date": "d", "load_average_1min": 0.0, "ctrl_dt": 1 / 60, "substeps": 2,
       "sim_dt": 1 / 120, "bank_rows": 4, "env": "ShadowLift",
       "lift": {"16": _lift(1234.0)},
       "playground": {"ok": True, "impl": "warp", "results": {"16": _lift(99.0)}}}
  r.update(extra)
  return r


def test_markdown_has_a_row_per_impl_and_world_count():
  md = bench._markdown(_report(by_impl={"warp": {"lift": {"16": _lift(1234.0)}},
                                        "jax": {"lift": {"16": _lift(567.0)}}}))
  assert "| ShadowLift | warp | 16 | 4 | 1,234 |" in md
  assert "| ShadowLift | jax | 16 | 4 | 567 |" in md
  assert "| Playground LeapCubeReorient (peer) | warp | 16 | 1 | 99 |" in md


def test_markdown_of_a_single_impl_report_from_before_by_impl():
  md = bench._markdown(_report())
  assert "| ShadowLift | warp | 16 | 4 | 1,234 |" in md


def test_default_impls_is_jax_without_a_gpu():
  assert bench.default_impls(False) == ["jax"]


def test_merge_keeps_earlier_world_counts_of_every_impl():
  key = {"machine": "m", "impl": "warp", "env": "ShadowLift", "steps": 5}
  old = {**key, "by_impl": {"warp": {"lift": {"1024": _lift(10.0)}},
                            "jax": {"lift": {"1024": _lift(5.0)}}},
         "playground": {"ok": True, "results": {}}, "playground_leap_steps_per_s": {"4096": 3.0}}
  new = {**key, "by_impl": {"warp": bench._impl_entry({"16384": _lift(20.0)})},
         "playground": {"ok": False}, "playground_leap_steps_per_s": {"4096": None}}
  bench.merge_previous(new, old)
  assert new["by_impl"]["warp"]["control_steps_per_s"] == {"1024": 10.0, "16384": 20.0}
  assert new["by_impl"]["jax"]["control_steps_per_s"] == {"1024": 5.0}
  assert new["playground_leap_steps_per_s"] == {"4096": 3.0}


def test_merge_reads_a_report_from_before_by_impl_and_ignores_other_machines():
  key = {"machine": "m", "impl": "jax", "env": "ShadowLift", "steps": 5}
  new = {**key, "by_impl": {"jax": bench._impl_entry({"16": _lift(2.0)})},
         "playground": {"ok": True}}
  bench.merge_previous(new, {**key, "lift": {"8": _lift(1.0)}})
  assert list(new["by_impl"]["jax"]["lift"]) == ["8", "16"]
  bench.merge_previous(new, {**key, "machine": "other", "lift": {"4": _lift(1.0)}})
  assert "4" not in new["by_impl"]["jax"]["lift"]
