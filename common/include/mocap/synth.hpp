#pragma once

#include <cstddef>
#include <cstdint>

#include "mocap/model.hpp"
#include "mocap/parts.hpp"
#include "mocap/trial.hpp"

namespace mocap::synth {

/// The built-in synthetic subject: 48 markers placed asymmetrically on 11 rigid parts, walking
/// along a curved path and turning, arms swinging.
struct Options {
  std::size_t frames = 600;
  double rate_hz = 120.0;
  std::uint64_t seed = 1;     ///< varies the gait phase, speed and path
  std::uint64_t subject = 1;  ///< varies body size and proportions by a few percent
  bool static_pose = false;   ///< a standing trial (small sway only), as used for calibration
};

/// Clean ground truth: every marker seen in every frame, positions in mm, Z up.
Trial generate(const Options& options);

/// The parts of the synthetic marker set (the same as models/synth48.parts.json).
PartsSpec parts();

/// The model of the built-in subject (subject 1), calibrated as a lab would: a standing trial
/// plus two seconds of walking (motion seed 1000, so never the demo's own frames).
Model model();

}  // namespace mocap::synth
