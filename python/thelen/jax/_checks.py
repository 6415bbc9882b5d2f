"""What the public ``thelen.jax`` functions check before they compute.

* float64: the twin computes in float64 only. It does not switch JAX's global
  ``jax_enable_x64`` behind the user's back; a call with it off raises
  :class:`Float64Error` saying how to turn it on (``jax.config.update
  ("jax_enable_x64", True)`` at start-up, or ``with jax.enable_x64(True):``
  around the work). ``thelen.fit``, which takes and returns NumPy arrays,
  switches it on locally for its own duration instead.
* the domain: when the arguments are concrete (not traced by ``jit``,
  ``grad``, ``vmap``), they are checked with the NumPy API's own checks
  (``thelen.evaluate`` and friends), so a bad state gets the same
  ValueError naming the argument. Under a transformation nothing can be
  raised; there the functions are pure and return what the formulas give.
"""

from __future__ import annotations

import jax

from ..errors import ThelenError

__all__ = ["Float64Error", "require_x64", "is_concrete"]


class Float64Error(ThelenError, RuntimeError):
    """thelen.jax was called with JAX's float64 support off."""


def require_x64() -> None:
    if not jax.config.jax_enable_x64:  # type: ignore[attr-defined]
        raise Float64Error(
            "thelen.jax computes in float64 and JAX's float64 support is off: call "
            "jax.config.update('jax_enable_x64', True) at start-up, or work inside `with jax.enable_x64(True):`"
        )


def is_concrete(*trees) -> bool:
    """True when no leaf of the trees is a tracer (so the values can be checked in NumPy)."""
    return not any(isinstance(leaf, jax.core.Tracer) for leaf in jax.tree_util.tree_leaves(trees))
