"""Hand-overs: does a pass go the way its prompt names, and does the object change hands?

    prompts = directed_passes()                       # [(text, catalogue name, category, first hand)]
    row = read(seq, objects.make(category, size), hands, first)
    summary = summarize([row, ...])                   # {"sequences", "named_way", "handed_over"}

Per frame a hand touches the object when its nearest vertex is within TOUCH_GAP of the
surface (synth.quality.hand_object_sdf, exact there). A sequence *hands over* when the
frames that only the first hand touches and the frames that only the second touches are
each at least MIN_FRAMES, the first hand's earlier (by their median frame). It *goes the
named way* when the object's translation along x (+x is the right hand's side, the open
hand's rest pose) moves more than NAMED_WAY towards the second hand's side from the first
frame to the last. The generator's passes (synth.interactions._pass) do both: the first
hand lifts the object on its side, the second takes it mid-air and carries it about 14 cm
to its own side; ``read`` gives each timeline as a string (L, R, B: which hands touch;
. none) for the table's readers.
"""

import numpy as np

from synth import quality

__all__ = ["TOUCH_GAP", "MIN_FRAMES", "NAMED_WAY", "PASSED", "directed_passes", "read", "summarize"]

TOUCH_GAP = 0.01   # m, a hand's nearest vertex this close touches
MIN_FRAMES = 5     # frames of each hand alone that make a hand-over
NAMED_WAY = 0.05   # m along x, towards the second hand
PASSED = (("mug", "mug"), ("bottle", "bottle"), ("box", "box"), ("ball", "ball"))  # (catalogue name, category)


def directed_passes():
    """[(prompt, catalogue name, category, first hand)]: each of PASSED passed both ways."""
    return [(f"Pass the {name} from the {first} hand to the {second} hand.", name, category, first)
            for name, category in PASSED for first, second in (("left", "right"), ("right", "left"))]


def read(seq, obj, hands, first):
    """{"named_way", "handed_over", "way_m", "timeline"} of a two-hand Sequence whose pass
    starts in the ``first`` hand."""
    second = "right" if first == "left" else "left"
    touch = {side: (quality.hand_object_sdf(seq, obj, hands, side).min(1) < TOUCH_GAP
                    if side in seq.rot else np.zeros(seq.length, dtype=bool)) for side in ("left", "right")}
    alone_first = np.flatnonzero(touch[first] & ~touch[second])
    alone_second = np.flatnonzero(touch[second] & ~touch[first])
    handed_over = (len(alone_first) >= MIN_FRAMES and len(alone_second) >= MIN_FRAMES
                   and np.median(alone_first) < np.median(alone_second))
    way = float(seq.obj_t[-1, 0] - seq.obj_t[0, 0]) * (1.0 if second == "right" else -1.0)
    timeline = "".join("B" if l and r else "L" if l else "R" if r else "." for l, r in zip(touch["left"], touch["right"]))
    return {"named_way": bool(way > NAMED_WAY), "handed_over": bool(handed_over), "way_m": way, "timeline": timeline}


def summarize(rows):
    return {"sequences": len(rows), "named_way": sum(r["named_way"] for r in rows),
            "handed_over": sum(r["handed_over"] for r in rows)}
