"""``python -m staxbt.bench``: reproduce the paper's tables on the first-order simulator.

    python -m staxbt.bench --preset table1 --workers 2 --out runs/table1
    python -m staxbt.bench --policies darss,baseline --objects 6,10 --trials 20 --out runs/x
    python -m staxbt.bench --policies darss --scenes scenes.jsonl --out runs/y
    python -m staxbt.bench --preset noise --workers 2 --out runs/noise

    python -m staxbt.bench --preset perception --workers 2 --out runs/perception

    python -m staxbt.bench --preset sensitivity --workers 2 --out runs/sensitivity
    python -m staxbt.bench --preset density --workers 2 --out runs/density
    python -m staxbt.bench --preset learned --workers 2 --out runs/learned
    python -m staxbt.bench --preset table1 --executor ray --address HEAD:6379 --out runs/t1

A policy may name the frames it gets, ``POLICY@SENSOR[+rgbd][+head][+learned]``: the depth
camera's model (``darss@carmine``: the ``[sensor] model`` of staxbt.render.sensor), RGB-D
segmentation instead of the simulator's (``+rgbd``), the camera pose (``+head``: the Fetch's
head camera, ``config.CAMERA_POSES``) and the learned occupancy (``+learned``: LAX-RAY,
staxbt.perception.laxray); without one the config's frames are used. Under a sensor model
success is the robot's own verdict, from its estimated visibility; the table adds the success
rate against the simulator's exact visibility and how often the two disagree, and with RGB-D
segmentation the identity switches per episode.

A label may end in the episode's conditions, ``POLICY#KEY=VALUE[;KEY=VALUE]``: ``V`` (the
visibility threshold, e.g. ``darss#V=0.7``), ``target`` (the target's height : width, e.g.
``darss#target=2``; the shelves are generated anew around the taller target, as the paper
does) and ``size`` (every occluder's footprint scaled, e.g. ``darss#size=1.3``; shelves
generated anew: a denser shelf). Every row records its shelf's floor cover; the table adds
its mean.

Every (policy, object count, scene index) episode is one row of ``DIR/trials.csv``, appended
as soon as it finishes; restarted with the same arguments the benchmark skips the rows already
there, so an interrupted run resumes without recomputing anything. When all episodes are done
it writes ``DIR/table.md`` (the paper's Table 1 form: success rate and median steps with the
first and third quartiles, over the successful episodes) and ``DIR/results.png``.
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import json
import os
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from staxbt.cli import (
    CliError,
    add_config_argument,
    check_objects,
    load_config,
    register_bad_input,
    run_cli,
)
from staxbt.config import (
    CAMERA_POSES,
    LIMITS,
    OCCUPANCIES,
    SEGMENTATIONS,
    SENSOR_MODELS,
    Config,
)
from staxbt.episode import BENCH_ROBOTS, EpisodeResult, run_trial
from staxbt.executors import EXECUTORS, RETRIES, ExecutorError, Failed, run_tasks
from staxbt.perception.laxray import LearnedModelError
from staxbt.perception.laxray import load as load_learned
from staxbt.policies.base import PolicyError, parse_spec
from staxbt.render.renderer import visibility_for
from staxbt.robots.base import PHYSICAL_OUTCOMES
from staxbt.world.generate import floor_cover, generate_scene, scene_seed
from staxbt.world.scene import Scene, load_scenes

register_bad_input(PolicyError, LearnedModelError, ExecutorError)

# The physical outcomes of a step a robot made, one column each.
PHYSICAL = list(PHYSICAL_OUTCOMES)
COLUMNS = ["policy", "n_objects", "scene_index", "scene_seed", "success", "steps",
           "mean_decision_s", "failure_reason", "final_visibility", "refused_attempts",
           "max_decision_s", "true_success", "true_final_visibility", "wall_s",
           "identity_switches", "floor_cover", "attempted_actions", "kinematic_failures", "blocked",
           *PHYSICAL, "robot"]

PRESETS = {
    "table1": {"policies": "darss,baseline,oracle,mctsss:k=2,m=500,reveal",
               "objects": "6,8,10,12,14,16", "trials": 100},
    "table2": {"policies": "dar,dar-destacked,darss-no-destack,darss-no-stack,darss",
               "objects": "6,8,10,12,14,16,20", "trials": 100},
    "noise": {"policies": ",".join(f"{p}@{s}" for p in ("darss", "mctsss:k=2,m=500")
                                   for s in SENSOR_MODELS),
              "objects": "6,10,16", "trials": 100},
    # DARSS on what perception is given: the simulator's segmentation or RGB-D's, the level
    # camera or the Fetch's head camera, exact frames or carmine's.
    # The paper's sec. 5.5: the visibility threshold and the target's aspect ratio.
    "sensitivity": {"policies": "darss#V=0.7,darss,darss#V=0.9,darss#target=2,darss#target=4",
                    "objects": "6,8,10,12,14,16", "trials": 100},
    # Table 2 at three densities: today's shelves, and denser ones of larger occluders.
    "density": {"policies": ",".join(f"{p}{d}" for d in ("", "#size=1.25", "#size=1.5")
                                     for p in ("dar", "dar-destacked", "darss-no-destack",
                                               "darss-no-stack", "darss")),
                "objects": "6,10,16,20", "trials": 100},
    # LAX-RAY (staxbt.perception.laxray) against the exact occupancy, on exact and noisy frames.
    "learned": {"policies": ",".join(f"darss@{s}{o}" for s in SENSOR_MODELS
                                     for o in ("", "+learned")),
                "objects": "10,16", "trials": 100},
    "perception": {"policies": ",".join(f"darss@{s}{seg}{pose}" for s in ("ideal", "carmine")
                                        for pose in ("", "+head") for seg in ("", "+rgbd")),
                   "objects": "6,10,16", "trials": 100},
}


@dataclass(frozen=True)
class Job:
    policy: str
    n_objects: int
    index: int

    @property
    def key(self) -> tuple[str, int, int]:
        return (self.policy, self.n_objects, self.index)


# --- the work each process does -------------------------------------------------------------

_WORKER: dict = {}


def _init_worker(config: Config, seed: int, scenes: dict[int, list[Scene]] | None,
                 robot: str = "foss") -> None:
    _WORKER.update(config=config, seed=seed, scenes=scenes, visibility=visibility_for(config),
                   robot=robot)


def _scene(n: int, index: int, config: Config) -> Scene:
    scenes = _WORKER["scenes"]
    if scenes is not None:
        return scenes[n][index]
    seed = scene_seed(n, _WORKER["seed"], index)
    return generate_scene(n, seed, config, _WORKER["visibility"])


VARIANTS = {"V": "the visibility threshold V, in (0, 1]",
            "target": "the target's aspect ratio (height : width), one of the occupancy's",
            "size": "the occluders' footprint scale, in [0.5, 2]"}


def with_variant(label: str, config: Config) -> tuple[str, Config]:
    """``darss#V=0.7;target=2`` -> ("darss", the config of those conditions), or CliError."""
    head, _, tail = label.partition("#")
    for item in filter(None, tail.split(";")):
        key, eq, text = item.partition("=")
        if not eq or key not in VARIANTS:
            raise CliError(f"--policies: {label!r}: bad condition {item!r}; conditions: "
                           + ", ".join(f"{k}=VALUE ({v})" for k, v in VARIANTS.items()))
        try:
            value = float(text)
        except ValueError:
            raise CliError(f"--policies: {label!r}: {key} must be a number, got {text!r}"
                           ) from None
        config = _condition(config, key, value, label)
    return head, config


