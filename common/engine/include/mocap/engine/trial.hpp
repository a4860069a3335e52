#pragma once

#include <cstddef>
#include <optional>
#include <string>
#include <vector>

#include "mocap/engine/geometry.hpp"

namespace mocap {

/// A labeled recording: for every frame, the position of every named marker in millimetres.
/// A sample that the camera system did not see is NaN in all three coordinates.
struct Trial {
  std::vector<std::string> labels;
  double rate_hz = 100.0;
  /// Frame number of the first stored frame as the file counts it (TRC Frame#, C3D first_frame).
  long first_frame = 1;
  /// frame_count() * labels.size() samples, frame-major.
  std::vector<Vec3> samples;

  std::size_t marker_count() const { return labels.size(); }
  std::size_t frame_count() const { return labels.empty() ? 0 : samples.size() / labels.size(); }
  const Vec3& at(std::size_t frame, std::size_t marker) const {
    return samples[frame * labels.size() + marker];
  }
  Vec3& at(std::size_t frame, std::size_t marker) {
    return samples[frame * labels.size() + marker];
  }
  bool seen(std::size_t frame, std::size_t marker) const { return is_finite(at(frame, marker)); }
  /// Index of a label, if present.
  std::optional<std::size_t> find(const std::string& label) const;
};

/// Inclusive frame range A:B counted from 0, as written on the command line.
struct FrameRange {
  std::size_t first = 0;
  std::size_t last = static_cast<std::size_t>(-1);  ///< inclusive; clamped to the trial
};

/// Parses "A:B", "A:" or ":B". Throws UsageError naming the text.
FrameRange parse_frame_range(const std::string& text);

/// "FILE@A:B" or "FILE": the path and the range (whole file when absent).
struct TrialSpec {
  std::string path;
  FrameRange range;
};
TrialSpec parse_trial_spec(const std::string& text);

/// Copy of frames [range.first, range.last] (clamped). Throws Error if the range is empty.
Trial slice(const Trial& trial, const FrameRange& range);

/// The trial at another frame rate, over the same span of time: frame k is at k / rate_hz
/// seconds from the first, each marker linearly interpolated between the two frames around it,
/// and a gap (NaN) where either of them is a gap. Throws Error for a rate that is not finite
/// and positive, or a trial without frames.
Trial resample(const Trial& trial, double rate_hz);

}  // namespace mocap
