// text2hoi/sampler.hpp — the DDPM sampler of Text2HOI: from x_T ~ N(0, I) to a motion
// x_0 with the motion denoiser, as the release's Diffusion.ddpm_loop (x0 prediction).
//
//   t2h::Result<t2h::Schedule> schedule = t2h::Schedule::load(file);   // text2hoi.diffusion.*
//   t2h::SamplerOptions options;
//   options.seed = 7;
//   options.progress = [&](int64_t done, int64_t total) { return !user_pressed_cancel; };
//   std::vector<float> motion(net.sizes().motion_size());
//   t2h::Status s = t2h::sample(net, *schedule, condition, options, motion.data());
//
// `motion` uses the denoiser's motion layout (denoiser.hpp); its invalid positions (padded
// frames, an absent hand) are 0.
//
// Schedule (release lib/networks/diffusion.py:14-31, 47-76), with the release's rounding:
//   ᾱ(u) = cos²((u + s)/(1 + s) · π/2);  β_i = min(1 − ᾱ((i+1)/T)/ᾱ(i/T), max_beta) in
//   double, then rounded to float; α = 1 − β (float); ᾱ_i = Π α (float products
//   accumulated in double and rounded per step, as PyTorch's CPU cumprod does);
//   ᾱ_prev = [1, ᾱ_0 … ᾱ_{T−2}]; σ²_i = β_i (1 − ᾱ_prev,i)/(1 − ᾱ_i) (float);
//   log σ² clipped = log([σ²_1, σ²_1, σ²_2, …, σ²_{T−1}]).
// Step t = T−1 … 0 (release :240-279), all in float:
//   x̂0 = f(x_t, t);  x_{t−1} = x̂0 · β_t √ᾱ_prev,t/(1 − ᾱ_t) + x_t · (1 − ᾱ_prev,t) √α_t/(1 − ᾱ_t)
//                             + exp(½ log σ²_t) · ε_t,   with ε_0 = 0.
// No clamping of x̂0. Classifier-free guidance happens inside f (DenoiserCondition::guidance).
// Known values (SamplerOptions::imputation: an object path, keyframes, a continuation's first
// frames) are imputed around these steps as imputation.hpp describes.
//
// Fewer steps (SamplerOptions::steps = K, 2 ≤ K < T; 0 = all T):
//   the steps kept are t_k = round(k (T − 1)/(K − 1)), k = 0 … K−1 (improved-diffusion's
//   space_timesteps: evenly spaced, first and last kept); the denoiser still sees t_k.
//   Respaced DDPM (method ddpm) is the same process on those steps: ᾱ'_k = ᾱ_{t_k},
//   ᾱ'_prev,k = ᾱ_{t_{k−1}} (1 for k = 0), β'_k = 1 − ᾱ'_k/ᾱ'_prev,k, then the update and
//   clipped variance above with the primed values.
//   DDIM (method ddim, Song et al. 2021, with x0 prediction): ε̂ = (x_t − √ᾱ x̂0)/√(1 − ᾱ),
//   σ = η √((1 − ᾱ_prev)/(1 − ᾱ)) √(1 − ᾱ/ᾱ_prev),
//   x_prev = √ᾱ_prev x̂0 + √(1 − ᾱ_prev − σ²) ε̂ + σ ε   (ε drawn only when σ > 0).
//   ε of step k is drawn as ε_{t_k} above (same numbers, same indices), so K = T with
//   method ddpm is exactly the release's loop.
//
// Random numbers (rng.hpp; weights_tools/reference/rng.py replays them). With
// N = motion_size() and `offset` an element's index in the motion layout:
//   x_T[offset] = normal number `offset` of RngStream::initial_motion
//   ε_t[offset] = normal number `t · N + offset` of RngStream::step_noise   (t ≥ 1)
// Only valid elements are drawn, but each keeps its own index, so a value never depends
// on the motion length or the hands present.
//
// Metadata (text2hoi.<prefix>.*, prefix "diffusion"): steps (u32, T), schedule (string,
// "cosine"; the release's other option, "linear", is not supported), cosine_s (f64, s),
// max_beta (f64).
//
// A default-constructed SamplerOptions means the release's full DDPM loop.
#pragma once

#include <cmath>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "denoiser.hpp"
#include "imputation.hpp"
#include "rng.hpp"
#include "status.hpp"
#include "weights.hpp"

