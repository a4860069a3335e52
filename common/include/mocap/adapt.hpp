#pragma once

#include <vector>

#include "mocap/labeling.hpp"
#include "mocap/model.hpp"
#include "mocap/search.hpp"

namespace mocap {

/// Run-time adaptation of the rigid parts' shapes to the subject (skin markers slide: a clavicle
/// shortens as the arm rises). Only a frame that places a part on all its markers, tightly, and
/// ahead of every other reading of those points by a wide margin is learnt from, and then only a
/// little; the adapted shape is a separate copy, kept within a bound of the calibrated one.
/// Parts of three markers stay as calibrated: any triangle near the template fits them, so no
/// marker checks the reading.
struct AdaptOptions {
  bool enabled = true;
  double rate = 0.1;    ///< share of one accepted frame in the adapted shape
  double margin = 1.0;  ///< score lead (about one marker) over any conflicting candidate
  /// Farthest an adapted distance may move from calibration, in units of its tolerance; each
  /// template marker likewise stays within this many lookup radii of its calibrated place.
  double bound = 2.0;
};

/// Learns from one labeled frame: for every part that qualifies (see AdaptOptions), moves
/// `adapted`'s template, pairwise distances and run-time shape exemplar (the first one) towards
/// what was observed, bounded around `calibrated`. `adapted` starts as a copy of `calibrated`;
/// `sets` are the candidates the frame was labeled from, by part.
/// Returns the number of parts that learnt from this frame.
int adapt_shapes(const Model& calibrated, Model& adapted, const Labeling& labeling,
                 const std::vector<const CandidateSet*>& sets, const AdaptOptions& options = {});

}  // namespace mocap
