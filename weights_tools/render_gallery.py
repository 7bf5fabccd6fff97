"""The gallery of docs/gallery/: one generation per verb, its first, middle and last frames.

    /usr/bin/python3 weights_tools/render_gallery.py --cli build/examples/text2hoi \\
        [--weights models/text2hoi-default.t2h.gguf] [--out docs/gallery] [--steps K --sampler ddim] [--seed 0]

Each verb's prompt is the first of evaluate/plausibility_prompts.py's paraphrases of it
(none of them the generator's templates), generated once with the CLI (the README's
default: 1000 DDPM steps) and drawn by render_generation.py with a still camera: the
frames 0, L/2 and L − 1 side by side, the prompt above. Writes OUT/VERB.png and
OUT/README.md (the prompts, what the CLI chose, the command).
"""

import argparse
import json
import os
import shlex
import subprocess
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from evaluate import plausibility_prompts  # noqa: E402
from synth import interactions  # noqa: E402

TOOLS = os.path.dirname(os.path.abspath(__file__))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cli", required=True, help="the text2hoi binary")
    ap.add_argument("--weights", default=os.path.join(TOOLS, "..", "models", "text2hoi-default.t2h.gguf"))
    ap.add_argument("--out", default=os.path.join(TOOLS, "..", "docs", "gallery"))
    ap.add_argument("--steps", type=int, default=None)
    ap.add_argument("--sampler", default=None)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--size", type=int, default=256)
    args = ap.parse_args(argv)
    os.makedirs(args.out, exist_ok=True)
    options = (["--steps", str(args.steps)] if args.steps else []) + (["--sampler", args.sampler] if args.sampler else [])
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for verb in interactions.VERBS:
            prompt = next(p for p in plausibility_prompts.PROMPTS if p.verb == verb)
            json_path = os.path.join(tmp, f"{verb}.json")
            subprocess.run([args.cli, "generate", prompt.text, "--weights", args.weights, "--seed", str(args.seed), "--out",
                            os.path.join(tmp, f"{verb}.glb"), "--json", json_path, "--quiet", "--force"] + options, check=True)
            png = os.path.join(args.out, f"{verb}.png")
            subprocess.run([sys.executable, os.path.join(TOOLS, "render_generation.py"), "--weights", args.weights, "--json", json_path,
                            "--out", png, "--frames", "3", "--size", str(args.size), "--still"], check=True, stdout=subprocess.DEVNULL)
            with open(json_path) as f:
                g = json.load(f)
            rows.append((verb, prompt.text, g["hand_type"], g["object_name"], g["frames"], g["verb"]))
    command = "/usr/bin/python3 weights_tools/render_gallery.py " + " ".join(shlex.quote(a) for a in (argv or sys.argv[1:]))
    with open(os.path.join(args.out, "README.md"), "w") as f:
        f.write("# Gallery: one generation per verb\n\nThe embedded default model, seed "
                f"{args.seed}, {' '.join(options) or '1000 DDPM steps (the README default)'}; frames 0, L/2 and L − 1 "
                "with a still camera (the table is the grey plane). Made by\n\n"
                f"```sh\n{command}\n```\n\n| verb | prompt | hands, object, frames (the verb read) |\n| --- | --- | --- |\n")
        for verb, text, hand, name, frames, read in rows:
            f.write(f"| [{verb}]({verb}.png) | {text} | {hand}, {name}, {frames} ({read}) |\n")
        f.write("\n" + "\n".join(f"![{verb}]({verb}.png)" for verb, *_ in rows) + "\n")
    print(f"render_gallery: wrote {len(rows)} pictures and README.md to {args.out}")


if __name__ == "__main__":
    main()
