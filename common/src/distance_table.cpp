#include "mocap/distance_table.hpp"

#include <algorithm>
#include <cmath>

#include "mocap/error.hpp"

namespace mocap {

void DistanceTable::build(const Vec3* points, std::size_t count, double max_length_mm) {
  if (count > kMaxPoints) throw Error("a frame may hold at most 65535 points");
  count_ = count;
  max_length_ = std::max(0.0, max_length_mm);
  buckets_ = static_cast<std::size_t>(max_length_ / kBucketMm) + 1;
  matrix_.resize(count * count);
  scratch_.clear();
  for (std::size_t i = 0; i < count; ++i) {
    matrix_[i * count + i] = 0;
    for (std::size_t j = i + 1; j < count; ++j) {
      const auto d = static_cast<float>(distance(points[i], points[j]));
      matrix_[i * count + j] = matrix_[j * count + i] = d;
      // NaN compares false and stays out of the index.
      if (d <= max_length_) {
        scratch_.push_back({d, static_cast<std::uint16_t>(i), static_cast<std::uint16_t>(j)});
      }
    }
  }
  starts_.assign(buckets_ + 1, 0);
  for (const auto& p : scratch_) ++starts_[bucket_of(p.length) + 1];
  for (std::size_t b = 0; b < buckets_; ++b) starts_[b + 1] += starts_[b];
  pairs_.resize(scratch_.size());
  // Placing through a running cursor per bucket; starts_ is restored afterwards.
  for (const auto& p : scratch_) pairs_[starts_[bucket_of(p.length)]++] = p;
  for (std::size_t b = buckets_; b > 0; --b) starts_[b] = starts_[b - 1];
  starts_[0] = 0;
}

}  // namespace mocap
