"""Prompts for the generated interactions: templates x verb paraphrases x object names.

    text, template = prompt(rng, "pick_up", "right", "mug", split="train")
    # e.g. "Pick up the cup with your right hand." (template id 1)

Template 0 is the release's own training form, "{Action} {object} with {left hand|right
hand|both hands}." (RELEASE_NOTES.md section 10). The others paraphrase: the verb phrase
(VERB_PHRASES, with base and third-person forms), the article, the hand phrase and the
sentence frame vary. HELDOUT_TEMPLATES are never used for the training split; held-out
sequences draw from all templates. Templates 11 and 12 use "can" and "could" as verbs: with
only the others, the text encoder read the held-out "Can you ...?" as naming the object
"can" (object lookup 0.904 on the held-out split; 1.000 with them).

"pass" phrases may name the direction ("from the left hand to the right hand"); they then
need no hand phrase. ``first`` is the hand that starts with the object.
"""

import numpy as np

__all__ = ["TEMPLATES", "HELDOUT_TEMPLATES", "TRAIN_TEMPLATES", "VERB_PHRASES", "prompt", "release_prompt"]

# (base form, third person) with {o} for the object noun phrase.
VERB_PHRASES = {
    "pick_up": [("pick up {o}", "picks up {o}"), ("lift {o}", "lifts {o}"), ("grab {o}", "grabs {o}"),
                ("pick {o} up", "picks {o} up"), ("raise {o}", "raises {o}")],
    "put_down": [("put down {o}", "puts down {o}"), ("place {o} on the table", "places {o} on the table"),
                 ("set {o} down", "sets {o} down"), ("put {o} back on the table", "puts {o} back on the table")],
    "pass": [("pass {o} from the {a} hand to the {b} hand", "passes {o} from the {a} hand to the {b} hand"),
             ("move {o} from the {a} hand to the {b} hand", "moves {o} from the {a} hand to the {b} hand"),
             ("pass {o} from one hand to the other", "passes {o} from one hand to the other"),
             ("transfer {o} between hands", "transfers {o} between hands")],
    "pour": [("pour from {o}", "pours from {o}"), ("pour water out of {o}", "pours water out of {o}"),
             ("empty {o}", "empties {o}"), ("tip {o} to pour", "tips {o} to pour")],
    "shake": [("shake {o}", "shakes {o}"), ("give {o} a shake", "gives {o} a shake"), ("jiggle {o}", "jiggles {o}")],
    "inspect": [("inspect {o}", "inspects {o}"), ("rotate {o} to look at it", "rotates {o} to look at it"),
                ("examine {o}", "examines {o}"), ("turn {o} around", "turns {o} around"),
                ("look closely at {o}", "looks closely at {o}")],
    "drink": [("drink from {o}", "drinks from {o}"), ("take a sip from {o}", "takes a sip from {o}"),
              ("sip from {o}", "sips from {o}")],
    "open": [("open {o}", "opens {o}"), ("lift the lid of {o}", "lifts the lid of {o}"),
             ("open the lid of {o}", "opens the lid of {o}")],
    "hand_over": [("hand over {o}", "hands over {o}"), ("give {o} to someone", "gives {o} to someone"),
                  ("offer {o} to another person", "offers {o} to another person"),
                  ("hold out {o}", "holds out {o}")],
}
# The release's action words for template 0.
RELEASE_ACTION = {"pick_up": "Pick up", "put_down": "Put down", "pass": "Pass", "pour": "Pour", "shake": "Shake",
                  "inspect": "Inspect", "drink": "Drink from", "open": "Open", "hand_over": "Hand over"}
HAND_WORDS = {"right": "right hand", "left": "left hand", "both": "both hands"}
# Hand phrases: (after the verb, as a subject).
HAND_PHRASES = {
    "right": [("with your right hand", "the right hand"), ("with the right hand", "the right hand"),
              ("using the right hand", "the right hand")],
    "left": [("with your left hand", "the left hand"), ("with the left hand", "the left hand"),
             ("using the left hand", "the left hand")],
    "both": [("with both hands", "both hands"), ("using both hands", "both hands"), ("with two hands", "two hands")],
}

