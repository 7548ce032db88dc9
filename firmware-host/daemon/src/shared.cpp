#include "shared.h"

#include <pthread.h>
#include <unistd.h>

#include "mt/core/log.h"

namespace mt::daemon {
namespace {

int64_t cpu_ns(clockid_t id) {
  timespec ts{};
  if (clock_gettime(id, &ts) != 0) return 0;
  return static_cast<int64_t>(ts.tv_sec) * kNsPerSec + ts.tv_nsec;
}

std::size_t index_of(DaemonThread t) { return static_cast<std::size_t>(t); }

}  // namespace

void ThreadCpu::start() {
  clockid_t cid{};
  if (pthread_getcpuclockid(pthread_self(), &cid) == 0) {
    id = cid;
    known = true;
  }
}

void ThreadCpu::finish() {
  if (known.load()) final_ns = cpu_ns(id.load());
}

int64_t ThreadCpu::now_ns() const {
  if (known.load()) {
    const int64_t ns = cpu_ns(id.load());
    if (ns > 0) return ns;  // else the thread has ended
  }
  return final_ns.load();
}

void ThreadExits::done(DaemonThread t) {
  {
    std::lock_guard lock(mu_);
    done_[index_of(t)] = true;
  }
  cv_.notify_all();
}

void ThreadExits::reset(DaemonThread t) {
  std::lock_guard lock(mu_);
  done_[index_of(t)] = false;
}

bool ThreadExits::wait(DaemonThread t, int64_t deadline_ns) {
  std::unique_lock lock(mu_);
  while (!done_[index_of(t)]) {
    const int64_t left = deadline_ns - monotonic_now_ns();
    if (left <= 0) return false;
    cv_.wait_for(lock, std::chrono::nanoseconds(left));
  }
  return true;
}

void ThreadExits::wait_for(DaemonThread t, const std::function<bool()>& until) {
  std::unique_lock lock(mu_);
  cv_.wait(lock, [&] { return done_[index_of(t)] || until(); });
}

bool ThreadExits::join_by(std::thread& thread, DaemonThread t, int64_t deadline_ns,
                          const char* name) {
  if (!thread.joinable()) return true;
  if (wait(t, deadline_ns)) {
    thread.join();
    return true;
  }
  MT_LOG(kError) << "the " << name << " thread did not finish in time after the stop request; "
                 << "abandoning it (what it uses is kept, never freed)";
  thread.detach();
  abandoned_ = true;
  return false;
}

void ThreadExits::notify() {
  { std::lock_guard lock(mu_); }  // a wait between its check and its sleep sees this
  cv_.notify_all();
}

Expected<std::unique_ptr<FrameWeights>> FrameWeights::create(
    const inference::ExpressionBasis& basis, std::span<const float> template_positions) {
  auto solver = inference::BlendshapeSolver::create(basis, template_positions);
  if (!solver.ok()) return solver.error();
  auto arkit = inference::ArkitMapping::create(basis.names);
  if (!arkit.ok()) return arkit.error();
  auto visemes = inference::VisemeFit::create(
      {inference::kArkitShapeNames.begin(), inference::kArkitShapeNames.end()});
  if (!visemes.ok()) return visemes.error();
  std::unique_ptr<FrameWeights> w(new FrameWeights(std::move(*solver), *arkit, *visemes));
  w->solved_.assign(basis.count(), 0.0f);
  w->out_.assign(inference::kArkitShapeNames.size() + inference::kVisemeCount, 0.0f);
  return w;
}

std::vector<std::string> FrameWeights::names() {
  std::vector<std::string> n(inference::kArkitShapeNames.begin(),
                             inference::kArkitShapeNames.end());
  n.insert(n.end(), inference::kVisemeNames.begin(), inference::kVisemeNames.end());
  return n;
}

std::span<const float> FrameWeights::of(std::span<const float> mesh) {
  (void)solver_.solve(mesh, solved_);  // on a non-finite mesh: the previous frame's weights
  const std::size_t arkit = inference::kArkitShapeNames.size();
  const std::span<float> out(out_);
  arkit_.map(solved_, out.first(arkit));
  visemes_.fit(out.first(arkit), out.subspan(arkit));
  return out_;
}

Expected<std::unique_ptr<FrameSenders>> FrameSenders::create(
    const Config& c, const std::vector<std::string>& weight_names, int fps) {
  auto s = std::make_unique<FrameSenders>();
  if (c.livelink_enabled) {
    auto dest =
        outputs::UdpDestination::open(c.livelink_address, c.livelink_port, "output.livelink");
    if (!dest.ok()) return dest.error();
    auto ll =
        outputs::LiveLinkSender::create(std::move(*dest), c.livelink_subject, fps, weight_names);
    if (!ll.ok()) return ll.error();
    s->livelink_ = std::move(*ll);
    s->subject_ = c.livelink_subject;
  }
  if (c.osc_enabled) {
    auto protocol = outputs::parse_osc_protocol(c.osc_protocol);
    if (!protocol.ok()) return protocol.error();
    auto shapes = outputs::parse_vmc_shapes(c.osc_shapes);
    if (!shapes.ok()) return shapes.error();
    const bool vmc = *protocol == outputs::OscProtocol::kVmc;
    const int port = c.osc_port != 0 ? c.osc_port
                     : vmc           ? outputs::kVmcDefaultPort
                                     : outputs::kVrchatDefaultPort;
    auto dest = outputs::UdpDestination::open(c.osc_address, port, "output.osc");
    if (!dest.ok()) return dest.error();
    auto osc = outputs::OscSender::create(std::move(*dest), *protocol, *shapes, c.osc_prefix,
                                          weight_names);
    if (!osc.ok()) return osc.error();
    s->osc_what_ = vmc ? "VMC (" + c.osc_shapes + " clips)"
                       : "VRChat Unified Expressions (/avatar/parameters/" + c.osc_prefix + ")";
    s->osc_ = std::move(*osc);
  }
  return s;
}

void FrameSenders::send(uint64_t frame_number, std::span<const float> weights,
                        DaemonStatus& status) {
  auto count = [&status](const outputs::UdpDestination& d, uint64_t sent, uint64_t dropped) {
    status.output_sent.fetch_add(d.sent() - sent, std::memory_order_relaxed);
    status.output_dropped.fetch_add(d.dropped() - dropped, std::memory_order_relaxed);
  };
  if (livelink_) {
    const auto& d = livelink_->destination();
    const uint64_t sent = d.sent(), dropped = d.dropped();
    (void)livelink_->send(frame_number, weights);
    count(d, sent, dropped);
  }
  if (osc_) {
    const auto& d = osc_->destination();
    const uint64_t sent = d.sent(), dropped = d.dropped();
    (void)osc_->send(weights);
    count(d, sent, dropped);
  }
}

std::string FrameSenders::describe() const {
  std::string out;
  if (livelink_)
    out += "Live Link Face to " + livelink_->destination().description() + " (subject " + subject_ +
           ")";
  if (osc_)
    out += std::string(out.empty() ? "" : "; ") + "OSC " + osc_what_ + " to " +
           osc_->destination().description() + ", " + std::to_string(osc_->shape_count()) +
           " shapes in " + std::to_string(osc_->datagrams_per_frame()) + " datagram" +
           (osc_->datagrams_per_frame() == 1 ? "" : "s") + " a frame";
  return out;
}

void Shared::wake_control() {
  const uint64_t one = 1;
  if (control_fd.valid()) (void)!::write(control_fd.get(), &one, sizeof one);
}

void Shared::wake_all() {
  if (stop_requested.load()) options.progress->stop();  // a LosslessSource waits no more
  work.ring();
  capture_bell.ring();
  wake_control();
  exits.notify();
}

void Shared::fail(Error e) {
  {
    std::lock_guard lock(fatal_mu_);
    if (!fatal_) {
      MT_LOG(kError) << "fatal: " << e.message();
      fatal_ = std::move(e);
    }
  }
  stop_requested = true;
  wake_all();
}

std::optional<Error> Shared::fatal_error() const {
  std::lock_guard lock(fatal_mu_);
  return fatal_;
}

}  // namespace mt::daemon