namespace t2h {

class Schedule {
 public:
  static Result<Schedule> cosine(int64_t steps, double s = 0.008, double max_beta = 0.999);
  static Result<Schedule> load(const WeightFile& file, const std::string& prefix = "diffusion");
  // The process on `count` evenly spaced steps of this one (see the top of this header);
  // count = steps() gives this schedule back.
  Result<Schedule> respaced(int64_t count) const;

  // The coefficients of step t: x_{t−1} = coef_x0 · x̂0 + coef_xt · x_t + sigma · ε.
  struct Step {
    float coef_x0, coef_xt, sigma;
  };
  Step step(int64_t t) const {
    T2H_ASSERT(t >= 0 && t < steps());
    const size_t i = static_cast<size_t>(t);
    const float one_minus_bar = 1.f - alpha_bars_[i];
    return Step{betas_[i] * std::sqrt(alpha_bars_prev_[i]) / one_minus_bar,
                (1.f - alpha_bars_prev_[i]) * std::sqrt(alphas_[i]) / one_minus_bar, std::exp(0.5f * log_variance_[i])};
  }

  int64_t steps() const { return static_cast<int64_t>(betas_.size()); }
  // The denoiser's timestep of step i (i itself unless respaced).
  int64_t timestep(int64_t i) const { return timesteps_.empty() ? i : timesteps_[static_cast<size_t>(i)]; }
  const std::vector<float>& betas() const { return betas_; }
  const std::vector<float>& alphas() const { return alphas_; }
  const std::vector<float>& alpha_bars() const { return alpha_bars_; }
  const std::vector<float>& alpha_bars_prev() const { return alpha_bars_prev_; }
  const std::vector<float>& posterior_variance() const { return variance_; }
  const std::vector<float>& posterior_log_variance_clipped() const { return log_variance_; }

 private:
  // Fills α, ᾱ_prev, σ² and the clipped log σ² from β_ and ᾱ_.
  Status finish();

