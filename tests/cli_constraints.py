"""Constrained generation at the command line (issue #34): --object-path, --continue.

    /usr/bin/python3 tests/cli_constraints.py BUILD/examples/text2hoi WORK_DIR CASE

On the embedded default model, 20 DDIM steps. Cases:
  object_path  the JSON's object is at each keyframe of the path file (position, rotation,
               lid angle; with holding and settling, and with --no-settle), a hand keyframe's
               translation is the hand's; the same command twice gives the same bytes
  continue     a second generation continues the first (--continue, --overlap): its first
               frames are the first's last, hands and object, its hand type and object
               carried over; a third continues the second
  refused      bad path files and continuation files, bad option pairs: a message naming
               what is wrong, exit status 1 or 2, no output file, no diffusion step run
  then         three prompts (--then) in one sequence: its segments, verbs and seeds in the
               JSON, no jump at the seams
  long         320 frames of one prompt (past the model's 150): windows of 150 overlapping
               by 10
"""

import json
import math
import os
import subprocess
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from checks import run_case  # noqa: E402

QUICK = ["--steps", "20", "--sampler", "ddim", "--threads", "1"]


def run(cli, *args):
    p = subprocess.run([cli, "generate", *args], capture_output=True, text=True, timeout=300)
    return p.returncode, p.stderr


def said(code, err):
    """What a run said, for a check's line: nothing when it succeeded."""
    return "" if code == 0 else f" (exit {code}: {err.strip()[-300:]})"


def write(path, doc):
    with open(path, "w") as f:
        f.write(doc if isinstance(doc, str) else json.dumps(doc))
    return path


def turn_about_z(angle):
    c, s = math.cos(angle), math.sin(angle)
    return [[c, -s, 0], [s, c, 0], [0, 0, 1]]


def rot6d_matrix(r6):
    """The object vector's rot6d to its matrix (Gram-Schmidt, as rotation.hpp)."""
    a1, a2 = [r6[0], r6[2], r6[4]], [r6[1], r6[3], r6[5]]
    n1 = math.sqrt(sum(v * v for v in a1))
    b1 = [v / n1 for v in a1]
    d = sum(x * y for x, y in zip(b1, a2))
    b2 = [y - d * x for x, y in zip(b1, a2)]
    n2 = math.sqrt(sum(v * v for v in b2))
    b2 = [v / n2 for v in b2]
    b3 = [b1[1] * b2[2] - b1[2] * b2[1], b1[2] * b2[0] - b1[0] * b2[2], b1[0] * b2[1] - b1[1] * b2[0]]
    return [[b1[i], b2[i], b3[i]] for i in range(3)]


def worst(a, b):
    return max(abs(x - y) for x, y in zip(a, b))


def object_path(cli, work, check):
    path = write(os.path.join(work, "path.json"), {
        "object": [
            {"frame": 0, "position": [0, 0, 0]},
            {"frame": 30, "position": [-0.05, 0.02, 0.2], "rotation": turn_about_z(0.7), "angle": 0.0},
            {"frame": 59, "position": [-0.15, 0, 0]},
        ],
        "right": [{"frame": 59, "translation": [-0.1, -0.12, 0.1]}],
        "border_frames": 6,
    })
    for extra in ([], ["--no-settle"]):
        name = "settled" if not extra else "raw"
        out = os.path.join(work, f"{name}.json")
        code, err = run(cli, "Lift the mug with your right hand and put it down.", "--object", "mug", "--frames", "60", *QUICK,
                        "--object-path", path, "--out", os.path.join(work, f"{name}.glb"), "--json", out, "--quiet", *extra)
        if not check(code == 0, f"{name}: the run succeeds{said(code, err)}"):
            continue
        doc = json.load(open(out))
        params = doc["object"]["params"]
        check(worst(params[0][:3], [0, 0, 0]) <= 1e-5 and worst(params[59][:3], [-0.15, 0, 0]) <= 1e-5,
              f"{name}: the object is at the first and last keyframes ({params[0][:3]}, {params[59][:3]})")
        check(worst(params[30][:3], [-0.05, 0.02, 0.2]) <= 1e-5, f"{name}: and at frame 30, 20 cm up ({params[30][:3]})")
        r = rot6d_matrix(params[30][3:9])
        check(max(worst(a, b) for a, b in zip(r, turn_about_z(0.7))) <= 1e-5, f"{name}: turned as given at frame 30")
        check(abs(params[30][9]) <= 1e-6, f"{name}: with the lid angle given ({params[30][9]})")
        check(worst(doc["right"]["params"][59][:3], [-0.1, -0.12, 0.1]) <= 1e-5,
              f"{name}: the right hand's translation at frame 59 is the given one ({doc['right']['params'][59][:3]})")
    # Determinism: the same command, the same GLB bytes.
    glbs = []
    for i in range(2):
        out = os.path.join(work, f"again{i}.glb")
        run(cli, "Lift the mug.", "--object", "mug", "--frames", "60", *QUICK, "--threads", str(i + 1), "--object-path", path, "--out", out,
            "--quiet")
        glbs.append(open(out, "rb").read() if os.path.exists(out) else b"")
    check(glbs[0] and glbs[0] == glbs[1], "the same seed and path on 1 and 2 threads: the same GLB bytes")


