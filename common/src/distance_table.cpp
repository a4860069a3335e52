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

  // The grid: finite points by hash slot of their cell (counting sort again).
  slots_ = 16;
  while (slots_ < 2 * count) slots_ *= 2;
  cell_start_.assign(slots_ + 1, 0);
  point_slot_.resize(count);
  for (std::size_t i = 0; i < count; ++i) {
    const Vec3& p = points[i];
    point_slot_[i] =
        is_finite(p) ? static_cast<std::uint32_t>(slot_of(cell_of(p.x), cell_of(p.y), cell_of(p.z)))
                     : static_cast<std::uint32_t>(slots_);
    if (point_slot_[i] < slots_) ++cell_start_[point_slot_[i] + 1];
  }
  for (std::size_t h = 0; h < slots_; ++h) cell_start_[h + 1] += cell_start_[h];
  cell_points_.resize(cell_start_[slots_]);
  for (std::size_t i = 0; i < count; ++i) {
    if (point_slot_[i] < slots_)
      cell_points_[cell_start_[point_slot_[i]]++] = static_cast<std::uint32_t>(i);
  }
  for (std::size_t h = slots_; h > 0; --h) cell_start_[h] = cell_start_[h - 1];
  cell_start_[0] = 0;
}

}  // namespace mocap
