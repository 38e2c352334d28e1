"""Stage 4: pseudo hand poses from contact maps by batched JAX damped-least-squares IK.

Modules: `kinematics` (MJX fingertip positions and Jacobians), `assign` (PCA finger
regions), `init` (initial pose h0), `solver` (DLS iterations, jit + vmap),
`pipeline` (contact_maps.npz -> pseudo_poses.npz), `metrics` (Cov.@tau),
`regions` (stand-in contact maps from meshes), `mink_peer`, `bench`, `cli`.
Import them explicitly, e.g. `from second_grasp_jax.ik import solver`.
"""