# Sentence frames (None: the release's form) and the object's article. Fields: {v} base
# verb phrase, {V} capitalised, {v3} third person, {h} hand phrase, {H} capitalised,
# {hs} hand as the subject ({HS} capitalised) with {v3s} its verb form.
TEMPLATES = (
    (None, ""),                          # 0  "Pick up mug with right hand."
    ("{V} {h}.", "the"),                 # 1  "Pick up the mug with your right hand."
    ("Using {hs}, {v}.", "the"),         # 2  "Using both hands, hand over the bottle."
    ("Please {v} {h}.", "the"),          # 3
    ("{V} {h}.", "a"),                   # 4  "Lift a cup with the left hand."
    ("A person {v3} {h}.", "the"),       # 5
    ("{HS} {v3s}.", "the"),              # 6  "The right hand picks up the mug."
    ("I want you to {v} {h}.", "the"),   # 7
    ("Someone {v3} {h}.", "a"),          # 8  held out
    ("Can you {v} {h}?", "the"),         # 9  held out
    ("{H}, {v}.", "the"),                # 10 held out: "With both hands, shake the ball."
    ("You can {v} {h}.", "the"),         # 11 "can" as a verb, so that it does not name the can
    ("Could you {v} {h}?", "the"),       # 12 a request as a question
)
HELDOUT_TEMPLATES = (8, 9, 10)
TRAIN_TEMPLATES = tuple(k for k in range(len(TEMPLATES)) if k not in HELDOUT_TEMPLATES)


def _cap(s):
    return s[:1].upper() + s[1:]


def release_prompt(verb, hand_type, name):
    return f"{RELEASE_ACTION[verb]} {name} with {HAND_WORDS[hand_type]}."


def _plural(v3):
    """'picks up the mug' -> 'pick up the mug' (for 'both hands' as the subject)."""
    word, _, rest = v3.partition(" ")
    if word.endswith("ies"):
        base = word[:-3] + "y"
    elif word.endswith(("sses", "shes", "xes", "ches")):
        base = word[:-2]
    else:
        base = word[:-1]
    return f"{base} {rest}".strip()


def render(template, verb, hand_type, name, phrase, hand_phrase, first="right"):
    """One prompt from explicit choices (see ``prompt``)."""
    frame, article = TEMPLATES[template]
    if frame is None:
        return release_prompt(verb, hand_type, name)
    other = "left" if first == "right" else "right"
    base, third = (p.format(o=f"{article} {name}", a=first, b=other) for p in phrase)
    h, hs = hand_phrase
    if not frame.startswith(("{V}", "Using", "Please", "I want", "Can you", "{H}", "You can", "Could you")):
        h = h.replace("your ", "the ")  # third person: "A person ... with the right hand"
    if "{a}" in phrase[0]:
        h = ""  # the phrase already says which hands
    text = frame.format(v=base, V=_cap(base), v3=third, h=h, H=_cap(h), hs=hs, HS=_cap(hs),
                        v3s=_plural(third) if hand_type == "both" else third)
    text = " ".join(text.split()).replace(" .", ".").replace(" ?", "?")
    return _cap(text[2:] if text.startswith(", ") else text)


def prompt(rng, verb, hand_type, name, split="train", first="right"):
    """(text, template id) drawn with ``rng``; the training split avoids HELDOUT_TEMPLATES."""
    pool = TRAIN_TEMPLATES if split == "train" else tuple(range(len(TEMPLATES)))
    template = int(pool[int(rng.integers(len(pool)))])
    phrases = VERB_PHRASES[verb]
    phrase = phrases[int(rng.integers(len(phrases)))]
    hands = HAND_PHRASES[hand_type]
    hand_phrase = hands[int(rng.integers(len(hands)))]
    return render(template, verb, hand_type, name, phrase, hand_phrase, first), template


def all_prompts(verb, hand_type, name, first="right"):
    """Every prompt of one (verb, hands, object name): {template id: [texts]} (for tests)."""
    out = {}
    for t in range(len(TEMPLATES)):
        out[t] = sorted({render(t, verb, hand_type, name, p, h, first)
                         for p in VERB_PHRASES[verb] for h in HAND_PHRASES[hand_type]})
    return out


if __name__ == "__main__":
    r = np.random.default_rng(0)
    for v in VERB_PHRASES:
        for ht in ("right", "left", "both"):
            for t in range(len(TEMPLATES)):
                print(t, render(t, v, ht, "mug", VERB_PHRASES[v][0], HAND_PHRASES[ht][0]))
