"""The cheap frozen dataclasses: the same behaviour as dataclass(frozen=True)."""

from __future__ import annotations

import copy
import dataclasses
import pickle
from dataclasses import field

import pytest

from armservo._frozen import frozen


@frozen
class _Point:
    x: float
    y: float = 2.0
    tags: list[str] = field(default_factory=list)


@dataclasses.dataclass(frozen=True)
class _Reference:
    x: float
    y: float = 2.0
    tags: list[str] = field(default_factory=list)


def test_it_behaves_as_a_frozen_dataclass() -> None:
    for cls in (_Point, _Reference):
        p = cls(1.0)
        assert (p.x, p.y, p.tags) == (1.0, 2.0, [])
        assert cls(1.0, 3.0, ["a"]) == cls(x=1.0, y=3.0, tags=["a"]) != p
        assert cls(1.0).tags is not cls(1.0).tags  # a new list each time
        with pytest.raises(dataclasses.FrozenInstanceError):
            p.x = 4.0  # type: ignore[misc]
        with pytest.raises(dataclasses.FrozenInstanceError):
            del p.y
        assert dataclasses.replace(p, y=5.0) == cls(1.0, 5.0)
        assert [f.name for f in dataclasses.fields(p)] == ["x", "y", "tags"]
        assert dataclasses.asdict(p) == {"x": 1.0, "y": 2.0, "tags": []}
        assert pickle.loads(pickle.dumps(p)) == p == copy.deepcopy(p)
        with pytest.raises(TypeError):
            cls()  # type: ignore[call-arg]
        with pytest.raises(TypeError):
            cls(1.0, 2.0, [], 4)  # type: ignore[call-arg]
    assert repr(_Point(1.0)) == "_Point(x=1.0, y=2.0, tags=[])"
    assert hash(_Point(1.0, 3.0, None)) == hash(_Point(1.0, 3.0, None))  # type: ignore[arg-type]


def test_what_it_cannot_build_is_refused() -> None:
    class WithPostInit:
        x: float

        def __post_init__(self) -> None:
            pass

    class WithKwOnly:
        x: float = field(kw_only=True)

    class WithoutInit:
        x: float = field(init=False, default=0.0)

    for cls in (WithPostInit, WithKwOnly, WithoutInit):
        with pytest.raises(TypeError, match="plain fields"):
            frozen(cls)
