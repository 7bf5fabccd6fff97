// text2hoi/rng.hpp — the one seeded source of every random draw.
//
//   t2h::Rng rng(seed);
//   rng.normal(t2h::RngStream::initial_motion, 0, x_T.data(), x_T.size());
//
// Counter-based, so any draw can be recomputed on its own and the Python reference
// (weights_tools/reference/rng.py) reproduces it exactly:
//
//   splitmix64(z):  z += 0x9E3779B97F4A7C15
//                   z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9
//                   z = (z ^ (z >> 27)) * 0x94D049BB133111EB
//                   return z ^ (z >> 31)                      (all mod 2^64)
//   key(stream)   = splitmix64(seed ^ splitmix64(stream))
//   bits(stream, i) = splitmix64(key(stream) + i · 0x9E3779B97F4A7C15)
//   uniform(i)    = ((bits >> 11) + 0.5) · 2^-53             in (0, 1), never 0 or 1
//   normal pair k = Box–Muller of u1 = uniform(2k), u2 = uniform(2k+1), in double:
//                   r = sqrt(−2 ln u1); z[2k] = r cos(2π u2); z[2k+1] = r sin(2π u2)
//                   then rounded to float32.
//
// The first draw of a fill is element `first` of the stream, so a stream is one long
// sequence that callers slice (e.g. the noise of diffusion step t starts at t · size).
// Streams are named by RngStream below; the pipeline documents which slice each uses.
// Results are identical on every platform whose libm rounds log/cos/sin in double to
// within an ulp, since the float32 rounding absorbs such differences.
#pragma once

#include <cmath>
#include <cstdint>

namespace t2h {

enum class RngStream : uint64_t {
  length_latent = 1,   // z of the motion-length CVAE
  contact_latent = 2,  // z of the contact CVAE
  initial_motion = 3,  // x_T of the diffusion sampler
  step_noise = 4,      // ε of every sampler step
  surface_points = 5,  // extra object points sampled on a mesh with too few vertices
  verb_motion = 6,     // the parameters of a verb's object motion (verb.hpp; not the release's)
  imputation = 7,      // the noise of known values in the sampler (imputation.hpp; not the release's)
};

class Rng {
 public:
  explicit Rng(uint64_t seed) : seed_(seed) {}

  static uint64_t splitmix64(uint64_t z) {
    z += 0x9E3779B97F4A7C15ull;
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
  }

  uint64_t bits(RngStream stream, uint64_t index) const {
    const uint64_t key = splitmix64(seed_ ^ splitmix64(static_cast<uint64_t>(stream)));
    return splitmix64(key + index * 0x9E3779B97F4A7C15ull);
  }

  double uniform(RngStream stream, uint64_t index) const {
    return (double(bits(stream, index) >> 11) + 0.5) * 0x1p-53;
  }

  // out[k] = standard normal number `first + k` of the stream.
  void normal(RngStream stream, uint64_t first, float* out, uint64_t count) const {
    constexpr double two_pi = 6.283185307179586476925286766559;
    for (uint64_t k = 0; k < count; ++k) {
      const uint64_t n = first + k;
      const uint64_t pair = n / 2;
      const double r = std::sqrt(-2.0 * std::log(uniform(stream, 2 * pair)));
      const double angle = two_pi * uniform(stream, 2 * pair + 1);
      out[k] = static_cast<float>(n % 2 == 0 ? r * std::cos(angle) : r * std::sin(angle));
    }
  }

 private:
  uint64_t seed_;
};

}  // namespace t2h
