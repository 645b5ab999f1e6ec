"""DARSS on the SAPIEN robot (``sim``) against the first-order robot (``foss``), same scenes.

    python benchmarks/bench_sim.py                       # 50 trials at 10 objects
    python benchmarks/bench_sim.py --trials 10 --workers 1
    python benchmarks/bench_sim.py --policy darss:enabling=1,seen=1   # the default tree's DARSS

Three robots run every scene: ``foss`` (no arm: every action the first-order model accepts is
executed), ``foss+reach`` (the same, but actions that the Fetch arm cannot reach fail as
kinematic failures: ``MotionConfig.foss_reach``) and ``sim``. It prints one
Markdown table: success rate and median steps (over successful episodes) side by side; the
share of executed actions with each physical outcome; kinematic failures per attempted action
and how many of them the arm-reset retry saved; and on ``sim`` the wall time per executed
action (planning, physics and settling; one process per core, single-threaded libraries; goal
<= 2 s). Scenes are the benchmark's (:func:`staxbt.world.generate.generate_scenes`, seed 0).
The shelf floor stands ``--elevation`` m above the ground (``SimConfig.shelf_elevation`` by
default); ``--torsos 0.386,0.2`` lets the arm act at those torso heights, chosen per action with
the base's station (``SimConfig.base_torsos``: the default, one height).
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import statistics
import time
from collections import Counter
from dataclasses import dataclass, field

from _common import single_threaded

single_threaded()  # before numpy loads; the forked workers inherit it

import numpy as np  # noqa: E402

from staxbt.config import DEFAULT, Config  # noqa: E402
from staxbt.episode import EpisodeResult, run_episode  # noqa: E402
from staxbt.policies.base import make_policy  # noqa: E402
from staxbt.render.camera import Camera  # noqa: E402
from staxbt.render.renderer import visibility_for  # noqa: E402
from staxbt.robots.foss import FossRobot  # noqa: E402
from staxbt.robots.sim import SimRobot  # noqa: E402
from staxbt.world.generate import generate_scenes  # noqa: E402
from staxbt.world.scene import Scene  # noqa: E402

ROBOTS = ("foss", "foss+reach", "sim")
PHYSICAL = ("stopped", "knocked", "toppled", "suction_lost", "off_support")


@dataclass
class Trial:
    """One episode's figures."""

    robot: str
    success: bool
    steps: int
    outcomes: Counter = field(default_factory=Counter)  # executed actions by status
    kinematic: int = 0  # kinematic failures (first tries and retries)
    first_failures: int = 0  # actions that failed kinematically at their first try
    attempts: int = 0  # actions handed to the robot (plans)
    saved: int = 0  # actions executed on the retry after an arm reset
    action_s: list[float] = field(default_factory=list)  # sim: wall s per executed action
    action_cpu_s: list[float] = field(default_factory=list)  # sim: CPU s per executed action
    sim_s: float = 0.0  # sim: simulated seconds
    episode_s: float = 0.0  # wall s of the whole episode (perception, decisions, every plan)


def _make_robot(name: str, config: Config, scene: Scene) -> FossRobot | SimRobot:
    if name == "sim":
        return SimRobot(config, scene)
    if name == "foss+reach":
        return FossRobot(config.with_overrides(motion={"foss_reach": True}), scene)
    return FossRobot(config, scene)


def run_trial(args: tuple[str, Config, Scene, str]) -> Trial:
    name, config, scene, spec = args
    camera = Camera.from_config(config.camera)
    policy = make_policy(spec, config, camera)
    robot = _make_robot(name, config, scene)
    start = time.perf_counter()
    result: EpisodeResult = run_episode(robot, policy, config, config.horizon(scene.n_objects),
                                        seed=scene.seed or 0)
    trial = Trial(name, result.success, result.steps,
                  episode_s=time.perf_counter() - start)
    trial.outcomes.update(r.outcome.status for r in result.records)
    trial.saved = sum(1 for r in result.records
                      if r.outcome.details and r.outcome.details[0][0] == "retried after")
    history = robot.history
    trial.kinematic = sum(1 for _, o in history if o.kinematic)
    trial.first_failures = sum(1 for i, (action, o) in enumerate(history)
                               if o.kinematic and not (i and history[i - 1][1].kinematic
                                                       and history[i - 1][0] == action))
    trial.attempts = len(history)
    if isinstance(robot, SimRobot):
        trial.action_s = list(robot.action_wall_s)
        trial.action_cpu_s = list(robot.action_cpu_s)
        trial.sim_s = robot.sim_time
    return trial


def _init_worker(cores: list[int]) -> None:
    if hasattr(os, "sched_setaffinity") and cores:
        identity = multiprocessing.current_process()._identity
        index = (identity[0] - 1) if identity else 0
        os.sched_setaffinity(0, {cores[index % len(cores)]})


