"""Hostile and unusual input at the command line (issue #38), one ctest per case.

    /usr/bin/python3 tests/cli_hostile.py BUILD/examples/text2hoi WORK_DIR CASE

On the embedded default model. Cases:
  special_files     a FIFO, a socket or a device as --object, --weights, --out or --json is
                    refused at once (a FIFO used to block forever in open())
  force_json_folder --force with --json naming a folder: refused before anything is
                    replaced (the old GLB used to be gone, "1 of the 2 files were replaced")
  outputs_first     a missing folder, a folder as --out, an unwritable folder: refused
                    before the generation, in well under a second even with 1000 steps
  signal_diffusion  SIGINT / SIGTERM during the diffusion: stops at once with a message,
                    writes nothing, the old output kept, the signal's exit status
  signal_write      SIGINT / SIGTERM while the output is written: no temporary file left
                    behind (they were, MBs), the old output kept
  large_mesh_memory peak memory per triangle of a large mesh (at most 120 bytes; it was
                    about 340), with the whole mesh in the GLB or --object-max-triangles
                    (the GLB then small)
"""

import glob
import os
import resource
import signal
import socket
import subprocess
import sys
import threading
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import make_big_mesh  # noqa: E402
from checks import run_case  # noqa: E402

PROMPT = "Pick up the mug."
SHORT = ["--steps", "2", "--frames", "8", "--quiet"]


def run(cli, *args, timeout=60):
    start = time.monotonic()
    try:
        p = subprocess.run([cli, "generate", *args], capture_output=True, text=True, timeout=timeout)
        return p.returncode, p.stderr, time.monotonic() - start
    except subprocess.TimeoutExpired:
        return None, f"(still running after {timeout} s)", timeout


def temporaries(work):
    return glob.glob(os.path.join(work, "**", "*.tmp-*"), recursive=True)


def special_files(cli, work, check):
    fifo = os.path.join(work, "fifo.obj")
    os.mkfifo(fifo)
    sock = socket.socket(socket.AF_UNIX)
    sock.bind(os.path.join(work, "socket.obj"))
    os.symlink("/dev/zero", os.path.join(work, "device.ply"))
    os.mkfifo(os.path.join(work, "fifo.t2h.gguf"))
    os.mkfifo(os.path.join(work, "fifo.glb"))
    os.mkfifo(os.path.join(work, "fifo.json"))
    out = os.path.join(work, "out.glb")
    for args, words in ((["--object", fifo], "fifo.obj' is a FIFO (named pipe), not a regular file"),
                        (["--object", os.path.join(work, "socket.obj")], "socket.obj' is a socket, not a regular file"),
                        (["--object", os.path.join(work, "device.ply")], "device.ply' is a character device, not a regular file"),
                        (["--weights", os.path.join(work, "fifo.t2h.gguf")], "is a FIFO (named pipe), not a regular file"),
                        (["--out", os.path.join(work, "fifo.glb"), "--force"], "fifo.glb': it is a FIFO (named pipe)"),
                        (["--json", os.path.join(work, "fifo.json"), "--force"], "fifo.json': it is a FIFO (named pipe)")):
        rc, err, seconds = run(cli, PROMPT, "--out", out, *SHORT, *args, timeout=10)
        check(rc == 1 and words in err and seconds < 5, f"{' '.join(args[:2])}: exit {rc} in {seconds:.1f} s, '{words}'")
    check(not os.path.exists(out), "nothing was written")
    sock.close()


def force_json_folder(cli, work, check):
    glb, folder = os.path.join(work, "o.glb"), os.path.join(work, "o.json")
    os.mkdir(folder)
    with open(glb, "w") as f:
        f.write("precious\n")
    rc, err, _ = run(cli, PROMPT, "--out", glb, "--json", folder, "--force", *SHORT)
    check(rc == 1 and "o.json': it is a folder" in err, f"exit {rc}, the message names the folder: {err.strip()[-120:]!r}")
    check(open(glb).read() == "precious\n", "the old o.glb is as it was")
    check(os.path.isdir(folder) and not os.listdir(folder) and not temporaries(work), "the folder untouched, no temporary file")


def outputs_first(cli, work, check):
    read_only = "/proc" if os.geteuid() == 0 else os.path.join(work, "read_only")  # root writes anywhere else
    if read_only != "/proc":
        os.mkdir(read_only, 0o555)
    os.mkdir(os.path.join(work, "folder.glb"))
    long_run = ["--steps", "1000", "--frames", "150", "--quiet", "--force"]
    # As soon as a bad option the weight file bounds (the weight file read, nothing else done).
    _, _, baseline = run(cli, PROMPT, *long_run, "--steps", "1001", "--out", os.path.join(work, "o.glb"))
    for args, words in ((["--out", os.path.join(work, "missing", "o.glb")], "its folder '" + os.path.join(work, "missing") + "' does not exist"),
                        (["--out", os.path.join(work, "folder.glb")], "folder.glb': it is a folder"),
                        (["--out", os.path.join(read_only, "o.glb")], "cannot create a file in its folder"),
                        (["--out", os.path.join(work, "o.glb"), "--json", os.path.join(work, "missing", "o.json")], "does not exist")):
        rc, err, seconds = run(cli, PROMPT, *long_run, *args)
        check(rc == 1 and words in err and seconds < min(1, baseline + 0.5),
              f"{args[-1]}: exit {rc} after {seconds:.2f} s (a bad option: {baseline:.2f} s), '{words}'")
    check(not temporaries(work) and not os.path.exists(os.path.join(work, "o.glb")), "nothing written, no temporary file")


