#pragma once

#include <cstdint>
#include <vector>

#include "mocap/geometry.hpp"

namespace mocap {

/// All pairwise distances of one frame's points, arranged for range queries: a full matrix for
/// O(1) look-ups and the pairs bucketed by length (counting sort, linear in the number of pairs).
/// Buffers are kept between frames: after the first frames, build() does not allocate.
class DistanceTable {
 public:
  struct Pair {
    float length;
    std::uint16_t i, j;  ///< i < j
  };

  /// Pairs longer than `max_length_mm` are kept in the matrix but not in the range index.
  void build(const Vec3* points, std::size_t count, double max_length_mm);

  std::size_t size() const { return count_; }
  /// Pairs up to this length are in the range index.
  double max_length() const { return max_length_; }
  float at(std::size_t i, std::size_t j) const { return matrix_[i * count_ + j]; }
  const float* row(std::size_t i) const { return &matrix_[i * count_]; }

  /// Pairs whose length is in [lo, hi], as a contiguous range in no particular order within a
  /// bucket; the caller filters exactly (the bounds are widened to whole buckets).
  template <typename F>
  void for_each_in_range(double lo, double hi, F&& f) const {
    if (hi < 0 || lo > max_length_) return;
    const std::size_t b0 = bucket_of(lo < 0 ? 0 : lo), b1 = bucket_of(hi);
    for (std::size_t k = starts_[b0]; k < starts_[b1 + 1]; ++k) {
      const Pair& p = pairs_[k];
      if (p.length >= lo && p.length <= hi) f(p);
    }
  }

  static constexpr double kBucketMm = 4.0;
  /// The most points a frame may have: indices are 16 bits.
  static constexpr std::size_t kMaxPoints = 65535;

 private:
  std::size_t bucket_of(double length) const {
    const auto b = static_cast<std::size_t>(length / kBucketMm);
    return b < buckets_ ? b : buckets_ - 1;
  }

  std::size_t count_ = 0;
  std::size_t buckets_ = 0;
  double max_length_ = 0;
  std::vector<float> matrix_;
  std::vector<Pair> pairs_;
  std::vector<Pair> scratch_;
  std::vector<std::uint32_t> starts_;  ///< buckets_ + 1 offsets into pairs_
};

}  // namespace mocap