  std::vector<float> betas_, alphas_, alpha_bars_, alpha_bars_prev_, variance_, log_variance_;
  std::vector<int64_t> timesteps_;  // empty: step i is timestep i
};

enum class SamplerMethod { ddpm, ddim };

struct SamplerOptions {
  uint64_t seed = 0;
  // Steps to run: 0 = every step of the schedule (the release); else 2 … T, evenly spaced.
  int64_t steps = 0;
  SamplerMethod method = SamplerMethod::ddpm;
  float ddim_eta = 0.f;  // DDIM's η in [0, 1]: 0 deterministic, 1 as much noise as DDPM
  // Known values of the motion (imputation.hpp); empty = none.
  Imputation imputation;
  // Called after every step with (steps done, total steps); returning false stops the
  // loop, and sample() returns StatusCode::cancelled.
  std::function<bool(int64_t done, int64_t total)> progress;
};

// Runs the sampling loop (options: all steps of `schedule` or fewer, DDPM or DDIM) and
// writes x_0 to motion[net.sizes().motion_size()].
// On failure `motion` is left unchanged.
inline Status sample(const Denoiser& net, const Schedule& schedule, const DenoiserCondition& condition, const SamplerOptions& options,
              float* motion);

// ----------------------------------------------------------------------------------
// Implementation
// ----------------------------------------------------------------------------------

inline Result<Schedule> Schedule::cosine(int64_t steps, double s, double max_beta) {
  // Two steps at least: the clipped log variance borrows σ²_1.
  if (steps < 2) return Status(StatusCode::invalid_argument, "diffusion schedule: " + std::to_string(steps) + " steps, at least 2 are needed");
  if (!(s >= 0 && std::isfinite(s))) return Status(StatusCode::invalid_argument, "diffusion schedule: cosine offset s = " + std::to_string(s) + " must be >= 0");
  if (!(max_beta > 0 && max_beta <= 1)) return Status(StatusCode::invalid_argument, "diffusion schedule: max_beta = " + std::to_string(max_beta) + " must be in (0, 1]");
  constexpr double pi = 3.14159265358979323846;
  auto bar = [&](double u) {
    const double c = std::cos((u + s) / (1 + s) * pi / 2);  // the release's order of operations
    return c * c;
  };
  Schedule out;
  const size_t n = static_cast<size_t>(steps);
  out.betas_.resize(n);
  out.alpha_bars_.resize(n);
  double product = 1;
  for (size_t i = 0; i < n; ++i) {
    const double b = 1 - bar(double(i + 1) / double(steps)) / bar(double(i) / double(steps));
    out.betas_[i] = static_cast<float>(std::min(b, max_beta));
    product *= 1.f - out.betas_[i];
    out.alpha_bars_[i] = static_cast<float>(product);
  }
  if (Status st = out.finish(); !st) return st;
  return out;
}

inline Status Schedule::finish() {
  const size_t n = betas_.size();
  alphas_.resize(n);
  alpha_bars_prev_.resize(n);
  variance_.resize(n);
  log_variance_.resize(n);
  for (size_t i = 0; i < n; ++i) {
    alphas_[i] = 1.f - betas_[i];
    alpha_bars_prev_[i] = i == 0 ? 1.f : alpha_bars_[i - 1];
    variance_[i] = betas_[i] * (1.f - alpha_bars_prev_[i]) / (1.f - alpha_bars_[i]);
    if (!(alpha_bars_[i] < 1.f) || !std::isfinite(variance_[i]))
      return Status(StatusCode::invalid_argument, "diffusion schedule: step " + std::to_string(i) + " of " + std::to_string(n) +
                                                      " has no noise in float32 (too many steps)");
  }
  for (size_t i = 0; i < n; ++i) log_variance_[i] = std::log(variance_[i == 0 ? 1 : i]);
  return ok_status();
}

inline Result<Schedule> Schedule::respaced(int64_t count) const {
  const int64_t total = steps();
  if (count == total && timesteps_.empty()) return *this;
  if (!timesteps_.empty()) return Status(StatusCode::invalid_argument, "diffusion schedule: respacing a respaced schedule is not supported");
  if (count < 2 || count > total)
    return Status(StatusCode::invalid_argument, "sampler: " + std::to_string(count) + " steps requested; the schedule allows 2 to " +
                                                    std::to_string(total) + " (or 0 for all)");
  Schedule out;
  out.timesteps_.resize(static_cast<size_t>(count));
  out.betas_.resize(static_cast<size_t>(count));
  out.alpha_bars_.resize(static_cast<size_t>(count));
  const double stride = double(total - 1) / double(count - 1);
  float previous = 1.f;
  for (int64_t k = 0; k < count; ++k) {
    const size_t i = static_cast<size_t>(k);
    out.timesteps_[i] = static_cast<int64_t>(std::llround(double(k) * stride));
    out.alpha_bars_[i] = alpha_bars_[static_cast<size_t>(out.timesteps_[i])];
    out.betas_[i] = static_cast<float>(1.0 - double(out.alpha_bars_[i]) / double(previous));
    previous = out.alpha_bars_[i];
  }
  if (Status st = out.finish(); !st) return st;
  return out;
}

inline Result<Schedule> Schedule::load(const WeightFile& file, const std::string& prefix) {
  StageLoader in(file, prefix);
  const std::string key = "text2hoi." + prefix + ".";
  const int64_t steps = in.positive_int(key + "steps");
  const double s = in.number(key + "cosine_s");
  const double max_beta = in.number(key + "max_beta");
  if (!in.ok()) return in.status();
  Result<std::string> name = file.get_string(key + "schedule");
  if (!name) return name.status().with_context("loading " + prefix);
  if (*name != "cosine")
    return Status(StatusCode::unsupported, "loading " + prefix + ": diffusion schedule '" + *name + "' is not supported (only 'cosine')");
  Result<Schedule> out = cosine(steps, s, max_beta);
  if (!out) return out.status().with_context("loading " + prefix);
  return out;
}

inline Status sample(const Denoiser& net, const Schedule& base, const DenoiserCondition& condition, const SamplerOptions& options,
                     float* motion) {
  const DenoiserSizes& z = net.sizes();
  if (base.steps() > z.pe_rows)
    return Status(StatusCode::invalid_argument, "sampler: the schedule has " + std::to_string(base.steps()) +
                                                    " steps but the denoiser's timestep table only " + std::to_string(z.pe_rows) + " rows");
  if (options.steps < 0) return Status(StatusCode::invalid_argument, "sampler: steps = " + std::to_string(options.steps) + " is negative");
  if (options.method != SamplerMethod::ddpm && options.method != SamplerMethod::ddim)
    return Status(StatusCode::invalid_argument, "sampler: method " + std::to_string(int(options.method)) + " is neither ddpm nor ddim");
  if (!(options.ddim_eta >= 0.f && options.ddim_eta <= 1.f))
    return Status(StatusCode::invalid_argument, "sampler: DDIM eta = " + std::to_string(options.ddim_eta) + " must be in [0, 1]");
  Result<Schedule> respaced = base.respaced(options.steps == 0 ? base.steps() : options.steps);
  if (!respaced) return respaced.status();
  const Schedule& schedule = *respaced;
  const int64_t steps = schedule.steps();
  DenoiserWorkspace ws;
  if (Status s = net.prepare(condition, ws); !s) return s;

  // The valid elements: one contiguous run per present agent.
  struct Run {
    int64_t begin, count;
  };
  std::vector<Run> runs;
  const int64_t frames = condition.frames;
  if (condition.left_hand) runs.push_back({0, frames * z.hand_features});
  if (condition.right_hand) runs.push_back({z.right_offset(), frames * z.hand_features});
  runs.push_back({z.object_offset(), frames * z.object_features});

  Result<detail::ImputationRun> known = detail::ImputationRun::prepare(options.imputation, z, frames, condition.left_hand, condition.right_hand);
  if (!known) return known.status();
  const int passes = known->passes();

  const uint64_t size = static_cast<uint64_t>(z.motion_size());
  FloatBuffer x(size, 0.f), x0(size), noise(size);
  const Rng rng(options.seed);
  for (const Run& r : runs) rng.normal(RngStream::initial_motion, uint64_t(r.begin), x.data() + r.begin, uint64_t(r.count));

  for (int64_t k = steps - 1; k >= 0; --k) {
    const int64_t t = schedule.timestep(k);
    const size_t i = static_cast<size_t>(k);
    const float bar = schedule.alpha_bars()[i], prev = schedule.alpha_bars_prev()[i];
    // x_prev = a · x̂0 + b · x_t + sigma · ε (DDPM's posterior, or DDIM's update written the same way).
    float a, b, sigma;
    if (options.method == SamplerMethod::ddpm) {
      const Schedule::Step c = schedule.step(k);
      a = c.coef_x0, b = c.coef_xt, sigma = k > 0 ? c.sigma : 0.f;
    } else {
      sigma = options.ddim_eta * std::sqrt((1.f - prev) / (1.f - bar)) * std::sqrt(1.f - bar / prev);
      const float direction = std::sqrt(std::max(0.f, 1.f - prev - sigma * sigma)) / std::sqrt(1.f - bar);
      a = std::sqrt(prev) - direction * std::sqrt(bar);
      b = direction;
    }
    for (int pass = 0; pass < passes; ++pass) {
      if (known->active()) known->replace_known(x.data(), bar, rng, t, pass);
      if (Status s = net.denoise(x.data(), t, ws, x0.data()); !s) return s;
      for (const Run& r : runs) {
        float* xr = x.data() + r.begin;
        const float* pr = x0.data() + r.begin;
        if (sigma > 0.f) {
          float* e = noise.data() + r.begin;
          if (pass == 0)
            rng.normal(RngStream::step_noise, uint64_t(t) * size + uint64_t(r.begin), e, uint64_t(r.count));
          else
            rng.normal(RngStream::imputation, known->noise_index(t, pass, 1) + uint64_t(r.begin), e, uint64_t(r.count));
          for (int64_t j = 0; j < r.count; ++j) {
            const float mean = pr[j] * a + xr[j] * b;
            xr[j] = mean + sigma * e[j];
          }
        } else {
          for (int64_t j = 0; j < r.count; ++j) xr[j] = pr[j] * a + xr[j] * b;
        }
      }
      if (pass + 1 < passes) known->renoise(x.data(), bar / prev, rng, t, pass);
    }
    if (options.progress && !options.progress(steps - k, steps))
      return Status(StatusCode::cancelled, "sampler: cancelled by the progress callback after step " + std::to_string(steps - k) + " of " +
                                               std::to_string(steps));
  }
  if (known->active()) known->finish(x.data());
  std::copy(x.begin(), x.end(), motion);
  return ok_status();
}

}  // namespace t2h
