"""The policy interface and the registry of policies by name.

A policy (a :class:`PolicyBase`) ranks the generated actions of a belief, best first; the
episode runner and the behaviour tree execute the first feasible one. A policy is named in
the registry and may take parameters, written ``name:key=value,key=value``
(e.g. ``mctsss:k=2,m=500``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, ClassVar, Protocol

import numpy as np

from staxbt.actions.generate import FULL, ActionSet, generate_actions
from staxbt.actions.planning import PlanningScene, scene_from_belief
from staxbt.config import Config
from staxbt.perception.belief import Belief
from staxbt.render.camera import Camera
from staxbt.world.action import Action
from staxbt.world.state import ShelfState


class PolicyError(ValueError):
    """A policy name or parameter is unusable."""


class Reach(Protocol):
    """What the arm can make of candidates, on the belief or on a predicted planning scene
    (a robot's ``ReachFilter``)."""

    def __call__(self, source: Belief | PlanningScene,
                 actions: list[Action]) -> list[Action]: ...

    def split(self, source: Belief | PlanningScene,
              actions: list[Action]) -> tuple[list[Action], list[Action]]: ...


@dataclass
class PolicyBase:
    """Defaults shared by the policies: no episode state, no preprocessing."""

    config: Config
    camera: Camera
    params: dict[str, Any] = field(default_factory=dict)
    # What the robot's arm can make, from the belief or from a predicted planning scene (a
    # robot's ReachFilter; None: any action): the candidates pass it before they are ranked.
    # Whoever pairs the policy with a robot sets it (the trial's context, the episode loop).
    reach: Reach | None = None
    name: ClassVar[str] = ""
    # name -> (type, default, doc[, (min, max)])
    PARAMS: ClassVar[dict[str, tuple]] = {}

    def __post_init__(self) -> None:
        self.reset()  # usable before an episode starts: as after reset(seed=0)

    def reset(self, truth: Callable[[], ShelfState] | None = None, seed: int = 0) -> None:
        """Start an episode; ``truth`` gives the true state to the policies allowed to read it."""
        self._ties = np.random.default_rng([seed, 7])

    def ties(self) -> np.random.Generator:
        """The episode's generator for breaking equal scores (seeded by :meth:`reset`).

        Exact distributions tie exactly (often at zero, when no action touches the target's
        support), where a learned one never does; a fixed tie order would repeat the same
        useless move forever.
        """
        return self._ties

    def candidates(self, belief: Belief, kinds: ActionSet = FULL,
                   scene: PlanningScene | None = None) -> list[Action]:
        """The generated actions of ``kinds`` on the belief (its planning ``scene``, when the
        caller has it) that the arm can make."""
        scene = scene_from_belief(belief) if scene is None else scene
        return self.reachable(belief, generate_actions(scene, self.config, self.camera, kinds))

    def reachable(self, source: Belief | PlanningScene, actions: list[Action]) -> list[Action]:
        """Those of ``actions`` the paired robot's arm can make (all, without a robot)."""
        return self.split_by_reach(source, actions)[0]

    def split_by_reach(self, source: Belief | PlanningScene,
                       actions: list[Action]) -> tuple[list[Action], list[Action]]:
        """The actions the arm can make (a push cut to where its tool can go), and those of
        ``actions`` it cannot make at all (none without a robot)."""
        return (actions, []) if self.reach is None else self.reach.split(source, actions)

    def preprocess(self, state: ShelfState) -> ShelfState:
        """Change the shelf before the episode (only DAR (destacked) does)."""
        return state

    def param(self, key: str) -> Any:
        return self.params.get(key, self.PARAMS[key][1])


_REGISTRY: dict[str, type[PolicyBase]] = {}


def register(cls: type[PolicyBase]) -> type[PolicyBase]:
    """Class decorator: make a policy available under ``cls.name``."""
    _REGISTRY[cls.name] = cls
    return cls


def policy_names() -> list[str]:
    _load_builtins()
    return sorted(_REGISTRY)


@dataclass(frozen=True)
class PolicySpec:
    """A parsed ``name:key=value,...`` string."""

    name: str
    params: tuple[tuple[str, Any], ...] = ()

    def __str__(self) -> str:
        if not self.params:
            return self.name
        return self.name + ":" + ",".join(f"{k}={v}" for k, v in self.params)


def parse_spec(text: str) -> PolicySpec:
    """Parse and validate a policy string against the registry."""
    _load_builtins()
    name, _, rest = text.strip().partition(":")
    if name not in _REGISTRY:
        raise PolicyError(f"unknown policy {name!r}; known: {', '.join(sorted(_REGISTRY))}")
    cls = _REGISTRY[name]
    params = []
    for item in filter(None, (p.strip() for p in rest.split(","))):
        key, eq, value = item.partition("=")
        if not eq or key not in cls.PARAMS:
            known = ", ".join(f"{k} ({v[2]})" for k, v in cls.PARAMS.items()) or "none"
            raise PolicyError(f"policy {name!r}: bad parameter {item!r}; parameters: {known}")
        kind = cls.PARAMS[key][0]
        try:
            number = kind(value)
        except ValueError:
            raise PolicyError(f"policy {name!r}: parameter {key} must be {kind.__name__}, "
                              f"got {value[:40]!r}") from None
        lo, hi = cls.PARAMS[key][3] if len(cls.PARAMS[key]) > 3 else (-math.inf, math.inf)
        if not lo <= number <= hi:  # NaN fails too
            raise PolicyError(f"policy {name!r}: parameter {key} must lie in [{lo}, {hi}], "
                              f"got {value[:40]}")
        params.append((key, number))
    return PolicySpec(name, tuple(params))


def make_policy(spec: str | PolicySpec, config: Config, camera: Camera) -> PolicyBase:
    """Build a policy from its name (and parameters)."""
    spec = parse_spec(spec) if isinstance(spec, str) else spec
    return _REGISTRY[spec.name](config, camera, dict(spec.params))


def _load_builtins() -> None:
    # The policy modules register themselves on import; import them on first use.
    from staxbt.policies import baseline, darss, mctsss, oracle, reveal  # noqa: F401