def continue_(cli, work, check):
    first, second, third = (os.path.join(work, f"{n}.json") for n in ("first", "second", "third"))
    code, err = run(cli, "Pick up the bottle with your left hand.", "--object", "bottle", "--seed", "3", "--frames", "50", *QUICK,
                    "--out", os.path.join(work, "first.glb"), "--json", first, "--quiet")
    check(code == 0, f"the first generation{said(code, err)}")
    code, err = run(cli, "Shake the bottle.", "--continue", first, "--overlap", "8", "--frames", "70", *QUICK,
                    "--out", os.path.join(work, "second.glb"), "--json", second, "--quiet")
    if not check(code == 0, f"the second continues it{said(code, err)}"):
        return
    a, b = json.load(open(first)), json.load(open(second))
    check(b["hand_type"] == a["hand_type"] and b["object_name"] == "bottle",
          f"its hand type and object are the first's ({b['hand_type']}, {b['object_name']})")
    obj = max(worst(x, y) for x, y in zip(a["object"]["params"][-8:], b["object"]["params"][:8]))
    check(obj <= 1e-5, f"its first 8 object frames are the first's last 8 (max difference {obj:.2g})")
    for side in ("left", "right"):
        if side in a:
            hand = max(worst(x, y) for x, y in zip(a[side]["params"][-8:], b[side]["params"][:8]))
            check(hand <= 1e-5, f"and its {side} hand's (max difference {hand:.2g})")
    code, err = run(cli, "Put the bottle down.", "--continue", second, "--frames", "40", *QUICK,
                    "--out", os.path.join(work, "third.glb"), "--json", third, "--quiet")
    check(code == 0 and worst(json.load(open(third))["object"]["params"][0], b["object"]["params"][-10]) <= 1e-5,
          "a third continues the second with the default overlap of 10 frames")


def refused(cli, work, check):
    base = ["Lift the mug.", "--object", "mug", "--frames", "40", *QUICK]
    prev = os.path.join(work, "prev.json")
    run(cli, *base, "--out", os.path.join(work, "prev.glb"), "--json", prev, "--quiet")
    mesh = os.path.join(work, "cube.obj")
    write(mesh, "v 0 0 0\nv .08 0 0\nv 0 .08 0\nv 0 0 .08\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n")
    mesh_prev = os.path.join(work, "mesh_prev.json")
    run(cli, "Lift it.", "--object", mesh, "--frames", "20", *QUICK, "--out", os.path.join(work, "mesh_prev.glb"), "--json", mesh_prev,
        "--quiet")
    cases = [
        ("a path file that is not JSON", ["--object-path", write(os.path.join(work, "broken.json"), '{"object": [')],
         1, "path", "JSON at byte"),
        ("a misspelt member", ["--object-path", write(os.path.join(work, "typo.json"), {"object": [{"frame": 1, "postion": [0, 0, 0]}]})],
         1, "typo", 'unknown member "postion"'),
        ("a keyframe past the motion", ["--object-path", write(os.path.join(work, "late.json"), {"object": [{"frame": 40, "position": [0, 0, 0]}]})],
         1, "late", "names frame 40, but the motion has frames 0 … 39"),
        ("a frame that is not whole", ["--object-path", write(os.path.join(work, "half.json"), {"object": [{"frame": 2.5, "position": [0, 0, 0]}]})],
         1, "half", '"frame" must be a whole number'),
        ("a position of two numbers", ["--object-path", write(os.path.join(work, "short.json"), {"object": [{"frame": 2, "position": [0, 0]}]})],
         1, "short", '"position" must have 3 numbers'),
        ("a number too large for JSON", ["--object-path", write(os.path.join(work, "huge.json"), '{"object": [{"frame": 2, "position": [1e999, 0, 0]}]}')],
         1, "huge", "number out of range"),
        ("a reflection as rotation", ["--object-path", write(os.path.join(work, "mirror.json"),
                                                             {"object": [{"frame": 2, "position": [0, 0, 0], "rotation": [1, 0, 0, 0, 1, 0, 0, 0, -1]}]})],
         1, "mirror", "not a proper rotation"),
        ("the same frame twice", ["--object-path", write(os.path.join(work, "twice.json"),
                                                         {"object": [{"frame": 2, "position": [0, 0, 0]}, {"frame": 2, "position": [0, 0, 1]}]})],
         1, "twice", "given twice"),
        ("a hand the generation lacks", ["--hand", "right", "--object-path", write(os.path.join(work, "left.json"),
                                                                                   {"left": [{"frame": 2, "translation": [0, 0, 0]}]})],
         1, "lefthand", "the generation has no left hand"),
        ("a hand keyframe of 5 numbers", ["--object-path", write(os.path.join(work, "five.json"), {"right": [{"frame": 2, "params": [0] * 5}]})],
         1, "five", "has 5 numbers"),
        ("a missing path file", ["--object-path", os.path.join(work, "absent.json")], 1, "absent", "absent.json"),
        ("a continuation file that is not a generation", ["--continue", write(os.path.join(work, "notgen.json"), {"object": []})],
         1, "notgen", "not a generation's JSON"),
        ("an overlap longer than the earlier motion", ["--continue", prev, "--overlap", "41"], 1, "overlap", "1 … 40 are allowed"),
        ("--overlap without --continue", ["--overlap", "5"], 2, "lonely", "--overlap applies to --continue"),
        ("--resample 0", ["--object-path", prev, "--resample", "0"], 2, "zero", "--resample must be a whole number 1 … 32"),
        ("a continuation of a mesh of one's own without --object", ["Shake it.", "--continue", mesh_prev], 1, "mesh",
         "pass the same mesh again"),
    ]
    for what, args, status, name, words in cases:
        out = os.path.join(work, f"{name}.glb")
        argv = args if args[0] == "Shake it." else [*base, *args]
        code, err = run(cli, *argv, "--out", out)  # no --quiet: a diffusion step would show its bar
        check(code == status and words in err and not os.path.exists(out) and "diffusion [" not in err,
              f"{what}: exit {code}, {err.strip().splitlines()[0] if err.strip() else '(no message)'}")


