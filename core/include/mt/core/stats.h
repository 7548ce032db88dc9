// Order statistics for benchmarks and the watch/latency reports.
#pragma once

#include <cstddef>
#include <vector>

namespace mt {

// The q-quantile (0 ≤ q ≤ 1) of `values` by linear interpolation between order statistics
// (the "type 7" estimator of R and numpy's default). Returns 0 for an empty vector.
// Takes a copy because it partially sorts.
double quantile(std::vector<double> values, double q);

// Keeps the last `capacity` samples of a stream for quantiles over a sliding window.
class SlidingWindow {
 public:
  explicit SlidingWindow(std::size_t capacity) : capacity_(capacity) { values_.reserve(capacity); }
  void push(double v);
  double quantile(double q) const;
  std::size_t size() const { return values_.size(); }
  void clear() {
    values_.clear();
    next_ = 0;
  }

 private:
  std::size_t capacity_;
  std::size_t next_ = 0;
  std::vector<double> values_;
};

}  // namespace mt
