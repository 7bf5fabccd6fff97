"""A generation's GLB imported into Blender, headless, the way a user imports it (issue #37).

    /usr/bin/python3 tests/blender_import.py BLENDER OUT.glb OUT.json WORK_DIR

Runs `BLENDER -b --factory-startup --python tests/blender_import.py -- OUT.glb FACTS.json`:
inside Blender this file imports the GLB with import_shading='SMOOTH' (Debian 12's Blender
3.4 with Debian's numpy 1.24 fails the default 'NORMALS': numpy has no np.bool) and writes
what it sees. Outside, those facts are checked against the CLI's JSON of the same
generation: both hands and the object are there, the hands animated by shape keys (one a
frame after the first), the object by its node, over the generation's length at its fps;
the object has the contact map as vertex colours; on the first, a middle and the last
frame the object's node sits at the JSON's translation and each hand's mesh around its
joints (Blender's +Z up is the model's: the importer turns glTF's +Y up back).
"""

import json
import os
import subprocess
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))  # also inside Blender, which runs this file too
from checks import Checks  # noqa: E402


def inside_blender(glb, facts_path, probe, fps):
    """Imports the GLB and writes what Blender sees; `probe`: generation frames to pose."""
    import bpy  # only inside Blender
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.import_scene.gltf(filepath=glb, import_shading='SMOOTH')
    scene = bpy.context.scene
    facts = {"scene_fps": scene.render.fps / scene.render.fps_base, "objects": {}}
    for o in bpy.data.objects:
        mesh = o.data if o.type == 'MESH' else None
        keys = mesh.shape_keys if mesh is not None else None
        action = o.animation_data.action if o.animation_data and o.animation_data.action else None
        key_action = keys.animation_data.action if keys is not None and keys.animation_data and keys.animation_data.action else None
        colours = []
        if mesh is not None and len(mesh.color_attributes):
            attribute = mesh.color_attributes[0]
            colours = [tuple(round(c, 3) for c in d.color[:3]) for d in attribute.data]
        facts["objects"][o.name] = {
            "type": o.type,
            "vertices": len(mesh.vertices) if mesh is not None else 0,
            "shape_keys": len(keys.key_blocks) if keys is not None else 0,
            "node_animation": list(action.frame_range) if action else None,
            "shape_key_animation": list(key_action.frame_range) if key_action else None,
            "distinct_colours": len(set(colours)),
        }
    facts["poses"] = pose_facts([round(f / fps * facts["scene_fps"]) for f in probe])
    with open(facts_path, "w") as f:
        json.dump(facts, f)


def pose_facts(frames_wanted):
    """Each object's world translation and its evaluated mesh's mean vertex at Blender
    frames `frames_wanted` (generation frame f at time f / fps)."""
    import bpy
    scene = bpy.context.scene
    out = {}
    for frame in frames_wanted:
        scene.frame_set(int(frame))
        graph = bpy.context.evaluated_depsgraph_get()
        for o in bpy.data.objects:
            if o.type != 'MESH':
                continue
            evaluated = o.evaluated_get(graph)
            mesh = evaluated.to_mesh()
            n = len(mesh.vertices)
            mean = [sum(v.co[i] for v in mesh.vertices) / n for i in range(3)]
            world = evaluated.matrix_world
            centre = world @ type(world.translation)(mean)
            out.setdefault(str(frame), {})[o.name] = {"translation": list(world.translation), "centre": list(centre)}
            evaluated.to_mesh_clear()
    return out


def distance(a, b):
    return sum((x - y) ** 2 for x, y in zip(a, b)) ** 0.5


def outside(blender, glb, generation_json, work):
    os.makedirs(work, exist_ok=True)
    facts_path = os.path.join(work, "facts.json")
    g = json.load(open(generation_json))
    frames, fps = g["frames"], g["fps"]
    # Generation frames whose time falls on a whole Blender frame at 24 fps (every 5th at 30).
    probe = [0, (frames // 2) // 5 * 5, (frames - 1) // 5 * 5]
    p = subprocess.run([blender, "-b", "--factory-startup", "--python", os.path.abspath(__file__), "--", glb, facts_path,
                        json.dumps(probe), str(fps)], capture_output=True, text=True, timeout=300)
    check = Checks()
    check(p.returncode == 0 and os.path.exists(facts_path), f"Blender imported the GLB (exit {p.returncode})")
    if p.returncode != 0 or not os.path.exists(facts_path):
        print(p.stdout[-2000:], p.stderr[-2000:])
        return check
    facts = json.load(open(facts_path))
    objects, scene_fps = facts["objects"], facts["scene_fps"]
    hands = [side for side in ("left", "right") if g[side].get("params")]
    want = {f"{side}_hand" for side in hands} | {"object"}
    check(want <= set(objects), f"objects {sorted(objects)} hold {sorted(want)}")
    end = (frames - 1) / fps * scene_fps  # the last frame's time in Blender frames
    for side in hands:
        o = objects.get(f"{side}_hand", {})
        check(o.get("shape_keys") == frames, f"{side} hand: {o.get('shape_keys')} shape keys (the basis and one a frame after it: {frames})")
        r = o.get("shape_key_animation") or [None, None]
        check(r[0] == 0 and r[1] is not None and abs(r[1] - end) < 0.01, f"{side} hand: shape keys animated over frames {r} (0 … {end:.2f})")
    o = objects.get("object", {})
    r = o.get("node_animation") or [None, None]
    check(r[0] == 0 and r[1] is not None and abs(r[1] - end) < 0.01, f"object: node animated over frames {r} (0 … {end:.2f})")
    check(o.get("distinct_colours", 0) > 1, f"object: the contact map as vertex colours ({o.get('distinct_colours', 0)} distinct)")
    for f in probe:
        pose = facts["poses"].get(str(round(f / fps * scene_fps)), {})
        at = pose.get("object", {}).get("translation")
        want_at = g["object"]["params"][f][:3]
        check(at is not None and distance(at, want_at) < 0.002, f"frame {f}: the object at {want_at} (Blender: {at})")
        for side in hands:
            joints = g[side]["joints"][f]
            mean = [sum(j[i] for j in joints) / len(joints) for i in range(3)]
            centre = pose.get(f"{side}_hand", {}).get("centre")
            check(centre is not None and distance(centre, mean) < 0.04,
                  f"frame {f}: the {side} hand's mesh around its joints ({distance(centre, mean) * 100 if centre else float('nan'):.1f} cm)")
    return check


if __name__ == "__main__":
    if "--" in sys.argv:  # inside Blender
        glb, facts_path, probe, fps = sys.argv[sys.argv.index("--") + 1:]
        inside_blender(glb, facts_path, json.loads(probe), float(fps))
    else:
        result = outside(*sys.argv[1:])
        print(f"{result.passed} passed, {result.failed} failed")
        sys.exit(1 if result.failed else 0)
