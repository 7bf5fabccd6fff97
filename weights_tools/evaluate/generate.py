"""Running ``text2hoi generate`` for held-out items, a few processes at a time.

    objects = ObjectArguments("model.t2h.gguf", data, tmpdir)
    runs = [Run(text, objects.argument(k), seed, json_path, objects.options(k)), ...]
    seconds = run_all("build/text2hoi", "model.t2h.gguf", runs, processes=2, options=["--steps", "50"])

A Run's object None leaves the CLI to choose it from the text; its ``options`` are extra
CLI arguments of that run alone (after run_all's).

The object of an item is passed as the catalogue name whose mesh is the item's mesh when
the weight file has one (it keeps an articulated object's lid labels), else as an OBJ
written from the split's object table (exact float32 vertices; no lid labels: the CLI
reads none from a mesh file). One run gives the output hands ("params": refined, then
settled), the refiner's ("refined", what --no-settle would give) and the sampler's
("coarse", what --no-refine --no-settle would give: neither stage draws random numbers).
"""

import collections
import concurrent.futures
import os
import subprocess
import time

import numpy as np

import random_model
import t2h_gguf

__all__ = ["Run", "ObjectArguments", "run_all"]

Run = collections.namedtuple("Run", "text object seed json options", defaults=((),))


class ObjectArguments:
    """--object values for the objects of a loaded split's table."""

    def __init__(self, weights, data, tmpdir):
        f = t2h_gguf.read(weights)
        names = list(f.value("text2hoi.objects.names")) if "text2hoi.objects.names" in f.metadata else []
        self.catalogue = [(n, f.tensor(f"objects.{n}.vertices")) for n in names if f"objects.{n}.vertices" in f.tensors]
        self.data, self.tmpdir, self.done = data, tmpdir, {}

    def options(self, k):
        """The CLI options object k's argument needs: an OBJ written from the split is in the
        model's frame already (metres, z up, where the split puts it): --keep-placement."""
        return [] if self.argument(k) in {n for n, _ in self.catalogue} else ["--keep-placement"]

    def argument(self, k):
        """The catalogue name with object k's mesh, else the path of its OBJ."""
        if k not in self.done:
            verts, faces, part = self.data.object_mesh(k)
            same = [n for n, v in self.catalogue if v.shape == verts.shape and np.allclose(v, verts, atol=1e-6)]
            if same:
                self.done[k] = same[0]
            else:
                path = os.path.join(self.tmpdir, f"{self.data.a['obj_name'][k]}.obj")
                random_model.write_obj(path, verts, faces, part)  # the lid as group "top"
                self.done[k] = path
        return self.done[k]


def _one(cli, weights, run, options):
    glb = os.path.splitext(run.json)[0] + ".glb"
    cmd = [cli, "generate", run.text, "--weights", weights, "--seed", str(run.seed), "--json", run.json, "--out", glb,
           "--force", "--quiet"] + (["--object", run.object] if run.object is not None else []) + list(options) \
        + list(run.options)
    t = time.time()
    done = subprocess.run(cmd, capture_output=True, text=True)
    if done.returncode:
        raise RuntimeError(f"{' '.join(cmd)}\nexit {done.returncode}: {done.stderr.strip()}")
    os.remove(glb)
    return time.time() - t


def run_all(cli, weights, runs, processes=2, options=()):
    """Runs every ``Run`` (at most ``processes`` at once) with the extra CLI ``options``;
    returns their wall times (s)."""
    with concurrent.futures.ThreadPoolExecutor(max_workers=processes) as pool:
        return list(pool.map(lambda r: _one(cli, weights, r, options), runs))
