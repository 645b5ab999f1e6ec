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
from staxbt.bt.recorder import Recorder, action_json, outcome_details_json
from staxbt.config import Config
from staxbt.robots.base import Robot, RobotFault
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
    """How a trial ended: the trial's verdict, not the tree's.

    ``success`` holds when the target's estimated visibility reaches V at the end within the
    horizon; ``tree_status`` is what the tree's root said, ``visibility`` and (where a simulator
    knows it) ``true_visibility`` the target's at the end.
    """

    success: bool
    steps: int
    failure: str
    ticks: int
    wall_s: float
    reports: list[StepReport] = field(default_factory=list)
    interrupted: bool = False
    fault: str = ""  # why the robot could not go on (RobotFault), if it could not
    tree_status: str = ""
    visibility: float | None = None
    true_visibility: float | None = None


def _seed_blackboard(values: dict) -> None:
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
    # A fresh blackboard before loading: the loader seeds it with the SubTrees' literals.
    py_trees.blackboard.Blackboard.clear()
    loaded = load_trial_tree(tree, context)
    threshold = config.episode.visibility_threshold
    _seed_blackboard({"steps": 0, "horizon": horizon, "threshold": threshold, "failure": ""})
    recorder = Recorder(Path(record), loaded, robot, config) if record else None
    if recorder:
        context.listeners.append(recorder.on_event)
        recorder.open({"scene": dumps(scene), "seed": seed, "robot": robot.name,
                       "policy": policy, "tree_file": str(tree),
                       "tree_xml": loaded.xml,
                       "horizon": horizon, "threshold": threshold,
                       "config": config.to_dict(), "tree": tree_outline(loaded),
                       **(meta or {})})
    result = TrialResult(False, 0, "", 0, 0.0)
    watcher = _StepWatcher(result, recorder, on_step)
    context.listeners.append(watcher.on_event)
    start = time.perf_counter()
    past_horizon = False
    try:
        while result.ticks < MAX_TICKS:
            loaded.tree.tick()
            result.ticks += 1
            if recorder:
                recorder.after_tick(loaded.tree)
            watcher.check()
            if loaded.root.status != Status.RUNNING:
                break
            if result.steps > horizon:  # the runner keeps the horizon, whatever the tree does
                past_horizon = True
                loaded.root.stop(Status.INVALID)
                break
    except KeyboardInterrupt:
        result.interrupted = True
        raise
    except RobotFault as fault:  # the robot cannot go on: the trial ends, recorded
        result.fault = str(fault)
    finally:
        result.wall_s = time.perf_counter() - start
        _judge(result, loaded.root.status, robot, threshold, horizon, past_horizon)
        if recorder:
            recorder.close({"verdict": "success" if result.success else "failure",
                            "steps": result.steps, "failure": result.failure,
                            "ticks": result.ticks, "wall_s": result.wall_s,
                            "interrupted": result.interrupted, "fault": result.fault})
    return result


def _judge(result: TrialResult, status: Status, robot: Robot, threshold: float, horizon: int,
           past_horizon: bool) -> None:
    """The trial's verdict: the target's visibility against V at the end, within the horizon;
    the tree's own status goes beside it."""
    result.tree_status = status.name
    belief = _get("belief")
    result.visibility = getattr(belief, "visibility", None)
    true_visibility = getattr(robot, "true_visibility", None)
    if true_visibility is not None:
        result.true_visibility = true_visibility()
    revealed = result.visibility is not None and result.visibility >= threshold
    result.success = (revealed and not result.interrupted and not result.fault
                      and not past_horizon and result.steps <= horizon)
    if result.success:
        result.failure = ""
    elif result.interrupted:
        result.failure = "interrupted"
    elif result.fault:
        result.failure = f"robot fault: {result.fault}"
    elif past_horizon or result.steps > horizon:
        result.failure = f"the tree went on past the horizon of {horizon} steps"
    elif status != Status.SUCCESS and _get("failure", ""):
        result.failure = _get("failure")  # the tree said why it failed
    elif result.visibility is None:
        result.failure = f"the tree ended ({status.name}) without ever perceiving the shelf"
    elif status == Status.SUCCESS:
        result.failure = (f"the tree succeeded, but the target is not revealed (visibility "
                          f"{result.visibility:.2f} < V = {threshold:g})")
    else:
        result.failure = "the tree failed"


class _StepWatcher:
    """Reports each executed step when the tree counts it.

    A step is reported at the first look after the step counter grew (the belief then shows
    the step's result), else at the end of the tick. It names the action and outcome that
    ExecuteMotion last reported, not the blackboard's: on a robot whose motions take several
    ticks the tree may go on, in the same tick, to select and plan the next action.
    """

    def __init__(self, result: TrialResult, recorder: Recorder | None,
                 on_step: Callable[[StepReport], None] | None) -> None:
        self.result, self.recorder, self.on_step = result, recorder, on_step
        self.executed: tuple = (None, None)
        self.decision_s = 0.0
        self.last_at = time.perf_counter()

    def on_event(self, event: str, value) -> None:
        if event == "outcome" and value[1].executed:
            self.executed = value
            self.decision_s = _get("decision_s", 0.0) or 0.0
        elif event == "belief":
            self.check(value)

    def check(self, belief=None) -> None:
        steps = _get("steps", 0)
        if steps <= self.result.steps:
            return
        now = time.perf_counter()
        belief = belief if belief is not None else _get("belief")
        action, outcome = self.executed
        report = StepReport(steps, action.describe() if action else "?",
                            outcome.status if outcome else "?",
                            belief.visibility if belief is not None else 0.0,
                            self.decision_s, now - self.last_at)
        self.last_at = now
        self.result.steps = steps
        self.result.reports.append(report)
        if self.recorder:
            self.recorder.step(_step_record(report, action, outcome))
        if self.on_step:
            self.on_step(report)


def _step_record(report: StepReport, action, outcome) -> dict:
    record = {"step": report.step, "action": report.action, "outcome": report.outcome,
              "visibility": report.visibility, "decision_s": report.decision_s,
              "wall_s": report.wall_s, "action_detail": action_json(action)}
    if outcome is not None:
        record["outcome_reason"] = outcome.reason
        record["outcome_details"] = outcome_details_json(outcome)
    return record
