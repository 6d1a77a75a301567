"""Renamed keyword arguments, functions and attributes: the old name keeps working for a while, with a warning."""

from __future__ import annotations

import functools
import warnings

__all__ = ["renamed_argument", "renamed_attribute", "renamed_function"]


def renamed_argument(new_value, old_value, *, old: str, new: str, default, where: str):
    """The value of a keyword renamed from ``old`` to ``new``.

    ``old_value`` is ``None`` unless the caller used the old name; then a
    :class:`DeprecationWarning` names both and the old value wins over an
    untouched ``new`` (``new_value == default``).  Giving both differently is an error.
    """
    if old_value is None:
        return new_value
    if new_value != default and new_value != old_value:
        raise TypeError(f"{where}: got both {new}={new_value!r} and its old name {old}={old_value!r}; use {new}=")
    warnings.warn(f"{where}: {old}= is renamed {new}=; the old name will go", DeprecationWarning, stacklevel=3)
    return old_value


def renamed_function(func, old: str, why: str = ""):
    """``func`` under its old name ``old``, warning a :class:`DeprecationWarning` at each call."""

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        warnings.warn(
            f"{old} is renamed {func.__name__}{' (' + why + ')' if why else ''}; the old name will go",
            DeprecationWarning,
            stacklevel=2,
        )
        return func(*args, **kwargs)

    wrapper.__name__ = wrapper.__qualname__ = old
    wrapper.__doc__ = f"Deprecated name of :func:`{func.__name__}`{': ' + why if why else ''}."
    return wrapper


def renamed_attribute(new: str, old: str, why: str = "") -> property:
    """A read-only property ``old`` returning the attribute ``new``, warning a :class:`DeprecationWarning`.

    Set as a class attribute: ``kind = renamed_attribute("family", "kind")`` makes ``obj.kind``
    return ``obj.family``.
    """

    def get(self):
        cls = type(self).__name__
        warnings.warn(
            f"{cls}.{old} is renamed {cls}.{new}{' (' + why + ')' if why else ''}; the old name will go",
            DeprecationWarning,
            stacklevel=2,
        )
        return getattr(self, new)

    return property(get, doc=f"Deprecated name of ``{new}``{': ' + why if why else ''} (read-only).")
