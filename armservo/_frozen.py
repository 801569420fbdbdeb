"""Frozen dataclasses that are cheap to build: the result types made on every camera frame."""

from __future__ import annotations

import dataclasses
from typing import Any, TypeVar, dataclass_transform

T = TypeVar("T")

_FACTORY: Any = object()  # (the default of a field with a default_factory, in the signature)


@dataclass_transform(frozen_default=True, field_specifiers=(dataclasses.field,))
def frozen(cls: type[T]) -> type[T]:
    """``dataclass(frozen=True)`` with an ``__init__`` that sets every field at once.

    The frozen ``__init__`` that dataclasses writes calls ``object.__setattr__`` once per field
    (1.4 µs for 9 fields, 1.9 µs for 12); this one gives the instance its ``__dict__`` in one
    call (0.6-0.75 µs). Seven such objects are made every tick of the servo. Everything else is
    the dataclass's own: assignment raises ``FrozenInstanceError``, equality, repr, hash,
    ``dataclasses.replace`` and ``fields``. Not for classes with ``__post_init__``,
    ``InitVar``, ``kw_only`` or ``init=False`` fields (TypeError).
    """
    cls = dataclasses.dataclass(frozen=True)(cls)
    fields = dataclasses.fields(cls)  # type: ignore[arg-type]
    every: dict[str, Any] = cls.__dataclass_fields__  # type: ignore[attr-defined]
    # (an InitVar or ClassVar is in __dataclass_fields__, not in fields())
    if hasattr(cls, "__post_init__") or any(not f.init or f.kw_only for f in fields) or \
            len(fields) != len(every):
        raise TypeError(f"{cls.__name__}: frozen() takes plain fields only")
    params, factories = [], []
    space: dict[str, Any] = {"_set": object.__setattr__, "_FACTORY": _FACTORY}
    for f in fields:
        if f.default is not dataclasses.MISSING:
            space[f"_d_{f.name}"] = f.default
            params.append(f"{f.name}=_d_{f.name}")
        elif f.default_factory is not dataclasses.MISSING:
            space[f"_f_{f.name}"] = f.default_factory
            params.append(f"{f.name}=_FACTORY")
            factories.append(f"    if {f.name} is _FACTORY:\n        {f.name} = _f_{f.name}()\n")
        else:
            params.append(f.name)
    values = ", ".join(f"{f.name!r}: {f.name}" for f in fields)
    src = (f"def __init__(self, {', '.join(params)}):\n" + "".join(factories)
           + f"    _set(self, '__dict__', {{{values}}})\n")
    exec(src, space)  # (as dataclasses builds its own __init__)
    init = space["__init__"]
    init.__qualname__ = f"{cls.__qualname__}.__init__"
    init.__doc__ = cls.__init__.__doc__
    cls.__init__ = init  # type: ignore[method-assign]
    return cls