def _condition(config: Config, key: str, value: float, label: str) -> Config:
    if key == "V":
        if not 0.0 < value <= 1.0:
            raise CliError(f"--policies: {label!r}: V must lie in (0, 1], got {value:g}")
        return config.with_overrides(episode={"visibility_threshold": value})
    if key == "target":
        if value not in config.occupancy.aspect_ratios:
            raise CliError(f"--policies: {label!r}: target must be one of the occupancy's "
                           f"aspect ratios {list(config.occupancy.aspect_ratios)}, got {value:g}")
        return config.with_overrides(target={"aspect_ratio": value})
    if not 0.5 <= value <= 2.0:
        raise CliError(f"--policies: {label!r}: size must lie in [0.5, 2], got {value:g}")
    o = config.objects
    scaled = {name: [value * v for v in getattr(o, name)]
              for name in ("cuboid_width", "cuboid_depth", "cylinder_radius")}
    return config.with_overrides(objects=scaled)


def with_sensor(policy: str, config: Config) -> tuple[str, Config]:
    """``darss@carmine+rgbd+head+learned`` -> ("darss", the config with that sensor model,
    RGB-D segmentation, the head camera's pose and the learned occupancy); see
    :func:`frame_options`."""
    spec, _, frame = policy.partition("@")
    if not frame:
        return spec, config
    sensor, segmentation, pose, occupancy = frame_options(frame)
    return spec, replace(config, sensor=replace(config.sensor, model=sensor, **CAMERA_POSES[pose]),
                         perception=replace(config.perception, segmentation=segmentation,
                                            occupancy=occupancy))


