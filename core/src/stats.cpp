#include "mt/core/stats.h"

#include <algorithm>
#include <cmath>

namespace mt {

double quantile(std::vector<double> values, double q) {
  if (values.empty()) return 0.0;
  q = std::clamp(q, 0.0, 1.0);
  const double pos = q * static_cast<double>(values.size() - 1);
  const auto lo = static_cast<std::size_t>(std::floor(pos));
  const std::size_t hi = std::min(lo + 1, values.size() - 1);
  std::nth_element(values.begin(), values.begin() + static_cast<std::ptrdiff_t>(lo), values.end());
  const double a = values[lo];
  if (hi == lo) return a;
  const double b = *std::min_element(values.begin() + static_cast<std::ptrdiff_t>(hi), values.end());
  return a + (b - a) * (pos - static_cast<double>(lo));
}

void SlidingWindow::push(double v) {
  if (capacity_ == 0) return;
  if (values_.size() < capacity_) {
    values_.push_back(v);
  } else {
    values_[next_] = v;
  }
  next_ = (next_ + 1) % capacity_;
}

double SlidingWindow::quantile(double q) const { return mt::quantile(values_, q); }

}  // namespace mt
