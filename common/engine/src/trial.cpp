#include "mocap/engine/trial.hpp"

#include <algorithm>
#include <cctype>
#include <charconv>
#include <cmath>
#include <limits>

#include "mocap/base/error.hpp"

namespace mocap {

std::optional<std::size_t> Trial::find(const std::string& label) const {
  const auto it = std::find(labels.begin(), labels.end(), label);
  if (it == labels.end()) return std::nullopt;
  return static_cast<std::size_t>(it - labels.begin());
}

namespace {

/// A frame number as typed: decimal digits only, so "-1" or "1e3" are rejected rather than wrapped.
std::optional<std::size_t> parse_frame_number(const std::string& text) {
  if (text.empty() || !std::all_of(text.begin(), text.end(),
                                   [](unsigned char c) { return std::isdigit(c) != 0; })) {
    return std::nullopt;
  }
  std::size_t value = 0;
  const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), value);
  if (ec != std::errc() || end != text.data() + text.size()) return std::nullopt;
  return value;
}

std::optional<FrameRange> try_parse_frame_range(const std::string& text) {
  const auto colon = text.find(':');
  if (colon == std::string::npos) {
    const auto frame = parse_frame_number(text);
    if (!frame) return std::nullopt;
    return FrameRange{*frame, *frame};
  }
  const std::string first_text = text.substr(0, colon);
  const std::string last_text = text.substr(colon + 1);
  if (first_text.empty() && last_text.empty()) return std::nullopt;
  FrameRange range;
  if (!first_text.empty()) {
    const auto first = parse_frame_number(first_text);
    if (!first) return std::nullopt;
    range.first = *first;
  }
  if (!last_text.empty()) {
    const auto last = parse_frame_number(last_text);
    // The open end is the largest size_t, so a typed value must stay below it.
    if (!last || *last == std::numeric_limits<std::size_t>::max()) return std::nullopt;
    range.last = *last;
  }
  if (range.first > range.last) return std::nullopt;
  return range;
}

}  // namespace

FrameRange parse_frame_range(const std::string& text) {
  if (auto range = try_parse_frame_range(text)) return *range;
  throw UsageError(
      text, "bad frame range: expected A:B, A:, :B or N with frames counted from 0 and A <= B");
}

TrialSpec parse_trial_spec(const std::string& text) {
  if (text.empty()) throw UsageError("--trial", "empty trial path");
  // Only the last '@' can start a range, and only if what follows really is one: a path such as
  // "runs@lab/trial.c3d" stays whole.
  const auto at = text.rfind('@');
  if (at != std::string::npos && at > 0) {
    if (auto range = try_parse_frame_range(text.substr(at + 1))) {
      return TrialSpec{text.substr(0, at), *range};
    }
  }
  return TrialSpec{text, FrameRange{}};
}

Trial slice(const Trial& trial, const FrameRange& range) {
  const std::size_t frames = trial.frame_count();
  if (frames == 0 || range.first >= frames || range.first > range.last) {
    throw Error("frame range " + std::to_string(range.first) + ":" +
                (range.last == FrameRange{}.last ? std::string() : std::to_string(range.last)) +
                " selects no frame of a trial with " + std::to_string(frames) + " frames");
  }
  const std::size_t last = std::min(range.last, frames - 1);
  const std::size_t markers = trial.marker_count();
  Trial part;
  part.labels = trial.labels;
  part.rate_hz = trial.rate_hz;
  part.first_frame = trial.first_frame + static_cast<long>(range.first);
  const auto begin = trial.samples.begin() + static_cast<std::ptrdiff_t>(range.first * markers);
  const auto end = trial.samples.begin() + static_cast<std::ptrdiff_t>((last + 1) * markers);
  part.samples.assign(begin, end);
  return part;
}

Trial resample(const Trial& trial, double rate_hz) {
  if (!(rate_hz > 0) || !std::isfinite(rate_hz) || !(trial.rate_hz > 0)) {
    throw Error("cannot resample from " + std::to_string(trial.rate_hz) + " Hz to " +
                std::to_string(rate_hz) + " Hz");
  }
  const std::size_t frames = trial.frame_count(), markers = trial.marker_count();
  if (frames == 0) throw Error("cannot resample a trial without frames");
  // Frames whose time lies within the original span, the last one included when it falls on
  // it (to a millionth of a frame, so that 60 -> 120 -> 60 Hz keeps the frame count).
  const double span = double(frames - 1) / trial.rate_hz;
  const auto count = static_cast<std::size_t>(std::floor(span * rate_hz + 1e-6)) + 1;
  Trial out;
  out.labels = trial.labels;
  out.rate_hz = rate_hz;
  out.first_frame = 1;
  out.samples.resize(count * markers, nan_vec());
  for (std::size_t k = 0; k < count; ++k) {
    const double at = double(k) / rate_hz * trial.rate_hz;  // in original frames
    auto f = static_cast<std::size_t>(std::floor(at + 1e-6));
    if (f >= frames - 1) f = frames - 1;
    const double w = std::clamp(at - double(f), 0.0, 1.0);
    const bool exact = w < 1e-6 || f == frames - 1;
    for (std::size_t m = 0; m < markers; ++m) {
      const Vec3& a = trial.at(f, m);
      if (exact) {
        out.at(k, m) = a;
        continue;
      }
      const Vec3& b = trial.at(f + 1, m);
      if (is_finite(a) && is_finite(b)) out.at(k, m) = a + (b - a) * w;
    }
  }
  return out;
}

}  // namespace mocap