def frame_options(text: str) -> tuple[str, str, str, str]:
    """``SENSOR[+rgbd][+POSE][+learned]`` -> (sensor model, segmentation, camera pose,
    occupancy), or CliError."""
    sensor, *extras = text.split("+")
    if sensor not in SENSOR_MODELS:
        raise CliError(f"unknown sensor model {sensor!r} (known: {', '.join(SENSOR_MODELS)})")
    segmentation, pose, occupancy = "simulator", "level", "exact"
    for extra in extras:
        if extra in SEGMENTATIONS:
            segmentation = extra
        elif extra in CAMERA_POSES:
            pose = extra
        elif extra in OCCUPANCIES:
            occupancy = extra
        else:
            raise CliError(f"unknown frame option {extra!r} after {sensor!r} (known: "
                           f"{', '.join((*SEGMENTATIONS, *CAMERA_POSES, *OCCUPANCIES))})")
    return sensor, segmentation, pose, occupancy


def _run(job: Job) -> dict:
    start = time.perf_counter()
    framed, conditions = with_variant(job.policy, _WORKER["config"])
    # The scene is the same for every sensor: generated from the config without it.
    scene = _scene(job.n_objects, job.index, conditions)
    policy, config = with_sensor(framed, conditions)
    result = run_trial(scene, policy, config, robot_name=_WORKER.get("robot", "foss"))
    times = result.decision_times
    return {"policy": job.policy, "n_objects": job.n_objects, "scene_index": job.index,
            "scene_seed": "" if scene.seed is None else scene.seed,
            "success": int(result.success), "steps": result.steps,
            "mean_decision_s": f"{result.mean_decision_s:.5f}",
            "failure_reason": result.failure_reason,
            "final_visibility": f"{result.final_visibility:.4f}",
            "refused_attempts": sum(r.infeasible for r in result.records),
            "max_decision_s": f"{max(times, default=0.0):.5f}",
            "true_success": "" if result.true_success is None else int(result.true_success),
            "true_final_visibility": "" if result.true_final_visibility is None
            else f"{result.true_final_visibility:.4f}",
            "wall_s": f"{time.perf_counter() - start:.3f}",
            "identity_switches": "" if result.identity_switches is None
            else result.identity_switches, "floor_cover": f"{floor_cover(scene.state):.4f}",
            **accounting(result), "robot": _WORKER.get("robot", "foss")}


def accounting(result: EpisodeResult) -> dict[str, int]:
    """How the episode's attempts ended: every ranked action tried (refused, unreachable or
    made; a retry after a kinematic failure is a second attempt), the kinematic failures, the
    steps blocked by something the plan did not contain (a push stopped short included), and
    the steps of each physical outcome."""
    statuses = [r.outcome.status for r in result.records]
    return {"attempted_actions": sum(r.attempts for r in result.records),
            "kinematic_failures": sum(r.kinematic_failures for r in result.records),
            "blocked": sum(st in ("blocked", "stopped") for st in statuses),
            **{k: statuses.count(k) for k in PHYSICAL}}


# --- bookkeeping ------------------------------------------------------------------------------


