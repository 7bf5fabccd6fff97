"""The plausibility evaluation's own prompts: paraphrases the generator never writes.

    for p in PROMPTS: p.text, p.verb, p.hand_type, p.object      # object: a catalogue name
    for f in FOREIGN: f.mesh, f.text, f.verb, f.hand_type        # mesh: a foreign_meshes.build() name
    CI_PROMPTS, CI_FOREIGN                                       # the --subset ci runs (indices)

Every verb of synth/interactions.py with each hand type it allows (pass: both hands only),
three prompts a verb; objects that afford the verb (synth/objects.py CATALOGUE[c].verbs:
pour and drink containers, open the articulated "lidded box" only), named by one of the
catalogue's names or synonyms. None is a rendering of synth/text.py's templates: the verb
phrases and the sentence frames are ours (tests/test_plausibility.py checks it). The
expected hand type of a pass is "both".
"""

import collections

__all__ = ["Prompt", "Foreign", "PROMPTS", "FOREIGN", "CI_PROMPTS", "CI_FOREIGN"]

Prompt = collections.namedtuple("Prompt", "text verb hand_type object")
Foreign = collections.namedtuple("Foreign", "mesh text verb hand_type")

PROMPTS = (
    Prompt("Grab hold of the mug in your right hand and lift it off the table.", "pick_up", "right", "mug"),
    Prompt("Use your left hand to take the hammer up from the table.", "pick_up", "left", "hammer"),
    Prompt("Hold the ball between both hands and bring it up off the table.", "pick_up", "both", "ball"),
    Prompt("Lower the bottle in your right hand until it stands on the table again.", "put_down", "right", "bottle"),
    Prompt("Let the phone in your left hand come down to rest on the table.", "put_down", "left", "phone"),
    Prompt("Bring the box held in both hands back down onto the table.", "put_down", "both", "box"),
    Prompt("Give the ball from your left hand to your right hand.", "pass", "both", "ball"),
    Prompt("Hand the mug across from your right hand into your left hand.", "pass", "both", "mug"),
    Prompt("Shift the can over from one hand into the other one.", "pass", "both", "can"),
    Prompt("Tip the bottle over with the left hand as if pouring water out.", "pour", "left", "bottle"),
    Prompt("Tilt the mug in your right hand until the coffee runs out.", "pour", "right", "mug"),
    Prompt("Hold the bowl in both hands and tip its contents into the sink.", "pour", "both", "bowl"),
    Prompt("Hold the box in both hands and shake it hard.", "shake", "both", "box"),
    Prompt("Rattle the can back and forth in your right hand.", "shake", "right", "can"),
    Prompt("Wave the cylinder up and down quickly in your left hand.", "shake", "left", "cylinder"),
    Prompt("Turn the phone over in your right hand to look at its back.", "inspect", "right", "phone"),
    Prompt("Study the knife from every angle while holding it in your left hand.", "inspect", "left", "knife"),
    Prompt("Hold the lidded box up in both hands and look it over from every side.", "inspect", "both", "lidded box"),
    Prompt("Bring the cup to your mouth with your right hand and have a drink.", "drink", "right", "mug"),
    Prompt("Take a drink of water from the bottle held in your left hand.", "drink", "left", "bottle"),
    Prompt("Hold the bowl with both hands and sip the soup from its rim.", "drink", "both", "bowl"),
    Prompt("Flip up the lid of the storage box with your right hand.", "open", "right", "lidded box"),
    Prompt("Use your left hand to swing the lidded box's lid open.", "open", "left", "lidded box"),
    Prompt("Hold the box with a lid in both hands and pull its top open.", "open", "both", "lidded box"),
    Prompt("Reach out and offer the mug to the person across the table with your right hand.", "hand_over", "right",
           "mug"),
    Prompt("Hold the hammer out towards someone in front of you with your left hand.", "hand_over", "left", "hammer"),
    Prompt("Present the bowl to a friend across the table using both hands.", "hand_over", "both", "bowl"),
)

FOREIGN = (
    Foreign("mug_cm_yup", "Grab hold of the cup in your right hand and lift it off the table.", "pick_up", "right"),
    Foreign("bottle_mm_yup", "Tip the bottle over with the left hand as if pouring water out.", "pour", "left"),
    Foreign("bar_inch_xup", "Hold the bar in both hands and shake it hard.", "shake", "both"),
    Foreign("torus_unit2", "Turn the ring over in your right hand to look at its other side.", "inspect", "right"),
    Foreign("blob_negz", "Reach out and offer the stone to someone across the table with your left hand.", "hand_over",
            "left"),
    Foreign("hammer_mm", "Use your right hand to take the hammer up from the table.", "pick_up", "right"),
)

# --subset ci: one prompt each of six verbs, and one foreign mesh (raw and placed).
CI_PROMPTS = (0, 3, 6, 9, 12, 21)
CI_FOREIGN = (0,)
