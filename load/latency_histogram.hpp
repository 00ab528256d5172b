#pragma once
// A log-linear latency histogram in the manner of HdrHistogram: every power of two of
// nanoseconds is split into 128 equal buckets, so a reported percentile is the upper edge of
// the bucket that holds it and lies within 1/128 (0.8 %) above the true value. Values up to
// 2^40 ns (about 18 minutes) are kept; longer ones count in the last bucket. record() is
// lock-free and safe from any thread; the exact maximum is kept besides.
#include <array>
#include <atomic>
#include <cstdint>
#include <vector>

namespace safetymap::load {

class LatencyHistogram {
 public:
  static constexpr int kSubBucketBits = 7;  // 128 buckets per power of two
  static constexpr int kMaxBits = 40;
  static constexpr double kRelativeResolution = 1.0 / (1 << kSubBucketBits);

  LatencyHistogram();
  LatencyHistogram(const LatencyHistogram&) = delete;
  LatencyHistogram& operator=(const LatencyHistogram&) = delete;

  void record(std::uint64_t nanoseconds);
  /// Adds every count of `other` (not thread-safe against concurrent record() on this).
  void add(const LatencyHistogram& other);

  std::uint64_t count() const;
  std::uint64_t max_ns() const { return max_ns_.load(std::memory_order_relaxed); }
  double mean_ns() const;
  /// The smallest bucket upper edge with at least q (0..1] of the values at or below it,
  /// capped at the exact maximum; 0 when empty.
  std::uint64_t percentile_ns(double q) const;

  /// Bucket of a value, and the largest value the bucket holds (for tests).
  static std::size_t bucket_of(std::uint64_t nanoseconds);
  static std::uint64_t upper_edge(std::size_t bucket);

 private:
  std::vector<std::atomic<std::uint64_t>> counts_;
  std::atomic<std::uint64_t> max_ns_{0};
  std::atomic<std::uint64_t> sum_ns_{0};
};

}  // namespace safetymap::load