def read_rows(path: Path) -> list[dict]:
    """Rows of a trials.csv; a torn last line (an interrupted write) is dropped."""
    if not path.exists():
        return []
    with path.open(newline="") as handle:
        rows = list(csv.DictReader(handle))
    return [r for r in rows if r.get("wall_s") not in (None, "") and None not in r]


def _drop_torn_line(path: Path) -> None:
    """Cut a last line that an interruption left without its end, so appends stay rows."""
    if not path.exists():
        return
    data = path.read_bytes()
    if data and not data.endswith(b"\n"):
        path.write_bytes(data[: data.rfind(b"\n") + 1])


def _manifest(args: argparse.Namespace, config: Config) -> dict:
    digest = hashlib.sha256(json.dumps(config.to_dict(), sort_keys=True).encode()).hexdigest()
    return {"seed": args.seed, "scenes": str(args.scenes) if args.scenes else None,
            "config_sha256": digest[:16], "columns": len(COLUMNS), "robot": args.robot}


def _check_manifest(out: Path, manifest: dict) -> None:
    path = out / "run.json"
    if path.exists():
        old = json.loads(path.read_text())
        diff = [k for k in manifest if old.get(k) != manifest[k]]
        if diff:
            raise CliError(f"{out} holds a run with other {', '.join(diff)} "
                           f"({', '.join(f'{k}={old.get(k)}' for k in diff)}); resume it with "
                           "the same arguments or choose another --out")
    out.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(manifest, indent=1) + "\n")


def _jobs(policies: list[str], objects: list[int], trials: int,
          scenes: dict[int, list[Scene]] | None) -> list[Job]:
    jobs = []
    for n in objects:
        count = trials if scenes is None else min(trials, len(scenes.get(n, [])))
        for index in range(count):
            jobs.extend(Job(p, n, index) for p in policies)
    return jobs


def _progress(total: int, done: int):
    try:
        from tqdm import tqdm
    except ImportError:  # a plain counter if tqdm is missing
        return None
    return tqdm(total=total, initial=done, unit="episode", file=sys.stderr, smoothing=0.05)


def run_jobs(jobs: list[Job], out: Path, config: Config, seed: int,
             scenes: dict[int, list[Scene]] | None, workers: int, robot: str = "foss",
             executor: str = "local", address: str | None = None,
             retries: int = RETRIES) -> None:
    """Run the jobs not yet in trials.csv, appending each row as it finishes (on
    :mod:`staxbt.executors`' ``executor``; a trial lost for good is a failed row)."""
    path = out / "trials.csv"
    _drop_torn_line(path)
    done = {(r["policy"], int(r["n_objects"]), int(r["scene_index"])) for r in read_rows(path)}
    todo = [j for j in jobs if j.key not in done]
    bar = _progress(len(jobs), len(jobs) - len(todo))
    new_file = not path.exists() or path.stat().st_size == 0
    with path.open("a", newline="") as handle:
        writer = csv.DictWriter(handle, COLUMNS)
        if new_file:
            writer.writeheader()
        for row in run_tasks(_run, todo, workers, _init_worker, (config, seed, scenes, robot),
                             executor, address, retries):
            if isinstance(row, Failed):
                row = _lost_row(row.item, row.reason, robot)
            writer.writerow(row)
            handle.flush()
            os.fsync(handle.fileno())
            if bar is not None:
                bar.update(1)
    if bar is not None:
        bar.close()


def _lost_row(job: Job, reason: str, robot: str) -> dict:
    """The row of a trial whose task was lost for good: a failure that says why."""
    return {**dict.fromkeys(COLUMNS, ""), "policy": job.policy, "n_objects": job.n_objects,
            "scene_index": job.index, "success": 0, "steps": 0, "mean_decision_s": "0",
            "failure_reason": f"lost: {reason}", "final_visibility": "0", "refused_attempts": 0,
            "max_decision_s": "0", "wall_s": "0", "floor_cover": "0",
            **dict.fromkeys(("attempted_actions", "kinematic_failures", "blocked", *PHYSICAL),
                            0), "robot": robot}


# --- the table and the plot -------------------------------------------------------------------


