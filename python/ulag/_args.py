"""Checks of the arguments of the public API: each refuses a value of the wrong kind with a
``TypeError`` and one out of range with a ``ValueError``, naming the argument, instead of
coercing it (``seeds=2.7``, ``seeds=True``, ``shifts_cm=["4"]``)."""

import numbers
import operator
import os

import numpy as np

#: The largest unsigned 32-bit integer: the most a seed count or a seed base may be.
U32_MAX = 2**32 - 1


def _kind(value):
    return f"{type(value).__name__} {_shown(value)}"


def _shown(value):
    """``repr(value)``, or how many digits it has where that is long."""
    text = repr(value)
    return text if len(text) <= 40 else f"<{len(text)} characters>"


def integer(value, name, lo, hi):
    """``value`` as an int in ``lo ..= hi``: an int or numpy integer, not a bool or a float."""
    if isinstance(value, (bool, np.bool_)):
        raise TypeError(f"{name} must be a whole number, not the bool {value!r}")
    try:
        v = operator.index(value)
    except TypeError:
        raise TypeError(f"{name} must be a whole number (an int), not {_kind(value)}") from None
    if not lo <= v <= hi:
        raise ValueError(f"{name}={_shown(v)} is out of range: expected {lo} to {hi}")
    return v


def real(value, name):
    """``value`` as a float: an int, a float or a numpy number, not a bool, a complex or a
    string."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name} must be a real number, not {_kind(value)}")
    try:
        return float(value)
    except OverflowError:
        raise ValueError(f"{name}={_shown(value)} is too large for a float") from None


def reals(values, name):
    """``values`` as a tuple of floats: a list, tuple or 1-d array of real numbers."""
    if isinstance(values, (str, bytes)) or not hasattr(values, "__iter__"):
        raise TypeError(f"{name} must be a list of numbers, not {_kind(values)}")
    return tuple(real(v, f"{name}[{i}]") for i, v in enumerate(values))


def reals_or_one(values, name):
    """``values`` as a tuple of floats: one real number, or a list, tuple or 1-d array of
    them."""
    if isinstance(values, (bool, np.bool_)):
        raise TypeError(f"{name} must be a number or a list of numbers, not the bool {values!r}")
    if isinstance(values, numbers.Real):
        return (real(values, name),)
    if isinstance(values, (str, bytes)) or not hasattr(values, "__iter__"):
        raise TypeError(f"{name} must be a number or a list of numbers, not {_kind(values)}")
    return reals(values, name)


def names(values, name, what="mode name", whats="mode names"):
    """``values`` as a tuple of str: one str, or a list or tuple of them (each a ``what``;
    ``whats``, their plural)."""
    if isinstance(values, str):
        return (values,)
    if not hasattr(values, "__iter__"):
        raise TypeError(f"{name} must be one {what} or a list of {whats}, not {_kind(values)}")
    out = tuple(values)
    for i, v in enumerate(out):
        if not isinstance(v, str):
            raise TypeError(f"{name}[{i}] must be a {what} (a str), not {_kind(v)}")
    return out


def flag(value, name):
    """``value`` as a bool: True or False (or a numpy bool), not 0, 1 or a string."""
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    raise TypeError(f"{name} must be True or False, not {_kind(value)}")


def path(value, name):
    """``value`` as a str path: a str or an os.PathLike."""
    try:
        p = os.fspath(value)
    except TypeError:
        raise TypeError(
            f"{name} must be a path (a str or os.PathLike), not {_kind(value)}"
        ) from None
    if isinstance(p, bytes):
        p = os.fsdecode(p)
    return p
