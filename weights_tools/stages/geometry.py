"""Exporter of a dataset's object conventions (read by ObjectConvention in
include/text2hoi/geometry.hpp). No tensors: the object geometry has no weights.

    export(writer, dataset)            # "grab" | "h2o" | "arctic" | "synth" (our generator)

Metadata:

    text2hoi.dataset.object_rotation  string  "transpose": p' = R^T p + t (GRAB, row vector
                                              times R); "direct": p' = R p + t (H2O, ARCTIC)
    text2hoi.dataset.articulated      bool    the object vector has a 10th value, the angle
                                              of the top part about (0, 0, -1) (ARCTIC; its
                                              TextHOM then has 10 object features)
    text2hoi.dataset.up_axis          string  "z" (synth only: the world's up axis)
    text2hoi.dataset.fps              f32     30 (synth only)
    text2hoi.dataset.support_height   f32     0 (synth only: the table top's height along up)
    text2hoi.dataset.mouth            [f32]   (0, -0.40, 0.44) (synth only: the person's mouth,
                                              where hold.hpp's drinking brings a cup)
    text2hoi.objects.origin           string  "base" (synth only: catalogue meshes stand with
                                              their lowest point at 0 along up, footprint
                                              centred on the origin; placement.hpp places a
                                              user's mesh so)

From the release's posing (``lib/utils/proc_output.py:54-75``, ``lib/utils/data.py:30-51``;
RELEASE_NOTES.md section 9).
"""

from synth import interactions

__all__ = ["CONVENTIONS", "export"]

# dataset -> (object_rotation, articulated); "synth" is our generator's (weights_tools/synth)
CONVENTIONS = {"grab": ("transpose", False), "h2o": ("direct", False), "arctic": ("direct", True),
               "synth": ("direct", True)}
# Facts stated only where we know them: our generator's world is z up, 30 fps.
UP_AXIS = {"synth": "z"}
FPS = {"synth": 30.0}
SUPPORT_HEIGHT = {"synth": 0.0}
OBJECT_ORIGIN = {"synth": "base"}
MOUTH = {"synth": [float(v) for v in interactions.MOUTH]}


def export(writer, dataset):
    """Add the object conventions of ``dataset`` to ``writer`` (a t2h_gguf.Writer)."""
    if dataset not in CONVENTIONS:
        raise ValueError(f"unknown dataset {dataset!r}, expected one of {', '.join(CONVENTIONS)}")
    rotation, articulated = CONVENTIONS[dataset]
    writer.add_string("text2hoi.dataset.object_rotation", rotation)
    writer.add_bool("text2hoi.dataset.articulated", articulated)
    if dataset in UP_AXIS:
        writer.add_string("text2hoi.dataset.up_axis", UP_AXIS[dataset])
    if dataset in FPS:
        writer.add_f32("text2hoi.dataset.fps", FPS[dataset])
    if dataset in SUPPORT_HEIGHT:
        writer.add_f32("text2hoi.dataset.support_height", SUPPORT_HEIGHT[dataset])
    if dataset in MOUTH:
        writer.add_array("text2hoi.dataset.mouth", MOUTH[dataset], "f32")
    if dataset in OBJECT_ORIGIN:
        writer.add_string("text2hoi.objects.origin", OBJECT_ORIGIN[dataset])
    return dict(object_rotation=rotation, articulated=articulated)