def _median(values: list[float]) -> str:
    return f"{statistics.median(values):.1f}" if values else "-"


def table(trials: list[Trial], n_objects: int, config: Config, policy: str = "darss") -> str:
    """The Markdown table of the figures, one column per robot."""
    by = {name: [t for t in trials if t.robot == name] for name in ROBOTS}
    count = len(by["sim"])
    torsos = ", ".join(f"{h:g}" for h in config.sim.base_torsos)
    rows = [f"{policy}, {count} shelves of {n_objects} objects, shelf floor "
            f"{config.sim.shelf_elevation:.2f} m above the ground, torso at {torsos} m", "",
            "| | " + " | ".join(ROBOTS) + " |",
            "|---|" + "---|" * len(ROBOTS)]

    def row(label: str, cell) -> None:
        rows.append(f"| {label} | " + " | ".join(cell(by[name]) for name in ROBOTS) + " |")

    row("success rate (%)", lambda ts: f"{100 * sum(t.success for t in ts) / len(ts):.0f}")
    row("median steps (successes)", lambda ts: _median([t.steps for t in ts if t.success]))
    row("executed actions", lambda ts: str(sum(t.steps for t in ts)))
    for status in ("done", *PHYSICAL):
        row(f"{status} (% of executed)", lambda ts, s=status: _share(ts, s))
    row("kinematic failures (% of attempts)",
        lambda ts: _percent(sum(t.kinematic for t in ts), sum(t.attempts for t in ts)))
    row("saved by arm reset + retry", lambda ts: f"{sum(t.saved for t in ts)} of "
        f"{sum(t.first_failures for t in ts)}")
    wall = [s for t in by["sim"] for s in t.action_s]
    if wall:
        cpu = [s for t in by["sim"] for s in t.action_cpu_s]
        rows.append("")
        rows.append(f"sim time per executed action (plan, physics, settle; one core; goal <= "
                    f"2 s): wall median {statistics.median(wall):.2f} s, 95th percentile "
                    f"{float(np.percentile(wall, 95)):.2f} s, max {max(wall):.2f} s; CPU median "
                    f"{statistics.median(cpu):.2f} s, max {max(cpu):.2f} s; simulated "
                    f"{sum(t.sim_s for t in by['sim']) / len(wall):.1f} s per action")
        rows.append(f"wall time per step, everything included (perception, decision, failed "
                    f"plans, arm resets, physics): sim {_per_step(by['sim']):.2f} s, foss "
                    f"{_per_step(by['foss']):.2f} s")
    return "\n".join(rows)


def _per_step(trials: list[Trial]) -> float:
    return sum(t.episode_s for t in trials) / max(1, sum(t.steps for t in trials))


def _share(trials: list[Trial], status: str) -> str:
    executed = sum(sum(t.outcomes.values()) for t in trials)
    return _percent(sum(t.outcomes[status] for t in trials), executed)


def _percent(part: int, whole: int) -> str:
    return f"{100 * part / whole:.1f}" if whole else "-"


def _heights(text: str) -> tuple[float, ...]:
    try:
        return tuple(float(h) for h in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"not comma-separated heights in m: {text!r}") from None


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--trials", type=int, default=50)
    parser.add_argument("--objects", type=int, default=10)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1))
    parser.add_argument("--elevation", type=float, default=DEFAULT.sim.shelf_elevation,
                        help="shelf floor height above the ground (m)")
    parser.add_argument("--torsos", type=_heights, default=DEFAULT.sim.base_torsos,
                        help="comma-separated torso heights the arm may act at (m)")
    parser.add_argument("--policy", default="darss",
                        help="the policy every robot runs (default darss; the default tree's "
                        "is darss:enabling=1,seen=1)")
    args = parser.parse_args(argv)
    config = DEFAULT.with_overrides(sim={"shelf_elevation": args.elevation,
                                         "base_torsos": args.torsos})
    scenes = generate_scenes(args.objects, args.trials, args.seed, config,
                             visibility_for(config))
    make_policy(args.policy, config, Camera.from_config(config.camera))  # a bad spec fails here
    jobs = [(name, config, scene, args.policy) for scene in scenes for name in ROBOTS]
    start = time.perf_counter()
    cores = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []
    if args.workers > 1:
        with multiprocessing.Pool(args.workers, _init_worker, (cores,)) as pool:
            trials = pool.map(run_trial, jobs, chunksize=1)
    else:
        _init_worker(cores[:1])
        trials = [run_trial(job) for job in jobs]
    print(table(trials, args.objects, config, args.policy))
    print(f"\n({time.perf_counter() - start:.0f} s with {args.workers} worker(s))")


if __name__ == "__main__":
    main()
