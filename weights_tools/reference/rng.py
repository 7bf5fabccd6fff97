"""The seeded generator of include/text2hoi/rng.hpp, reproduced exactly with numpy.

Every random draw of the pipeline (length latent, contact latent, x_T, per-step noise)
comes from here in the PyTorch reference, so C++ and Python can be compared end to end
on the same noise. See rng.hpp for the definition; the two must change together.
"""
import numpy as np

LENGTH_LATENT = 1
CONTACT_LATENT = 2
INITIAL_MOTION = 3
STEP_NOISE = 4
SURFACE_POINTS = 5
VERB_MOTION = 6
IMPUTATION = 7

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)


def splitmix64(z):
    z = np.asarray(z, dtype=np.uint64)
    with np.errstate(over="ignore"):
        z = z + _GOLDEN
        z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
        z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return z ^ (z >> np.uint64(31))


def bits(seed, stream, index):
    key = splitmix64(np.uint64(seed) ^ splitmix64(np.uint64(stream)))
    with np.errstate(over="ignore"):
        return splitmix64(key + np.asarray(index, dtype=np.uint64) * _GOLDEN)


def uniform(seed, stream, index):
    return ((bits(seed, stream, index) >> np.uint64(11)).astype(np.float64) + 0.5) * 2.0 ** -53


def normal(seed, stream, first, count):
    """float32 array of standard normals number first .. first+count-1 of the stream."""
    n = np.arange(first, first + count, dtype=np.uint64)
    pair = n // np.uint64(2)
    r = np.sqrt(-2.0 * np.log(uniform(seed, stream, pair * np.uint64(2))))
    angle = 2.0 * np.pi * uniform(seed, stream, pair * np.uint64(2) + np.uint64(1))
    z = np.where(n % np.uint64(2) == 0, r * np.cos(angle), r * np.sin(angle))
    return z.astype(np.float32)
