"""Resumable training loop shared by every stage.

    result = run(work, "texthom", model, optimizer, steps, step_fn, seed)

``step_fn(step, rng, gen)`` computes the loss of one step (rng: numpy Generator, gen:
torch Generator, both seeded by (seed, stage, step)), so a run resumed from its
periodic snapshot (work/state/<stage>.pt: model, optimizer, step, loss log) continues
exactly as the uninterrupted run would. A finished stage leaves work/state/<stage>.done.pt
and is not trained again. Returns the stage's record for the manifest.
"""

import os
import time

import numpy as np
import torch

__all__ = ["run", "step_generators", "log", "cosine"]

SNAPSHOT_SECONDS = 120


def log(stage, message):
    print(f"[{time.strftime('%H:%M:%S')}] {stage}: {message}", flush=True)


def step_generators(seed, stage, step):
    key = [int(seed), sum(map(ord, stage)), int(step)]
    gen = torch.Generator().manual_seed(int(np.random.SeedSequence(key).generate_state(1)[0]))
    return np.random.default_rng(key), gen


def cosine(steps, warmup=0):
    """Learning-rate factor: linear warm-up, then cosine decay to zero."""
    return lambda s: min(1.0, (s + 1) / max(warmup, 1)) * 0.5 * (1 + np.cos(np.pi * s / steps))


def _save(path, payload):
    tmp = path + ".tmp"
    torch.save(payload, tmp)
    os.replace(tmp, path)


def run(work, stage, model, optimizer, steps, step_fn, seed, schedule=None, log_every=50):
    """Train ``model`` for ``steps`` steps of ``step_fn`` (returns a dict of float losses,
    "loss" the one to minimise); ``schedule(step)`` scales the learning rate."""
    state_dir = os.path.join(work, "state")
    os.makedirs(state_dir, exist_ok=True)
    done_path = os.path.join(state_dir, f"{stage}.done.pt")
    snap_path = os.path.join(state_dir, f"{stage}.pt")
    if os.path.exists(done_path):
        done = torch.load(done_path, map_location="cpu")
        model.load_state_dict(done["model"])
        log(stage, f"already trained ({done['record']['steps']} steps), skipped")
        return done["record"]
    start, history, seconds = 0, [], 0.0
    if os.path.exists(snap_path):
        snap = torch.load(snap_path, map_location="cpu")
        model.load_state_dict(snap["model"])
        optimizer.load_state_dict(snap["optimizer"])
        start, history, seconds = snap["step"], snap["history"], snap["seconds"]
        log(stage, f"resumed at step {start}")
    base_lr = [g.setdefault("initial_lr", g["lr"]) for g in optimizer.param_groups]
    model.train()
    last_snap = time.time()
    window = []
    for step in range(start, steps):
        t0 = time.time()
        if schedule is not None:
            for g, lr in zip(optimizer.param_groups, base_lr):
                g["lr"] = lr * schedule(step)
        rng, gen = step_generators(seed, stage, step)
        losses = step_fn(step, rng, gen)
        optimizer.zero_grad(set_to_none=True)
        losses["loss"].backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
        optimizer.step()
        window.append({k: float(v) for k, v in losses.items()})
        seconds += time.time() - t0
        if (step + 1) % log_every == 0 or step + 1 == steps:
            mean = {k: float(np.mean([w[k] for w in window])) for k in window[0]}
            history.append({"step": step + 1, **mean})
            window = []
            log(stage, f"step {step + 1}/{steps} " + " ".join(f"{k} {v:.4g}" for k, v in mean.items())
                + f" ({seconds / (step + 1):.2f} s/step)")
        if time.time() - last_snap > SNAPSHOT_SECONDS and step + 1 < steps:
            _save(snap_path, {"model": model.state_dict(), "optimizer": optimizer.state_dict(), "step": step + 1,
                              "history": history, "seconds": seconds})
            last_snap = time.time()
    model.eval()
    record = {"steps": steps, "seconds": round(seconds, 1), "final": history[-1] if history else {},
              "history": history}
    _save(done_path, {"model": model.state_dict(), "record": record})
    if os.path.exists(snap_path):
        os.remove(snap_path)
    return record
