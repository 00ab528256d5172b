#include "load/latency_histogram.hpp"

#include <algorithm>
#include <bit>
#include <cmath>

namespace safetymap::load {
namespace {

constexpr std::uint64_t kSubBuckets = std::uint64_t{1} << LatencyHistogram::kSubBucketBits;
constexpr std::uint64_t kLargest = (std::uint64_t{1} << LatencyHistogram::kMaxBits) - 1;
constexpr std::size_t kBuckets =
    (LatencyHistogram::kMaxBits - LatencyHistogram::kSubBucketBits + 1) * kSubBuckets;

}  // namespace

LatencyHistogram::LatencyHistogram() : counts_(kBuckets) {}

std::size_t LatencyHistogram::bucket_of(std::uint64_t v) {
  v = std::min(v, kLargest);
  if (v < 2 * kSubBuckets) return static_cast<std::size_t>(v);  // exact below 256 ns
  const int shift = (63 - std::countl_zero(v)) - kSubBucketBits;
  return static_cast<std::size_t>(static_cast<std::uint64_t>(shift) * kSubBuckets + (v >> shift));
}

std::uint64_t LatencyHistogram::upper_edge(std::size_t bucket) {
  if (bucket < 2 * kSubBuckets) return bucket;
  const std::uint64_t shift = bucket / kSubBuckets - 1;
  const std::uint64_t sub = bucket - shift * kSubBuckets;
  return ((sub + 1) << shift) - 1;
}

void LatencyHistogram::record(std::uint64_t ns) {
  counts_[bucket_of(ns)].fetch_add(1, std::memory_order_relaxed);
  sum_ns_.fetch_add(ns, std::memory_order_relaxed);
  std::uint64_t seen = max_ns_.load(std::memory_order_relaxed);
  while (ns > seen && !max_ns_.compare_exchange_weak(seen, ns, std::memory_order_relaxed)) {
  }
}

void LatencyHistogram::add(const LatencyHistogram& other) {
  for (std::size_t i = 0; i < counts_.size(); ++i) {
    counts_[i].fetch_add(other.counts_[i].load(std::memory_order_relaxed),
                         std::memory_order_relaxed);
  }
  sum_ns_.fetch_add(other.sum_ns_.load(std::memory_order_relaxed), std::memory_order_relaxed);
  max_ns_.store(std::max(max_ns(), other.max_ns()), std::memory_order_relaxed);
}

std::uint64_t LatencyHistogram::count() const {
  std::uint64_t n = 0;
  for (const auto& c : counts_) n += c.load(std::memory_order_relaxed);
  return n;
}

double LatencyHistogram::mean_ns() const {
  const std::uint64_t n = count();
  return n ? static_cast<double>(sum_ns_.load(std::memory_order_relaxed)) / static_cast<double>(n)
           : 0.0;
}

std::uint64_t LatencyHistogram::percentile_ns(double q) const {
  const std::uint64_t n = count();
  if (n == 0) return 0;
  const auto rank =
      std::max<std::uint64_t>(1, static_cast<std::uint64_t>(std::ceil(q * static_cast<double>(n))));
  std::uint64_t cumulative = 0;
  for (std::size_t i = 0; i < counts_.size(); ++i) {
    cumulative += counts_[i].load(std::memory_order_relaxed);
    if (cumulative >= rank) return std::min(upper_edge(i), max_ns());
  }
  return max_ns();
}

}  // namespace safetymap::load