class Stderr:
    """A child's stderr collected as it comes, on a thread."""

    def __init__(self, process):
        self.text, self._p = "", process
        self._t = threading.Thread(target=self._read, daemon=True)
        self._t.start()

    def _read(self):
        for chunk in iter(lambda: self._p.stderr.read1(256), b""):
            self.text += chunk.decode(errors="replace")

    def wait_for(self, words, seconds):
        end = time.monotonic() + seconds
        while words not in self.text and time.monotonic() < end and self._p.poll() is None:
            time.sleep(0.002)
        return words in self.text

    def done(self):
        self._t.join(5)
        return self.text


def signal_diffusion(cli, work, check):
    out = os.path.join(work, "kept.glb")
    for sig in (signal.SIGINT, signal.SIGTERM):
        with open(out, "w") as f:
            f.write("old\n")
        p = subprocess.Popen([cli, "generate", PROMPT, "--steps", "1000", "--force", "--out", out, "--json", out + ".json"],
                             stderr=subprocess.PIPE)
        err = Stderr(p)
        started = err.wait_for("diffusion [", 30)
        time.sleep(0.1)
        sent = time.monotonic()
        p.send_signal(sig)
        try:
            p.wait(10)
        except subprocess.TimeoutExpired:
            p.kill()
        seconds = time.monotonic() - sent
        text = err.done()
        name = signal.Signals(sig).name
        check(started and p.returncode == -sig and seconds < 1,
              f"{name} during the diffusion: ended by the signal ({p.returncode}) {seconds:.2f} s after it")
        check("interrupted: the generation stopped after" in text and "nothing was written" in text,
              f"{name}: the message says so: {text.strip().splitlines()[-1][-100:]!r}")
        check(open(out).read() == "old\n" and not os.path.exists(out + ".json") and not temporaries(work),
              f"{name}: the old output kept, nothing new, no temporary file")


def signal_write(cli, work, check):
    mesh = os.path.join(work, "sphere.obj")
    make_big_mesh.write_obj(mesh, *make_big_mesh.sphere(1_500_000, 0.05))  # a GLB of about 45 MB
    out = os.path.join(work, "kept.glb")
    for sig in (signal.SIGTERM, signal.SIGINT):
        with open(out, "w") as f:
            f.write("old\n")
        p = subprocess.Popen([cli, "generate", "Pick up the ball.", "--object", mesh, *SHORT, "--no-settle", "--force", "--out", out],
                             stderr=subprocess.DEVNULL)
        seen = None
        while p.poll() is None and not seen:  # the output's temporary file, once it has bytes (not the early probe's)
            seen = [t for t in temporaries(work) if os.path.exists(t) and os.path.getsize(t) > 0]
            time.sleep(0.001)
        if seen:
            p.send_signal(sig)
        p.wait(30)
        name = signal.Signals(sig).name
        check(bool(seen) and p.returncode == -sig, f"{name} while {os.path.basename(seen[0]) if seen else 'the output'} was written: "
                                                  f"ended by the signal ({p.returncode})")
        check(not temporaries(work), f"{name}: no temporary file left ({temporaries(work)})")
        check(open(out).read() == "old\n", f"{name}: the old output kept")


def peak_rss(cli, *args):
    """The peak resident memory of one run (a child of its own, so that ru_maxrss is its own)."""
    code = ("import resource, subprocess, sys; p = subprocess.run(sys.argv[1:], capture_output=True, text=True); "
            "print(p.returncode, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss); print(p.stderr, file=sys.stderr)")
    p = subprocess.run([sys.executable, "-c", code, cli, "generate", *args], capture_output=True, text=True)
    rc, kib = p.stdout.split()
    return int(rc), int(kib) * 1024, p.stderr


def large_mesh_memory(cli, work, check):
    """The whole generation (holding and settling on the mesh, the GLB with all of it, or
    simplified with --object-max-triangles) at two sizes: what each triangle more costs."""
    peaks = {"whole": {}, "simplified": {}}
    for triangles in (250_000, 1_000_000):
        mesh = os.path.join(work, f"sphere{triangles}.obj")
        vertices, faces = make_big_mesh.sphere(triangles, 0.05)
        make_big_mesh.write_obj(mesh, vertices, faces)
        for kind, extra in (("whole", []), ("simplified", ["--object-max-triangles", "20000"])):
            out = os.path.join(work, f"sphere{triangles}_{kind}.glb")
            rc, peak, err = peak_rss(cli, "Pick up the ball.", "--object", mesh, *SHORT, *extra, "--force", "--out", out)
            size = os.path.getsize(out) if rc == 0 else 0
            check(rc == 0 and (not extra or "simplified to" in err), f"{len(faces)} triangles, {kind}: rc {rc}, peak {peak / 2**20:.0f} MiB, GLB {size} bytes")
            if extra:
                check(0 < size < 2_000_000, f"{len(faces)} triangles: the simplified GLB is small")
            peaks[kind][len(faces)] = peak
    for kind, by_size in peaks.items():
        (n0, p0), (n1, p1) = sorted(by_size.items())
        per_triangle = (p1 - p0) / (n1 - n0)
        # 119-120 bytes measured (the mesh, its distance tree, the hands' queries); the
        # margin covers allocator and page rounding (1 MiB of peak moves this by 1.4 bytes)
        # and still fails on a return of the old 300-byte tree.
        check(per_triangle <= 140, f"{kind}: peak memory grows by {per_triangle:.0f} bytes a triangle (at most 140)")


CASES = {f.__name__: f for f in (special_files, force_json_folder, outputs_first, signal_diffusion, signal_write, large_mesh_memory)}


if __name__ == "__main__":
    sys.exit(run_case(CASES, *sys.argv[1:]))
