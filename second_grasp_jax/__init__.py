"""second-grasp-jax: SECOND-Grasp (semantic contact-guided dexterous grasping) in JAX.

Public surface for other JAX projects::

    from second_grasp_jax import contact, ik, envs, train

The stage subpackages are imported lazily so that `import second_grasp_jax` stays
cheap (no JAX or MuJoCo import until a stage is used).
"""

import importlib

from second_grasp_jax import compat as _compat

# Before any stage imports JAX: jaxlib 0.10's CPU Cholesky can deadlock (compat.py).
_compat.avoid_cpu_lapack_deadlock()

__version__ = "0.1.0"
__all__ = ["objects", "hands", "contact", "ik", "envs", "train"]


def __getattr__(name):
  if name in __all__:
    return importlib.import_module(f"{__name__}.{name}")
  raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
