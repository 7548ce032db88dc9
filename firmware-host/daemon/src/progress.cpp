// ProgressBoard and LosslessSource. Contract: include/mt/daemon/progress.h.
#include "mt/daemon/progress.h"

#include <chrono>

namespace mt::daemon {

void ProgressBoard::attach(std::function<uint64_t()> backlog, std::function<void()> wake) {
  std::lock_guard lock(mu_);
  backlog_ = std::move(backlog);
  wake_ = std::move(wake);
}

void ProgressBoard::detach() {
  {
    std::lock_guard lock(mu_);
    backlog_ = nullptr;
    wake_ = nullptr;
    p_.stopped = true;
  }
  cv_.notify_all();
}

void ProgressBoard::wake_inference() const {
  std::function<void()> wake;
  {
    std::lock_guard lock(mu_);
    wake = wake_;
  }
  if (wake) wake();
}

void ProgressBoard::report(const InferenceProgress& p) {
  {
    std::lock_guard lock(mu_);
    const uint64_t passes = p_.passes + 1;
    const bool stopped = p_.stopped;
    p_ = p;
    p_.passes = passes;
    p_.stopped = stopped;
  }
  cv_.notify_all();
}

void ProgressBoard::stop() {
  {
    std::lock_guard lock(mu_);
    p_.stopped = true;
  }
  cv_.notify_all();
}

InferenceProgress ProgressBoard::last() const {
  std::lock_guard lock(mu_);
  return p_;
}

bool ProgressBoard::wait_until(
    const std::function<bool(const InferenceProgress&, uint64_t backlog)>& done,
    int64_t timeout_ns) {
  const auto give_up = std::chrono::steady_clock::now() + std::chrono::nanoseconds(timeout_ns);
  std::unique_lock lock(mu_);
  for (;;) {
    const uint64_t backlog = backlog_ ? backlog_() : 0;
    if (done(p_, backlog)) return true;
    if (p_.stopped) return false;
    const auto now = std::chrono::steady_clock::now();
    if (timeout_ns >= 0 && now >= give_up) return false;
    // Re-checked every 20 ms too: the clock and the backlog move without a report.
    auto until = now + std::chrono::milliseconds(20);
    if (timeout_ns >= 0 && give_up < until) until = give_up;
    cv_.wait_until(lock, until);
  }
}

LosslessSource::LosslessSource(std::unique_ptr<hal::AudioSource> inner,
                               std::shared_ptr<ProgressBoard> board, const Clock& clock)
    : inner_(std::move(inner)), board_(std::move(board)), clock_(clock) {}

void LosslessSource::sync_inner() {
  set_state(inner_->state());
  const uint64_t lost = inner_->lost_frames();
  if (lost > inner_lost_) add_lost_frames(lost - inner_lost_);
  inner_lost_ = lost;
}

Status LosslessSource::do_open(const hal::AudioConfig& config) {
  Status s = inner_->open(config);
  inner_lost_ = inner_->lost_frames();
  set_state(inner_->state());
  return s;
}

void LosslessSource::do_close() {
  inner_->close();
  set_state(inner_->state());
}

std::string LosslessSource::do_describe() const { return inner_->description(); }

Expected<hal::AudioBlock> LosslessSource::do_read(std::span<float> out, int64_t timeout_ns) {
  if (settle_at_ns_ >= 0) {
    // The last read failed and the daemon has handled it: let the inference thread see that
    // moment before time moves on, so that a stall or an unplug is bridged as it would be in
    // real time (at most 1 s of real time).
    const int64_t t = settle_at_ns_;
    settle_at_ns_ = -1;
    board_->wake_inference();
    (void)board_->wait_until([&](const InferenceProgress& p, uint64_t) { return p.seen_ns >= t; },
                             kNsPerSec);
  }
  // Before reading (which moves a simulated clock on): the model has taken all the audio so
  // far, and the silence that bridges a gone or stalled microphone is filled up to the clock
  // (within two of the daemon's 10 ms chunks), as it would be in real time.
  const int64_t slack = 20 * kNsPerMs;
  (void)board_->wait_until(
      [&](const InferenceProgress& p, uint64_t backlog) {
        const bool behind =
            p.bridging && p.timeline_ns >= 0 && clock_.now_ns() - p.timeline_ns > slack;
        return backlog == 0 && !behind;
      },
      -1);
  auto r = inner_->read(out, timeout_ns);
  sync_inner();
  if (!r.ok()) settle_at_ns_ = clock_.now_ns();
  return r;
}

}  // namespace mt::daemon
