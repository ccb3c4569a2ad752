"""Small helpers with no physics in them: input canonicalisation and value checks."""

from __future__ import annotations

import difflib
from collections.abc import Iterable

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np


def is_concrete(x) -> bool:
    """True when `x` holds actual values (not a tracer inside jit/vmap/grad)."""
    return not isinstance(x, jax.core.Tracer)


def float_dtype(*xs):
    """The floating dtype results should carry: that of the inputs, or JAX's default float."""
    dtypes = [jnp.asarray(x).dtype for x in xs if x is not None]
    inexact = [d for d in dtypes if jnp.issubdtype(d, jnp.inexact)]
    if inexact:
        return jnp.result_type(*inexact)
    return jnp.result_type(float)


def check_value(x, bad, message: str):
    """Raise `ValueError(message)` if `bad(x)` holds.

    With concrete values the check is an ordinary Python `raise` (clear traceback, nothing lost); under
    `jit`/`vmap`/`grad` it becomes an `eqx.error_if` on the returned array, so callers must use the result.
    """
    if is_concrete(x):
        if bool(np.any(np.asarray(bad(x)))):
            raise ValueError(message)
        return x
    return eqx.error_if(x, bad(x), message)


def check_positive_scalar(value, name: str, unit: str, dtype):
    """Canonicalise a positive physical scalar to an array of `dtype`, or raise naming the bad value."""
    arr = jnp.asarray(value, dtype=dtype)
    if arr.shape != ():
        raise ValueError(f"`{name}` must be a scalar ({unit}), got shape {arr.shape}.")
    if is_concrete(arr):
        v = float(arr)
        if not np.isfinite(v) or v <= 0:
            raise ValueError(f"`{name}` must be a finite positive number ({unit}), got {value!r}.")
        return arr
    return eqx.error_if(arr, ~(jnp.isfinite(arr) & (arr > 0)), f"`{name}` must be finite and > 0 ({unit}).")


def nearest(word: str, options: Iterable[str]) -> str:
    """' Did you mean X?' for a misspelt key, or an empty string."""
    options = list(options)
    case = [o for o in options if o.lower() == word.lower() and o != word]  # 'FTS' for 'fts'
    swapped = [o for o in options if sorted(o) == sorted(word) and o != word]  # transposed letters
    match = case or swapped or difflib.get_close_matches(word, options, n=1, cutoff=0.6)
    return f" Did you mean {match[0]!r}?" if match else ""
