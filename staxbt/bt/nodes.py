"""Every staxbt node type, registered for one trial: the registry the trees load with."""

from __future__ import annotations

from staxbt.bt.conditions import CountStep, FailTrial, WithinHorizon
from staxbt.bt.context import TrialContext
from staxbt.bt.motion import ExecuteMotion, IsKinematicFailure, PlanMotion, ResetArm
from staxbt.bt.perception import Perceive, TargetVisible, VerifyVisibility
from staxbt.bt.registry import NodeRegistry, builtin_registry
from staxbt.bt.selection import MarkActionInfeasible, NextFeasibleAction, SelectAction

NEEDS_CONTEXT = (Perceive, SelectAction, PlanMotion, ExecuteMotion, ResetArm)
PLAIN = (TargetVisible, VerifyVisibility, NextFeasibleAction, MarkActionInfeasible,
         IsKinematicFailure, WithinHorizon, CountStep, FailTrial)


def staxbt_registry(context: TrialContext | None) -> NodeRegistry:
    """BT.CPP's built-ins plus the staxbt nodes, bound to ``context`` (None: for checking
    and documenting trees only; such nodes cannot tick)."""
    registry = builtin_registry()
    for node_class in NEEDS_CONTEXT:
        registry.register(node_class, context=context)
    for node_class in PLAIN:
        registry.register(node_class)
    return registry
