"""Evaluation of a text2hoi weight file on the synthetic held-out split (evaluate_default.py
runs it; weights_tools/ must be on sys.path).

| module | what |
|---|---|
| ``motion`` | release vectors (dataset, CLI JSON) -> ``synth.interactions.Sequence`` |
| ``physical`` | penetration, intersection volume, contact, jerk, realism per frame |
| ``text_metrics`` | hand type, object lookup, length from the weight file's text stages |
| ``classifier`` | the GRU motion classifier; accuracy, FID, diversity, multimodality |
| ``generate`` | ``text2hoi generate`` runs for held-out items |
| ``table`` | the table's rows, targets and text |
| ``plausibility`` | what a person watching sees: support, grip, floating, verb signatures (evaluate_plausibility.py) |
| ``plausibility_prompts`` | that evaluation's own paraphrased prompts and foreign-mesh prompts |
| ``foreign_meshes`` | meshes in other units, up axes and formats, each with its placed-by-hand twin |
"""