def summarise(rows: list[dict], policies: list[str], objects: list[int]) -> dict:
    """Per (policy, n): success rate (%), and steps' median and quartiles over successes."""
    out = {}
    for p in policies:
        for n in objects:
            cell = [r for r in rows if r["policy"] == p and int(r["n_objects"]) == n]
            if not cell:
                continue
            wins = [int(r["steps"]) for r in cell if int(r["success"])]
            times = [float(r["mean_decision_s"]) for r in cell]
            q1, med, q3 = (np.percentile(wins, [25, 50, 75]) if wins else (np.nan,) * 3)
            out[(p, n)] = {"trials": len(cell), "sr": 100.0 * len(wins) / len(cell),
                           "median": med, "q1": q1, "q3": q3,
                           "decision_s": float(np.mean(times)), **_verdicts(cell),
                           **_switches(cell), **_accounting(cell)}
    return out


def _verdicts(cell: list[dict]) -> dict:
    """True success rate, false successes and missed successes (%), where the truth is known."""
    scored = [r for r in cell if r.get("true_success") not in (None, "")]
    if not scored:
        return {}
    said = [int(r["success"]) for r in scored]
    truth = [int(r["true_success"]) for r in scored]
    n = len(scored)
    pairs = list(zip(said, truth, strict=True))
    return {"true_sr": 100.0 * sum(truth) / n,
            "false_success": 100.0 * sum(s and not t for s, t in pairs) / n,
            "missed_success": 100.0 * sum(t and not s for s, t in pairs) / n}


def _accounting(cell: list[dict]) -> dict:
    """The cell's steps, refusals and blocked steps (totals), and its mean floor cover (%)."""
    if any(r.get("blocked") in (None, "") for r in cell):
        return {}  # rows of a run before this accounting
    total = {k: sum(int(r[k]) for r in cell) for k in ("steps", "refused_attempts", "blocked")}
    out = {"all_steps": total["steps"], "refused": total["refused_attempts"],
           "blocked": total["blocked"]}
    if all(r.get("robot") == "sim" for r in cell):  # what only an arm in physics has
        out["attempted"] = sum(int(r["attempted_actions"]) for r in cell)
        out["kinematic"] = sum(int(r["kinematic_failures"]) for r in cell)
        out["physical"] = {k: sum(int(r[k]) for r in cell) for k in PHYSICAL}
        out["step_s"] = sum(float(r["wall_s"]) for r in cell) / max(1, total["steps"])
    if all(r.get("floor_cover") not in (None, "") for r in cell):
        out["floor"] = 100.0 * float(np.mean([float(r["floor_cover"]) for r in cell]))
    return out


def _switches(cell: list[dict]) -> dict:
    """Mean identity switches per episode, where perception named the objects itself."""
    counts = [int(r["identity_switches"]) for r in cell
              if r.get("identity_switches") not in (None, "")]
    return {"switches": float(np.mean(counts))} if counts else {}


def _num(x: float) -> str:
    return "–" if np.isnan(x) else f"{x:g}"


