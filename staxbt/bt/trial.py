"""One trial run by a behaviour tree: load the XML, seed the blackboard, tick until done.

The tree decides everything; this module only starts it, watches the blackboard's step
counter to report each executed step, records every tick when asked, and reads the verdict.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import py_trees
from py_trees.common import Access, Status

from staxbt.bt.context import TrialContext
from staxbt.bt.loader import LoadedTree, load_tree
from staxbt.bt.nodes import staxbt_registry
from staxbt.bt.recorder import Recorder, action_json
from staxbt.config import Config
from staxbt.robots.base import Robot
from staxbt.world.scene import Scene, dumps

DEFAULT_TREE = Path(__file__).resolve().parent.parent.parent / "trees" / "stax_ray.xml"
MAX_TICKS = 100_000  # a tree that never finishes is stopped (a bug in the XML, say)


@dataclass(frozen=True)
class StepReport:
    """One executed step, as the run command prints it."""

    step: int
    action: str
    outcome: str
    visibility: float
    decision_s: float
    wall_s: float


@dataclass
class TrialResult:
    success: bool
    steps: int
    failure: str
    ticks: int
    wall_s: float
    reports: list[StepReport] = field(default_factory=list)
    interrupted: bool = False


def _seed_blackboard(values: dict) -> None:
    py_trees.blackboard.Blackboard.clear()
    client = py_trees.blackboard.Client(name="trial")
    for key, value in values.items():
        client.register_key(key=f"/{key}", access=Access.WRITE)
        client.set(f"/{key}", value)


def _get(key: str, default=None):
    return py_trees.blackboard.Blackboard.storage.get(f"/{key}", default)


def tree_outline(loaded: LoadedTree) -> list[dict]:
    """Every node in depth-first order with its depth: enough to print the tree later."""
    out = []

    def visit(node: py_trees.behaviour.Behaviour, depth: int) -> None:
        source = loaded.sources.get(node.id)
        out.append({"id": str(node.id), "name": node.name, "type": type(node).__name__,
                    "depth": depth, "line": source.line if source else None})
        for child in node.children:
            visit(child, depth + 1)

    visit(loaded.root, 0)
    return out


def load_trial_tree(tree: str | Path, context: TrialContext | None) -> LoadedTree:
    """The tree bound to a trial's context (TreeLoadError on a bad file)."""
    return load_tree(tree, staxbt_registry(context))


def run_tree_trial(robot: Robot, config: Config, scene: Scene, tree: str | Path = DEFAULT_TREE,
                   *, horizon: int, seed: int = 0, policy: str | None = None,
                   record: str | Path | None = None,
                   on_step: Callable[[StepReport], None] | None = None,
                   meta: dict | None = None) -> TrialResult:
    """Tick the tree on ``robot`` until it finishes; returns the verdict and the steps."""
    context = TrialContext(robot, config, seed=seed, policy_override=policy)
    loaded = load_trial_tree(tree, context)
    threshold = config.episode.visibility_threshold
    _seed_blackboard({"steps": 0, "horizon": horizon, "threshold": threshold, "failure": ""})
    recorder = Recorder(Path(record), loaded) if record else None
    if recorder:
        context.listeners.append(recorder.on_event)
        recorder.open({"scene": dumps(scene), "seed": seed, "robot": robot.name,
                       "policy": policy, "tree_file": str(tree),
                       "tree_xml": Path(tree).read_text() if Path(tree).exists() else str(tree),
                       "horizon": horizon, "threshold": threshold,
                       "config": config.to_dict(), "tree": tree_outline(loaded),
                       **(meta or {})})
    result = TrialResult(False, 0, "", 0, 0.0)
    start = time.perf_counter()
    last_step_at = start
    try:
        while result.ticks < MAX_TICKS:
            loaded.tree.tick()
            result.ticks += 1
            if recorder:
                recorder.after_tick(loaded.tree)
            steps = _get("steps", 0)
            if steps > result.steps:
                now = time.perf_counter()
                report = _report(steps, now - last_step_at)
                last_step_at = now
                result.steps = steps
                result.reports.append(report)
                if recorder:
                    recorder.step(_step_record(report))
                if on_step:
                    on_step(report)
            if loaded.root.status != Status.RUNNING:
                break
    except KeyboardInterrupt:
        result.interrupted = True
        raise
    finally:
        result.wall_s = time.perf_counter() - start
        result.success = loaded.root.status == Status.SUCCESS and not result.interrupted
        result.failure = "" if result.success else (
            "interrupted" if result.interrupted else _get("failure", "") or
            "the tree failed")
        if recorder:
            recorder.close({"verdict": "success" if result.success else "failure",
                            "steps": result.steps, "failure": result.failure,
                            "ticks": result.ticks, "wall_s": result.wall_s,
                            "interrupted": result.interrupted})
    return result


def _report(steps: int, wall: float) -> StepReport:
    belief = _get("belief")
    action = _get("action") or _last_action()
    outcome = _get("outcome")
    return StepReport(steps, action.describe() if action else "?",
                      f"{outcome.status}" if outcome else "?",
                      belief.visibility if belief is not None else 0.0,
                      _get("decision_s", 0.0) or 0.0, wall)


def _last_action():
    motion = _get("motion")
    return getattr(motion, "action", None)


def _step_record(report: StepReport) -> dict:
    return {"step": report.step, "action": report.action, "outcome": report.outcome,
            "visibility": report.visibility, "decision_s": report.decision_s,
            "wall_s": report.wall_s,
            "action_detail": action_json(_last_action())}
