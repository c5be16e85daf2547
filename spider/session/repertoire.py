"""A gait repertoire run: MAP-Elites (spider/adaptation/map_elites.py) with its evaluations on Ray.

Each evaluation walks one genome (gait/repertoire_params.py, decoded into a custom ``gait:``
section) forward in the twin, physics only (flat floor, no lidar, no SLAM: spider_sim's
``evaluate_gait_settings`` through spider/session/backends.py), and returns its leg-contact
descriptor and performance. Ray actors (one per CPU of the local Ray or the cluster) each build
the robot once and take batches of genomes; the driver keeps two batches per actor in flight, adds
results to the archive as they come, and writes a checkpoint (``archive.npz``) every
``checkpoint_every`` evaluations and at the end. ``resume`` continues from the checkpoint, with
the random stream moved on by the evaluations already done (a resumed run does not repeat itself).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from spider.adaptation.map_elites import Archive, load_archive, save_archive

BATCH = 4  # genomes per actor call: amortises Ray's per-call cost (a trial is ~0.3 s of CPU)
ARCHIVE = "archive.npz"


@dataclass
class RepertoireConfig:
    """What one repertoire run searches with and how each trial walks."""

    evaluations: int = 20000  # total, counting the ones a resumed checkpoint already has
    initial: int = 50  # uniform random genomes before variation starts (plus the robot's own patterns)
    checkpoint_every: int = 500
    command_vx_mps: float = 0.2
    duration_s: float = 3.0
    warmup_s: float = 1.0
    seed: int = 0
    description: str | None = None  # robot description YAML (None: models/spider.yaml)
    faults: list[dict] = field(default_factory=list)  # a damaged robot's faults, switched on at each reset


def seed_genomes(desc: Any) -> np.ndarray:
    """The robot's own patterns (tetrapod, ripple, wave at the description's timing) as genomes (3, G)."""
    from gait.phase import PATTERNS
    from gait.repertoire_params import encode_pattern

    params = desc.gait_params()
    return np.array([encode_pattern(name, *params.cycle(name), params.step_height_m, params.body_height_m) for name in PATTERNS])


def evaluate_batch(genomes: np.ndarray, cfg: RepertoireConfig, description: Any) -> list[dict[str, Any]]:
    """Walk each genome in the twin (this process's robot); one result dict per genome."""
    from gait.repertoire_params import decode
    from spider.session.backends import evaluate_gait_settings_in_sim

    return [evaluate_gait_settings_in_sim(decode(g), description=description, faults=cfg.faults,
                                          command_vx_mps=cfg.command_vx_mps, duration_s=cfg.duration_s,
                                          warmup_s=cfg.warmup_s) for g in genomes]


def _actor_class():
    import ray

    @ray.remote(num_cpus=1)
    class Evaluator:
        """One twin per actor, built once (the description is loaded here, on the worker)."""

        def __init__(self, cfg: RepertoireConfig) -> None:
            from spider.robot.description import load_description

            self.cfg = cfg
            self.desc = load_description(Path(cfg.description) if cfg.description else None)

        def run(self, genomes: np.ndarray) -> tuple[np.ndarray, list[dict[str, Any]], float]:
            t0 = time.process_time()
            out = evaluate_batch(genomes, self.cfg, self.desc)
            return genomes, out, time.process_time() - t0

    return Evaluator


def run_repertoire(cfg: RepertoireConfig, out: Path, resume: bool = False, progress: bool = True,
                   on_checkpoint: Callable[[Archive], Any] | None = None) -> tuple[Archive, dict[str, Any]]:
    """Fill an archive on the running Ray (ray.init first); returns it and the run's numbers."""
    import ray

    from gait.repertoire_params import SIZE
    from spider.robot.description import load_description

    desc = load_description(Path(cfg.description) if cfg.description else None)
    path = Path(out) / ARCHIVE
    archive, prior_wall_s, prior_cpu_s = Archive(genome_size=SIZE), 0.0, 0.0
    if resume:
        archive, extra = load_archive(path)
        prior_wall_s, prior_cpu_s = float(extra.get("wall_s", 0.0)), float(extra.get("cpu_s", 0.0))
    rng = np.random.default_rng([cfg.seed, archive.evaluations])
    queue = [] if archive.evaluations else list(seed_genomes(desc))

    def next_batch() -> np.ndarray:
        while len(queue) < BATCH:
            if archive.evaluations + len(queue) + in_flight * BATCH < cfg.initial:
                queue.extend(rng.random((BATCH, SIZE)))
            else:
                queue.extend(archive.children(BATCH, rng))
        batch = np.array(queue[:BATCH])
        del queue[:BATCH]
        return batch

    workers = max(1, int(ray.cluster_resources().get("CPU", 1)))
    Evaluator = _actor_class()
    actors = [Evaluator.remote(cfg) for _ in range(workers)]
    pending: dict[Any, Any] = {}
    in_flight = 0
    from tqdm import tqdm

    bar = tqdm(total=cfg.evaluations, initial=archive.evaluations, unit="eval", disable=not progress, dynamic_ncols=True)
    t0, cpu_s, next_checkpoint = time.perf_counter(), 0.0, archive.evaluations + cfg.checkpoint_every
    extra: dict[str, Any] = {}

    def numbers() -> dict[str, Any]:
        wall = time.perf_counter() - t0
        return {"wall_s": prior_wall_s + wall, "cpu_s": prior_cpu_s + cpu_s, "workers": workers,
                "command_vx_mps": cfg.command_vx_mps, "duration_s": cfg.duration_s, "warmup_s": cfg.warmup_s}

    try:
        def submit(actor: Any) -> None:
            nonlocal in_flight
            if archive.evaluations + in_flight * BATCH >= cfg.evaluations:
                return
            pending[actor.run.remote(next_batch())] = actor
            in_flight += 1

        for actor in actors:
            submit(actor)
            submit(actor)
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            actor = pending.pop(done[0])
            in_flight -= 1
            genomes, results, cpu = ray.get(done[0])
            cpu_s += cpu
            for g, r in zip(genomes, results):
                if archive.evaluations < cfg.evaluations:
                    archive.add(g, np.asarray(r["contact"]), r["performance"])
                    bar.update(1)
            bar.set_postfix(cells=len(archive), refresh=False)
            if archive.evaluations >= next_checkpoint:
                extra = numbers()
                save_archive(archive, path, **extra)
                next_checkpoint += cfg.checkpoint_every
                if on_checkpoint is not None:
                    on_checkpoint(archive)
            submit(actor)
    except KeyboardInterrupt:
        save_archive(archive, path, **numbers())  # Ctrl-C keeps what was found: --resume continues
        raise
    except ray.exceptions.RayError as exc:
        save_archive(archive, path, **numbers())
        from spider.errors import ConfigError

        raise ConfigError(f"Ray failed after {archive.evaluations} evaluations ({type(exc).__name__}); the archive so far is "
                          f"in {path}: --resume continues from it") from None
    finally:
        bar.close()
        for actor in actors:
            try:
                ray.kill(actor)
            except Exception:  # noqa: BLE001 - a dead cluster has nothing left to kill
                pass
    extra = numbers()
    save_archive(archive, path, **extra)
    return archive, extra