def table_markdown(summary: dict, policies: list[str], objects: list[int]) -> str:
    head = "| Policy | Metric | " + " | ".join(f"{n} objs" for n in objects) + " |"
    lines = [head, "|" + "---|" * (len(objects) + 2)]
    for p in policies:
        cells = [summary.get((p, n)) for n in objects]
        sr = [f"{c['sr']:.0f}%" if c else "" for c in cells]
        steps = [f"{_num(c['median'])} ({_num(c['q1'])} – {_num(c['q3'])})" if c else ""
                 for c in cells]
        secs = [f"{1000 * c['decision_s']:.0f} ms" if c else "" for c in cells]
        lines.append(f"| {p} | SR | " + " | ".join(sr) + " |")
        if any(c and "true_sr" in c for c in cells):
            true = [f"{c['true_sr']:.0f}%" if c and "true_sr" in c else "" for c in cells]
            wrong = [f"{c['false_success']:.0f}% / {c['missed_success']:.0f}%"
                     if c and "true_sr" in c else "" for c in cells]
            lines.append("|  | True SR | " + " | ".join(true) + " |")
            lines.append("|  | False / missed | " + " | ".join(wrong) + " |")
        if any(c and "switches" in c for c in cells):
            lines.append("|  | ID switches | " + " | ".join(
                f"{c['switches']:.2f}" if c and "switches" in c else "" for c in cells) + " |")
        lines.append("|  | Steps | " + " | ".join(steps) + " |")
        if any(c and "blocked" in c for c in cells):
            lines.append("|  | Refused / blocked | " + " | ".join(
                f"{c['refused']} / {c['blocked']} of {c['all_steps']}" if c and "blocked" in c
                else "" for c in cells) + " |")
        if any(c and "kinematic" in c for c in cells):
            lines += _physics_lines(cells)
        lines.append("|  | Decision | " + " | ".join(secs) + " |")
        if any(c and "floor" in c for c in cells):
            lines.append("|  | Floor | " + " | ".join(
                f"{c['floor']:.1f}%" if c and "floor" in c else "" for c in cells) + " |")
    trials = sorted({c["trials"] for c in summary.values()})
    note = (f"\nSR: success rate (the robot's verdict); True SR: against the simulator's exact "
            f"visibility; False / missed: episodes it called a success that were not, and "
            f"the reverse; Steps: median (first – third quartile) over successful "
            f"episodes; Refused / blocked: attempts refused before anything moved, and steps "
            f"that met something the plan did not contain (a push stopped short included), "
            f"of all steps of the cell's episodes; Decision: mean perception + ranking time "
            f"per step; Floor: the occluders' mean floor cover; in physics (``--robot sim``), "
            f"Kinematic failures: attempts the arm could not plan (retries included), of all "
            f"attempts; Knocked ... off support: steps with that physical outcome, of all "
            f"steps; Wall / step: the episodes' wall-clock time per step; ID switches: mean "
            f"identity switches per episode (RGB-D segmentation). Trials per cell: "
            f"{', '.join(map(str, trials))}.\n")
    return "\n".join(lines) + "\n" + note


def _physics_lines(cells: list[dict | None]) -> list[str]:
    """The rows of a run in physics: kinematic failures of the attempts, each physical
    outcome's share of the steps, and the wall time per step."""
    def row(label: str, text) -> str:
        return f"|  | {label} | " + " | ".join(text(c) if c and "kinematic" in c else ""
                                               for c in cells) + " |"

    def share(c: dict, k: str) -> str:
        return f"{100 * c['physical'][k] / max(1, c['all_steps']):.1f}%"

    return [row("Kinematic failures", lambda c: f"{c['kinematic']} of {c['attempted']} "
                f"({100 * c['kinematic'] / max(1, c['attempted']):.1f}%)"),
            row("Knocked / toppled", lambda c: f"{share(c, 'knocked')} / {share(c, 'toppled')}"),
            row("Lost / off support", lambda c: f"{share(c, 'suction_lost')} / "
                f"{share(c, 'off_support')}"),
            row("Wall / step", lambda c: f"{c['step_s']:.2f} s")]


def plot(summary: dict, policies: list[str], objects: list[int], path: Path) -> None:
    """``results.png``: success rate, steps and decision time against the object count."""
    results_figure(summary, policies, objects).savefig(path, dpi=110)


def results_figure(summary: dict, policies: list[str], objects: list[int]):
    """The figure of :func:`plot` (a matplotlib ``Figure``, no pyplot: no global state)."""
    from matplotlib.figure import Figure
    from matplotlib.ticker import MaxNLocator

    fig = Figure(figsize=(14, 4), layout="constrained")
    ax_sr, ax_steps, ax_time = fig.subplots(1, 3)
    for p in policies:
        ns = [n for n in objects if (p, n) in summary]
        cells = [summary[(p, n)] for n in ns]
        ax_sr.plot(ns, [c["sr"] for c in cells], marker="o", label=p)
        med = np.array([c["median"] for c in cells])
        err = np.array([[c["median"] - c["q1"] for c in cells],
                        [c["q3"] - c["median"] for c in cells]])
        ax_steps.errorbar(ns, med, yerr=err, marker="o", capsize=3, label=p)
        ax_time.plot(ns, [1000 * c["decision_s"] for c in cells], marker="o", label=p)
    ax_sr.set(ylabel="success rate (%)", ylim=(0, 105))
    ax_steps.set(ylabel="steps (median, quartiles)")
    ax_steps.yaxis.set_major_locator(MaxNLocator(integer=True))  # steps are counted
    ax_time.set(ylabel="decision time per step (ms)")
    plain_log_axis(ax_time)
    for ax in (ax_sr, ax_steps, ax_time):
        count_axis(ax, objects)
        ax.grid(alpha=0.3)
    if len(policies) <= 5:
        ax_sr.legend()
    else:  # a long legend would hide the curves: beside the plots instead
        fig.legend(*ax_sr.get_legend_handles_labels(), loc="outside right upper",
                   fontsize=8)
    return fig


