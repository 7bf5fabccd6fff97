"""Resumable training loop shared by every stage.

    result = run(work, "texthom", model, optimizer, steps, step_fn, seed)

``step_fn(step, rng, gen)`` computes the loss of one step (rng: numpy Generator, gen:
torch Generator, both seeded by (seed, stage, step)), so a run resumed from its
periodic snapshot (work/state/<stage>.pt: model, optimizer, step, loss log) continues
exactly as the uninterrupted run would. A finished stage leaves work/state/<stage>.done.pt
and is not trained again. Both files keep the stage's recipe (steps, seed, parameter
shapes, learning rates, schedule and the caller's ``recipe`` words); a work folder made by
another recipe is refused (StageMismatch) instead of mixed into this one. Returns the
stage's record for the manifest.
"""

import os
import time

import numpy as np
import torch

__all__ = ["run", "step_generators", "log", "cosine", "StageMismatch"]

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


class StageMismatch(RuntimeError):
    """A snapshot or finished stage in the work folder was made by another recipe."""


def _recipe(model, optimizer, steps, seed, schedule, recipe):
    hyper = [{k: v for k, v in g.items() if k not in ("params", "lr") and isinstance(v, (int, float, bool, tuple))}
             | {"lr": g.get("initial_lr", g["lr"])} for g in optimizer.param_groups]
    samples = None if schedule is None else [round(float(schedule(s)), 6) for s in range(0, steps, max(1, steps // 8))]
    return {"steps": int(steps), "seed": int(seed), "recipe": recipe, "optimizer": hyper, "schedule": samples,
            "shapes": {k: list(v.shape) for k, v in model.state_dict().items()}}


def _check_recipe(path, stage, stored, wanted):
    """Files written before recipes were kept have none; they are taken as they are."""
    if stored is None:
        return
    changed = [f"{k} {stored.get(k)!r} -> {wanted[k]!r}" if k != "shapes" else "parameter shapes"
               for k in wanted if stored.get(k) != wanted[k]]
    if changed:
        raise StageMismatch(f"{path} was trained by another recipe ({'; '.join(changed)}): use a new work "
                            f"folder, or delete {os.path.join(os.path.dirname(path), stage)}*.pt to train this "
                            f"stage again")


def _save(path, payload):
    tmp = path + ".tmp"
    torch.save(payload, tmp)
    os.replace(tmp, path)


def run(work, stage, model, optimizer, steps, step_fn, seed, schedule=None, log_every=50, recipe=None):
    """Train ``model`` for ``steps`` steps of ``step_fn`` (returns a dict of float losses,
    "loss" the one to minimise); ``schedule(step)`` scales the learning rate; ``recipe``
    (words) names what else makes the stage, such as its loss weights."""
    state_dir = os.path.join(work, "state")
    os.makedirs(state_dir, exist_ok=True)
    done_path = os.path.join(state_dir, f"{stage}.done.pt")
    snap_path = os.path.join(state_dir, f"{stage}.pt")
    wanted = _recipe(model, optimizer, steps, seed, schedule, recipe)
    if os.path.exists(done_path):
        done = torch.load(done_path, map_location="cpu")
        _check_recipe(done_path, stage, done.get("recipe"), wanted)
        model.load_state_dict(done["model"])
        log(stage, f"already trained ({done['record']['steps']} steps), skipped")
        return done["record"]
    start, history, seconds = 0, [], 0.0
    if os.path.exists(snap_path):
        snap = torch.load(snap_path, map_location="cpu")
        _check_recipe(snap_path, stage, snap.get("recipe"), wanted)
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
                              "history": history, "seconds": seconds, "recipe": wanted})
            last_snap = time.time()
    model.eval()
    record = {"steps": steps, "seconds": round(seconds, 1), "final": history[-1] if history else {},
              "history": history}
    _save(done_path, {"model": model.state_dict(), "record": record, "recipe": wanted})
    if os.path.exists(snap_path):
        os.remove(snap_path)
    return record
