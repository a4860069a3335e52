#pragma once

#include <cstdint>
#include <vector>

#include "mocap/engine/geometry.hpp"

namespace mocap {

enum class MarkerStatus : std::uint8_t { missing = 0, observed = 1, estimated = 2 };

const char* to_string(MarkerStatus status);

/// What placed a marker label. For an observed or estimated marker, the evidence it rests on:
/// `fit`, the part's rigid fit on 3 or more seen markers; `links`, the link ranges to the
/// neighbouring parts' labeled markers (loose groups); `hint`, the previous frames' pose of a
/// part seen on fewer than 3 markers. For a missing marker: `ambiguous` when it was left
/// unlabeled rather than guessed: a point was its best reading but another reading gave that
/// point a different label almost as well, or its part was withdrawn (its labels out of reach of
/// another part of its subject, or its subject undecided between two that wear the same
/// markers; see select()); else `none`.
enum class MarkerSource : std::uint8_t { none = 0, fit = 1, links = 2, hint = 3, ambiguous = 4 };

const char* to_string(MarkerSource source);

/// One model marker in one frame.
struct MarkerLabel {
  Vec3 position = nan_vec();  ///< the observed point or the estimate; NaN when missing
  MarkerStatus status = MarkerStatus::missing;
  int point = -1;             ///< index of the input point, -1 unless observed
  Vec3 velocity = nan_vec();  ///< change of position since the previous frame, mm per frame
  MarkerSource source = MarkerSource::none;
  /// 0..1, how far the label can be trusted (see docs/method.md, "Confidence"): for an
  /// observed marker that the point is this marker; for an estimate that it is within a few
  /// centimetres. 0 when missing.
  float confidence = 0;
  /// A missing marker's estimate that was not published because it was likely off by more
  /// than 50 mm (NaN otherwise); the next frame measures the marker's velocity from it.
  Vec3 withheld = nan_vec();
};

/// Where a part was placed in one frame.
struct PartPlacement {
  bool found = false;
  bool from_hint = false;  ///< kept from the previous frame because fewer than 3 markers were seen
  Pose pose;               ///< template frame to capture frame
  double residual_mm = 0;
  int observed = 0;
  int hint_age = 0;  ///< frames since the part was last fitted on 3 or more markers
};

/// Time spent in each stage of one frame, microseconds.
struct StageTimes {
  double table_us = 0, search_us = 0, select_us = 0;
};

/// The labeled frame: every model marker, the input points left unlabeled, every part.
struct Labeling {
  std::vector<MarkerLabel> markers;  ///< one per model marker
  std::vector<int> unlabeled;        ///< input point indices that got no label
  std::vector<PartPlacement> parts;  ///< one per model part
  StageTimes times;
  std::size_t select_nodes = 0;  ///< branch-and-bound nodes visited, for diagnostics

  void reset(std::size_t markers, std::size_t parts);
  /// Reports every label whose confidence is below `min_confidence` as missing (its point, if
  /// any, joins `unlabeled`; its confidence and source stay, to say why). For consumers: the
  /// engine itself never drops labels this way.
  void keep_confident(float min_confidence);
};

}  // namespace mocap