def count_axis(ax, counts: Sequence[int], label: str = "occluding objects") -> None:
    """An x-axis of object counts: a tick at each count and only there (one count alone
    would get ticks at 5.8, 6.0, 6.2)."""
    from matplotlib.ticker import FixedLocator, NullLocator

    ticks = sorted(set(counts))
    ax.xaxis.set_major_locator(FixedLocator(ticks))
    ax.xaxis.set_minor_locator(NullLocator())
    pad = max(1.0, (ticks[-1] - ticks[0]) * 0.05)
    ax.set_xlim(ticks[0] - pad, ticks[-1] + pad)
    ax.set_xlabel(label)


def plain_log_axis(ax) -> None:
    """A logarithmic y-axis labelled in plain numbers (25, 30, 100), not 2.5 x 10^1."""
    from matplotlib.ticker import LogFormatter

    ax.set_yscale("log")
    ax.yaxis.set_major_formatter(LogFormatter(labelOnlyBase=False))
    # Between the decades too, as long as the axis spans few enough of them to stay legible.
    ax.yaxis.set_minor_formatter(LogFormatter(labelOnlyBase=False, minor_thresholds=(2, 0.5)))


# --- the command ------------------------------------------------------------------------------


def split_policies(text: str) -> list[str]:
    """``darss,mctsss:k=2,m=500`` -> ["darss", "mctsss:k=2,m=500"]: a ``key=value`` item
    (before any ``#`` of conditions) continues the policy before it."""
    out: list[str] = []
    for item in (t.strip() for t in text.split(",")):
        if not item:
            continue
        head = item.partition("#")[0]
        if "=" in head and ":" not in head and out:
            out[-1] += "," + item
        else:
            out.append(item)
    return out


def _policy_name(text: str, config: Config) -> str:
    """The canonical ``POLICY[@SENSOR][#CONDITIONS]`` name, or one clear error."""
    head, hashed, conditions = text.partition("#")
    if hashed:
        with_variant(text, config)  # one clear error for a bad condition
    spec, at, frame = head.partition("@")
    if at:
        try:
            sensor, segmentation, pose, occupancy = frame_options(frame)
        except CliError as exc:
            raise CliError(f"--policies: {text!r}: {exc}") from None
        frame = sensor + "".join(f"+{x}" for x in (segmentation, pose, occupancy)
                                 if x not in ("simulator", "level", "exact"))
    return str(parse_spec(spec)) + (f"@{frame}" if at else "") + \
        (f"#{conditions}" if hashed else "")


def _int_list(text: str, name: str) -> list[int]:
    try:
        values = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise CliError(f"--{name} must be a comma-separated list of integers, got {text!r}"
                       ) from None
    if not values or min(values) < 1:
        raise CliError(f"--{name} needs positive integers, got {text!r}")
    return values