def then(cli, work, check):
    out = os.path.join(work, "three.json")
    code, err = run(cli, "Pick up the can with your right hand.", "--then", "Shake the can.", "--then", "Put the can down.", "--object", "can",
                    "--frames", "40", "--overlap", "6", *QUICK, "--out", os.path.join(work, "three.glb"), "--json", out, "--quiet")
    if not check(code == 0, f"three prompts in one sequence{said(code, err)}"):
        return
    doc = json.load(open(out))
    segments = doc.get("segments", [])
    check(doc["frames"] == 40 + 2 * 34 and [s["first_frame"] for s in segments] == [0, 34, 68],
          f"one motion of 108 frames, the segments at 0, 34 and 68 ({doc['frames']}, {[s['first_frame'] for s in segments]})")
    check([s["verb"] for s in segments] == ["pick_up", "shake", "put_down"] and [s["seed"] for s in segments] == ["0", "1", "2"],
          f"each segment's verb and seed ({[(s['verb'], s['seed']) for s in segments]})")
    check(doc["prompt"] == "Pick up the can with your right hand. Then: Shake the can. Then: Put the can down.", f"the prompts ({doc['prompt']})")
    params = doc["object"]["params"]
    steps = [worst(params[f][:3], params[f - 1][:3]) for f in range(1, len(params))]
    seam_frames = (40, 74)  # the first new frame of segments 2 and 3
    seams = [steps[f - 1] for f in seam_frames]
    inside = [v for i, v in enumerate(steps) if all(abs(i + 1 - f) > 5 for f in seam_frames)]
    check(max(seams) <= max(inside), f"no jump at the seams ({max(seams):.4f} m; largest step inside the segments {max(inside):.4f} m)")
    code, err = run(cli, "Pick up the can.", "--then", "", "--out", os.path.join(work, "empty.glb"))
    check(code == 2 and "--then needs a TEXT" in err, f"an empty --then is refused (exit {code})")
    code, err = run(cli, "Pick up the can.", "--then", "Drop it.", "--frames", "200", "--out", os.path.join(work, "long.glb"))
    check(code == 2 and "--frames is each prompt's length with --then" in err, f"--then with --frames past the maximum is refused (exit {code})")


def long(cli, work, check):
    out = os.path.join(work, "long.json")
    code, err = run(cli, "Shake the bottle.", "--object", "bottle", "--frames", "320", *QUICK, "--out", os.path.join(work, "long.glb"),
                    "--json", out, "--quiet")
    if not check(code == 0, f"320 frames of one prompt{said(code, err)}"):
        return
    doc = json.load(open(out))
    check(doc["frames"] == 320 and [s["first_frame"] for s in doc["segments"]] == [0, 140, 280],
          f"windows at 0, 140 and 280 ({[s['first_frame'] for s in doc['segments']]})")
    glb = os.path.getsize(os.path.join(work, "long.glb"))
    check(glb > 0, f"one GLB ({glb} bytes)")
    code, err = run(cli, "Shake the bottle.", "--frames", "320", "--overlap", "150", "--out", os.path.join(work, "bad.glb"))
    check(code == 2 and "--overlap must be 1 … 149" in err, f"an overlap of a whole window is refused (exit {code})")


CASES = {"object_path": object_path, "continue": continue_, "refused": refused, "then": then, "long": long}


if __name__ == "__main__":
    sys.exit(run_case(CASES, *sys.argv[1:]))
