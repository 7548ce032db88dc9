#include "mt/sim/fault_injecting_source.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <random>
#include <sstream>

namespace mt::sim {
namespace {

struct KindName {
  FaultKind kind;
  const char* name;
};
constexpr KindName kKindNames[] = {{FaultKind::kOverrun, "overrun"}, {FaultKind::kStall, "stall"},
                                   {FaultKind::kLoss, "loss"},       {FaultKind::kClip, "clip"},
                                   {FaultKind::kSilence, "silence"}, {FaultKind::kDc, "dc"}};

std::string trim(const std::string& s) {
  const auto b = s.find_first_not_of(" \t\n");
  if (b == std::string::npos) return "";
  return s.substr(b, s.find_last_not_of(" \t\n") - b + 1);
}

}  // namespace

const char* fault_kind_name(FaultKind kind) {
  for (const auto& kn : kKindNames) {
    if (kn.kind == kind) return kn.name;
  }
  return "?";
}

FaultScript::FaultScript(std::vector<Fault> faults) : faults_(std::move(faults)) {
  std::stable_sort(faults_.begin(), faults_.end(),
                   [](const Fault& a, const Fault& b) { return a.at_s < b.at_s; });
}

Expected<FaultScript> FaultScript::parse(const std::string& text) {
  std::vector<Fault> faults;
  std::stringstream ss(text);
  std::string entry;
  while (std::getline(ss, entry, ';')) {
    entry = trim(entry);
    if (entry.empty()) continue;
    auto bad = [&](const std::string& why) {
      return Error(Errc::kInvalidArgument, "fault script entry '" + entry + "': " + why +
                                               " (expected KIND@START+DURATION[:AMOUNT], KIND one "
                                               "of overrun, stall, loss, clip, silence, dc)");
    };
    const auto at = entry.find('@');
    if (at == std::string::npos) return bad("missing '@'");
    Fault f;
    const std::string kind = entry.substr(0, at);
    bool known = false;
    for (const auto& kn : kKindNames) {
      if (kind == kn.name) {
        f.kind = kn.kind;
        known = true;
      }
    }
    if (!known) return bad("unknown fault kind '" + kind + "'");
    const char* p = entry.c_str() + at + 1;
    char* end = nullptr;
    f.at_s = std::strtod(p, &end);
    // Bounded so that the stream positions and clock times derived from them (seconds × rate,
    // seconds × 1e9 ns) fit in 64 bits.
    if (end == p || !std::isfinite(f.at_s) || f.at_s < 0 || f.at_s > kMaxFaultSeconds)
      return bad("bad start time (0.." + std::to_string(static_cast<int>(kMaxFaultSeconds)) + " s)");
    if (*end != '+') return bad("missing '+DURATION'");
    p = end + 1;
    f.duration_s = std::strtod(p, &end);
    if (end == p || !std::isfinite(f.duration_s) || f.duration_s < 0 ||
        f.duration_s > kMaxFaultSeconds)
      return bad("bad duration (0.." + std::to_string(static_cast<int>(kMaxFaultSeconds)) + " s)");
    if (*end == ':') {
      p = end + 1;
      f.amount = std::strtof(p, &end);
      if (end == p || !std::isfinite(f.amount)) return bad("bad amount");
    } else if (f.kind == FaultKind::kClip) {
      f.amount = 0.25f;
    }
    if (*end != '\0') return bad("trailing characters");
    if (f.kind == FaultKind::kClip && (f.amount < 0 || f.amount > 1)) return bad("clip level must be within 0..1");
    faults.push_back(f);
  }
  return FaultScript(std::move(faults));
}

FaultScript FaultScript::random(uint64_t seed, double total_s, double mean_gap_s,
                                std::vector<FaultKind> kinds) {
  std::mt19937_64 rng(seed);
  std::exponential_distribution<double> gap(1.0 / std::max(mean_gap_s, 1e-3));
  std::uniform_real_distribution<double> dur(0.05, 1.0);
  std::uniform_real_distribution<double> amount(0.05, 0.5);
  std::vector<Fault> faults;
  if (kinds.empty()) return FaultScript();
  for (double t = gap(rng); t < total_s; t += gap(rng)) {
    Fault f;
    f.kind = kinds[rng() % kinds.size()];
    f.at_s = t;
    f.duration_s = dur(rng);
    f.amount = static_cast<float>(amount(rng));
    faults.push_back(f);
  }
  return FaultScript(std::move(faults));
}

std::string FaultScript::to_string() const {
  std::string out;
  char buf[96];
  for (const Fault& f : faults_) {
    std::snprintf(buf, sizeof buf, "%s%s@%.3f+%.3f:%.3f", out.empty() ? "" : "; ",
                  fault_kind_name(f.kind), f.at_s, f.duration_s, static_cast<double>(f.amount));
    out += buf;
  }
  return out;
}

// ---------------------------------------------------------------------------------------------

FaultInjectingSource::FaultInjectingSource(std::unique_ptr<hal::AudioSource> inner,
                                           FaultScript script, Clock* clock)
    : inner_(std::move(inner)),
      script_(std::move(script)),
      clock_(clock ? clock : &MonotonicClock::instance()) {}

FaultInjectingSource::~FaultInjectingSource() { close(); }

std::string FaultInjectingSource::do_describe() const {
  return "faults(" + inner_->description() + ")";
}

Status FaultInjectingSource::do_open(const hal::AudioConfig& config) {
  next_ = 0;
  active_.clear();
  stall_until_ns_ = 0;
  loss_until_pos_ = 0;
  discard_until_pos_ = 0;
  lost_ = false;
  inner_lost_seen_ = 0;
  fired_ = {};
  MT_RETURN_IF_ERROR(inner_->open(config));
  set_state(inner_->state());
  return Status::Ok();
}

void FaultInjectingSource::do_close() { inner_->close(); }

void FaultInjectingSource::sync_inner_losses() {
  const uint64_t now_lost = inner_->lost_frames();
  if (now_lost > inner_lost_seen_) add_lost_frames(now_lost - inner_lost_seen_);
  inner_lost_seen_ = now_lost;
}

Expected<hal::AudioBlock> FaultInjectingSource::read_inner(std::span<float> out, int64_t deadline) {
  auto r = inner_->read(out, std::max<int64_t>(0, deadline - clock_->now_ns()));
  sync_inner_losses();
  if (!lost_) set_state(inner_->state());
  return r;
}

void FaultInjectingSource::apply_sample_faults(std::span<float> samples,
                                               const hal::AudioBlock& block) const {
  const double rate = config().sample_rate;
  const auto ch = static_cast<std::size_t>(config().channels);
  for (const Fault& f : active_) {
    const auto from = static_cast<uint64_t>(f.at_s * rate);
    const auto to = static_cast<uint64_t>((f.at_s + f.duration_s) * rate);
    const uint64_t lo = std::max(from, block.position);
    const uint64_t hi = std::min(to, block.position + block.frames);
    for (uint64_t p = lo; p < hi; ++p) {
      float* s = samples.data() + (p - block.position) * ch;
      for (std::size_t c = 0; c < ch; ++c) {
        switch (f.kind) {
          case FaultKind::kClip: s[c] = std::clamp(s[c], -f.amount, f.amount); break;
          case FaultKind::kSilence: s[c] = 0.0f; break;
          case FaultKind::kDc: s[c] = std::clamp(s[c] + f.amount, -1.0f, 1.0f); break;
          default: break;
        }
      }
    }
  }
}

Expected<hal::AudioBlock> FaultInjectingSource::do_read(std::span<float> out, int64_t timeout_ns) {
  const int64_t deadline = clock_->now_ns() + timeout_ns;
  const double rate = config().sample_rate;
  const auto ch = static_cast<std::size_t>(config().channels);

  if (stall_until_ns_ > clock_->now_ns()) {
    clock_->sleep_until(std::min(stall_until_ns_, deadline));
    if (stall_until_ns_ > clock_->now_ns()) {
      return Error(Errc::kTimeout, do_describe() + ": device stalled");
    }
  }

  for (;;) {
    auto r = read_inner(out, deadline);
    if (!r.ok()) return r;
    hal::AudioBlock block = r.value();

    if (block.position + block.frames <= discard_until_pos_) continue;  // lost to an overrun
    if (block.position < discard_until_pos_) {
      const auto skip = static_cast<std::size_t>(discard_until_pos_ - block.position);
      std::copy(out.begin() + static_cast<std::ptrdiff_t>(skip * ch),
                out.begin() + static_cast<std::ptrdiff_t>(block.frames * ch), out.begin());
      block.frames -= skip;
      block.position += skip;
      block.capture_ns += static_cast<int64_t>(static_cast<double>(skip) * 1e9 / rate);
    }
    const uint64_t block_end = block.position + block.frames;

    if (lost_) {
      if (block_end <= loss_until_pos_) {
        return Error(Errc::kDeviceGone, "microphone unavailable: " + do_describe() +
                                            " (simulated unplug)");
      }
      lost_ = false;
      set_state(inner_->state());
    }

    // Fire the faults whose start this block has reached.
    uint64_t overrun_until = 0;
    while (next_ < script_.faults().size() &&
           static_cast<double>(block_end) >= script_.faults()[next_].at_s * rate) {
      const Fault& f = script_.faults()[next_++];
      ++fired_[static_cast<std::size_t>(f.kind)];
      const auto end_pos = static_cast<uint64_t>((f.at_s + f.duration_s) * rate);
      switch (f.kind) {
        case FaultKind::kOverrun: overrun_until = std::max({overrun_until, end_pos, block_end}); break;
        case FaultKind::kStall:
          stall_until_ns_ = clock_->now_ns() + static_cast<int64_t>(f.duration_s * 1e9);
          break;
        case FaultKind::kLoss:
          lost_ = true;
          loss_until_pos_ = std::max(loss_until_pos_, end_pos);
          break;
        default: active_.push_back(f);
      }
    }
    // Sample faults that have ended are forgotten.
    std::erase_if(active_, [&](const Fault& f) {
      return (f.at_s + f.duration_s) * rate <= static_cast<double>(block.position);
    });

    if (overrun_until > 0) {
      // This block and the audio up to the fault's end are lost: like a reader that came back
      // too late, the caller hears of it now and sees the gap in the positions that follow.
      discard_until_pos_ = overrun_until;
      const uint64_t lost = overrun_until - block.position;
      add_lost_frames(lost);
      return Error(Errc::kOverrun, "overrun on " + do_describe() + ": lost " +
                                       std::to_string(lost) + " frames (injected)");
    }
    if (lost_) {
      set_state(hal::AudioState::kUnavailable);
      return Error(Errc::kDeviceGone, "microphone unavailable: " + do_describe() +
                                          " (simulated unplug)");
    }
    apply_sample_faults(out.first(block.frames * ch), block);
    return block;
  }
}

}  // namespace mt::sim