def _load_scene_file(path: Path, config: Config) -> dict[int, list[Scene]]:
    by_n: dict[int, list[Scene]] = {}
    for scene in load_scenes(path, config.shelf):
        by_n.setdefault(scene.n_objects, []).append(scene)
    return by_n


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m staxbt.bench", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    add_config_argument(parser)
    parser.add_argument("--preset", choices=sorted(PRESETS),
                        help="the paper's experiment: table1 (DARSS, baseline, oracle, "
                             "MCTSSS), table2 (the ablations), sensitivity (V and the target's "
                             "aspect ratio), density (table2 at three floor covers), noise, "
                             "perception, learned (LAX-RAY against the exact occupancy)")
    parser.add_argument("--policies", help="comma-separated policy names, e.g. darss,baseline")
    parser.add_argument("--objects", help="comma-separated object counts, e.g. 6,8,10")
    parser.add_argument("--trials", type=int, help="episodes per policy and object count")
    parser.add_argument("--seed", type=int, default=0, help="seed of the generated scene sets")
    parser.add_argument("--scenes", type=Path, help="read scenes from a .jsonl instead")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1,
                        help="parallel processes (default: all cores)")
    parser.add_argument("--robot", choices=BENCH_ROBOTS, default="foss",
                        help="foss: the first-order simulator (the paper's tables); sim: the "
                             "SAPIEN physics with the Fetch arm (slower: seconds per step)")
    parser.add_argument("--executor", choices=EXECUTORS, default="local",
                        help="local: a process pool of --workers; ray: one Ray task per trial "
                             "(pip install -e '.[cluster]')")
    parser.add_argument("--address", help="ray: an existing cluster's address (default: a "
                        "local Ray instance of --workers CPUs)")
    parser.add_argument("--retries", type=int, default=RETRIES,
                        help=f"ray: runs again of a trial that failed or whose worker died "
                             f"(default {RETRIES})")
    parser.add_argument("--out", type=Path, required=True, help="output directory")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return run_cli(lambda: _main(args))


def _main(args: argparse.Namespace) -> int:
    config = load_config(args.config)
    preset = PRESETS.get(args.preset, {})
    policies_text = args.policies or preset.get("policies")
    if not policies_text:
        raise CliError("give --preset, or --policies (and --objects or --scenes)")
    policies = [_policy_name(p, config) for p in split_policies(policies_text)]
    if any(with_sensor(p.partition("#")[0], config)[1].perception.occupancy == "learned"
           for p in policies) or config.perception.occupancy == "learned":
        load_learned(config.perception.learned_model or None)  # its error before any worker
    if args.retries < 0:
        raise CliError(f"--retries must be at least 0, got {args.retries}")
    if args.address and args.executor != "ray":
        raise CliError("--address is for --executor ray")
    trials = args.trials if args.trials is not None else preset.get("trials", 100)
    if trials > LIMITS.trials or args.workers > LIMITS.workers:
        raise CliError(f"--trials must be at most {LIMITS.trials} and --workers at most "
                       f"{LIMITS.workers}, got {trials} and {args.workers}")
    if trials < 1 or args.workers < 1:
        raise CliError(f"--trials and --workers must be at least 1, got {trials} and "
                       f"{args.workers}")
    scenes = _load_scene_file(args.scenes, config) if args.scenes else None
    objects_text = args.objects or preset.get("objects")
    if not objects_text and scenes is None:
        raise CliError("give --objects (or --scenes, whose object counts are then used)")
    objects = _int_list(objects_text, "objects") if objects_text else sorted(scenes)
    for n in objects:
        check_objects(n)
    if scenes is not None:
        missing = [n for n in objects if n not in scenes]
        if missing:
            raise CliError(f"--scenes {args.scenes}: holds no scene of {missing} object(s); it "
                           f"holds scenes of {sorted(scenes)} objects")
    _check_manifest(args.out, _manifest(args, config))
    jobs = _jobs(policies, objects, trials, scenes)
    start = time.perf_counter()
    run_jobs(jobs, args.out, config, args.seed, scenes, args.workers, args.robot,
             args.executor, args.address, args.retries)
    elapsed = time.perf_counter() - start
    summary = summarise(read_rows(args.out / "trials.csv"), policies, objects)
    table = table_markdown(summary, policies, objects)
    (args.out / "table.md").write_text(table)
    plot(summary, policies, objects, args.out / "results.png")
    print(table)
    print(f"{len(jobs)} episodes ({elapsed:.0f} s this run, {args.workers} worker(s)); "
          f"wrote {args.out / 'trials.csv'}, table.md, results.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
