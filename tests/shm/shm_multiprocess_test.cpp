// One writer and several reader processes: whole frames only, killed readers harmless,
// restarted and crashed writers noticed.
#include <gtest/gtest.h>
#include <poll.h>
#include <signal.h>
#include <sys/wait.h>

#include <atomic>
#include <chrono>
#include <thread>

#include "mt/core/clock.h"
#include "shm_test_util.h"

namespace mt::shm {
namespace {

using testing::ClientPtr;
using testing::first_mismatch;
using testing::frame_positions;
using testing::open_client;
using testing::unique_name;

constexpr uint32_t kGridW = 40, kGridH = 50;  // 2,000 vertices, 24 kB frames
constexpr uint32_t kVertices = kGridW * kGridH;

WriterOptions options(const std::string& name) {
  return testing::grid_options(name, kGridW, kGridH);
}

// What a reader process found, sent back through a pipe.
struct Report {
  uint64_t frames = 0;  // whole frames copied
  uint64_t bad = 0;     // frames whose coordinates were not all of their frame number
  uint64_t torn_retries = 0;
  uint64_t last_frame = 0;
  int64_t failures = 0;  // unexpected return codes
  int last_rc = 0;
  uint64_t generation_before = 0, generation_after = 0;
  int restart_rc = 0;
};

// Retries until the segment exists (the writer may start after the reader).
ClientPtr attach_retrying(const std::string& name) {
  const int64_t give_up = monotonic_now_ns() + 10 * kNsPerSec;
  for (;;) {
    int rc = 0;
    if (ClientPtr c = open_client(name, &rc)) return c;
    if (monotonic_now_ns() > give_up) return nullptr;
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
}

class Child {
 public:
  // Runs `body` in a forked process; `body` returns the report to send back.
  template <typename F>
  explicit Child(F body) {
    int fds[2];
    EXPECT_EQ(::pipe(fds), 0);
    pid_ = ::fork();
    if (pid_ == 0) {
      ::close(fds[0]);
      const Report r = body();
      (void)!::write(fds[1], &r, sizeof r);
      ::_exit(0);
    }
    ::close(fds[1]);
    fd_ = fds[0];
  }
  ~Child() {
    if (pid_ > 0 && !reaped_) {
      ::kill(pid_, SIGKILL);
      ::waitpid(pid_, nullptr, 0);
    }
    ::close(fd_);
  }
  Report report() {
    Report r;
    r.failures = -1;
    pollfd p{fd_, POLLIN, 0};
    if (::poll(&p, 1, 30000) == 1 && ::read(fd_, &r, sizeof r) != static_cast<ssize_t>(sizeof r))
      r.failures = -1;
    ::waitpid(pid_, nullptr, 0);
    reaped_ = true;
    return r;
  }
  int kill_and_reap() {
    ::kill(pid_, SIGKILL);
    int status = 0;
    ::waitpid(pid_, &status, 0);
    reaped_ = true;
    return status;
  }
  pid_t pid() const { return pid_; }

 private:
  pid_t pid_ = -1;
  int fd_ = -1;
  bool reaped_ = false;
};

// A pipe the children write one byte to once attached; the parent waits for n of them.
class Rendezvous {
 public:
  Rendezvous() { EXPECT_EQ(::pipe(fds_), 0); }
  ~Rendezvous() {
    ::close(fds_[0]);
    ::close(fds_[1]);
  }
  void arrive() const { (void)!::write(fds_[1], "a", 1); }
  bool wait_for(int n) const {
    for (int i = 0; i < n; ++i) {
      pollfd p{fds_[0], POLLIN, 0};
      char c;
      if (::poll(&p, 1, 10000) != 1 || ::read(fds_[0], &c, 1) != 1) return false;
    }
    return true;
  }

 private:
  int fds_[2];
};

// Reads every frame it is woken for until `final_frame`, checking each coordinate.
Report follow(const std::string& name, uint64_t final_frame, const Rendezvous& attached) {
  Report r;
  ClientPtr c = attach_retrying(name);
  if (!c) return Report{.failures = 1};
  attached.arrive();
  std::vector<float> p(kVertices * 3);
  uint64_t after = MT_CLIENT_ANY_FRAME;
  for (;;) {
    mt_frame_info info{};
    r.last_rc = mt_client_wait_newer(c.get(), after, 5000, p.data(), p.size(), &info);
    if (r.last_rc != MT_CLIENT_OK) {
      ++r.failures;
      break;
    }
    ++r.frames;
    if (first_mismatch(info.frame_number, p) >= 0) ++r.bad;
    after = r.last_frame = info.frame_number;
    if (info.frame_number == final_frame) break;
  }
  r.torn_retries = mt_client_torn_retries(c.get());
  return r;
}

// Copies the latest frame over and over, as fast as it can, until killed.
Report spin(const std::string& name, const Rendezvous& attached) {
  ClientPtr c = attach_retrying(name);
  if (!c) return Report{.failures = 1};
  attached.arrive();
  std::vector<float> p(kVertices * 3);
  for (;;) (void)mt_client_read_latest(c.get(), p.data(), p.size(), nullptr);
}

// Publishes in bursts of 16 back-to-back frames, so that the writer laps the 4-slot ring
// under readers that are still copying (torn and lapped reads happen), with short pauses in
// between so that readers also get whole frames.
void publish_in_bursts(Writer& w, uint64_t from, uint64_t to,
                       const std::function<void(uint64_t)>& each = {}) {
  for (uint64_t f = from; f < to; ++f) {
    ASSERT_TRUE(w.publish({f, monotonic_now_ns(), 0}, frame_positions(f, kVertices)).ok()) << f;
    if (each) each(f);
    if (f % 16 == 15) std::this_thread::sleep_for(std::chrono::microseconds(200));
  }
}

TEST(ShmProcesses, ReadersInOtherProcessesNeverSeeATornFrame) {
  constexpr int kReaders = 4;
  constexpr uint64_t kFrames = 10000;
  const std::string name = unique_name("many");
  Rendezvous attached;
  std::vector<std::unique_ptr<Child>> readers;
  for (int i = 0; i < kReaders; ++i)
    readers.push_back(std::make_unique<Child>([&] { return follow(name, kFrames - 1, attached); }));
  auto sut = Writer::create(options(name));
  ASSERT_TRUE(sut.ok()) << sut.error().to_string();
  ASSERT_TRUE(attached.wait_for(kReaders));

  publish_in_bursts(**sut, 0, kFrames);

  uint64_t torn = 0;
  for (auto& reader : readers) {
    const Report r = reader->report();
    EXPECT_EQ(r.failures, 0) << "last rc " << r.last_rc << " " << mt_client_strerror(r.last_rc);
    EXPECT_EQ(r.bad, 0u) << "torn frames returned";
    EXPECT_EQ(r.last_frame, kFrames - 1);
    EXPECT_GT(r.frames, 100u);
    torn += r.torn_retries;
  }
  RecordProperty("torn_retries", static_cast<int>(torn));
}

// The same promise under the worst schedule: a writer that never pauses, and a reader on the
// other core that copies as fast as it can (the few torn or lapped reads are retried).
TEST(ShmProcesses, FlatOutWriterNeverYieldsTornFrames) {
  constexpr uint64_t kFrames = 20000;
  const std::string name = unique_name("flatout");
  auto sut = Writer::create(options(name));
  ASSERT_TRUE(sut.ok()) << sut.error().to_string();
  ClientPtr reader = open_client(name);
  ASSERT_NE(reader, nullptr);
  std::atomic<bool> done{false};
  uint64_t reads = 0, bad = 0;
  std::thread copier([&] {
    std::vector<float> p(kVertices * 3);
    mt_frame_info info{};
    while (!done.load()) {
      if (mt_client_read_latest(reader.get(), p.data(), p.size(), &info) != MT_CLIENT_OK) continue;
      ++reads;
      if (first_mismatch(info.frame_number, p) >= 0) ++bad;
    }
  });

  std::vector<float> frame(kVertices * 3);
  for (uint64_t f = 0; f < kFrames; ++f) {
    for (std::size_t i = 0; i < frame.size(); ++i) frame[i] = testing::expected_coordinate(f, i);
    ASSERT_TRUE((*sut)->publish({f, 0, 0}, frame).ok());
  }
  done = true;
  copier.join();

  EXPECT_EQ(bad, 0u);
  EXPECT_GT(reads, 0u);
  RecordProperty("torn_retries", static_cast<int>(mt_client_torn_retries(reader.get())));
  RecordProperty("reads", static_cast<int>(reads));
}

TEST(ShmProcesses, ReaderKilledMidReadDisturbsNobody) {
  constexpr uint64_t kFrames = 3000;
  const std::string name = unique_name("kill");
  Rendezvous attached;
  Child survivor([&] { return follow(name, kFrames - 1, attached); });
  Child victim([&] { return spin(name, attached); });
  auto sut = Writer::create(options(name));
  ASSERT_TRUE(sut.ok()) << sut.error().to_string();
  ASSERT_TRUE(attached.wait_for(2));
  int victim_status = 0;

  publish_in_bursts(**sut, 0, kFrames, [&](uint64_t f) {
    if (f == kFrames / 2) victim_status = victim.kill_and_reap();
  });

  EXPECT_TRUE(WIFSIGNALED(victim_status) && WTERMSIG(victim_status) == SIGKILL);
  const Report r = survivor.report();
  EXPECT_EQ(r.failures, 0) << mt_client_strerror(r.last_rc);
  EXPECT_EQ(r.bad, 0u);
  EXPECT_EQ(r.last_frame, kFrames - 1);
  ClientPtr late = open_client(name);
  ASSERT_NE(late, nullptr) << "the segment must still be intact";
}

TEST(ShmProcesses, ReaderProcessNoticesARestartedWriter) {
  const std::string name = unique_name("restart");
  Rendezvous attached;
  Child reader([&] {
    Report r;
    ClientPtr c = attach_retrying(name);
    if (!c) return Report{.failures = 1};
    std::vector<float> p(kVertices * 3);
    mt_frame_info info{};
    r.generation_before = mt_client_generation(c.get());
    attached.arrive();
    do {  // no frame is newer than UINT64_MAX - 1: this waits for the writer to go away
      r.restart_rc =
          mt_client_wait_newer(c.get(), MT_CLIENT_ANY_FRAME - 1, 5000, p.data(), p.size(), &info);
    } while (r.restart_rc == MT_CLIENT_OK);
    const int64_t give_up = monotonic_now_ns() + 5 * kNsPerSec;
    while ((r.last_rc = mt_client_reopen(c.get())) != MT_CLIENT_OK && monotonic_now_ns() < give_up)
      std::this_thread::sleep_for(std::chrono::milliseconds(2));
    r.generation_after = mt_client_generation(c.get());
    r.last_rc = mt_client_wait_newer(c.get(), MT_CLIENT_ANY_FRAME, 5000, p.data(), p.size(), &info);
    if (r.last_rc == MT_CLIENT_OK && first_mismatch(info.frame_number, p) < 0) r.frames = 1;
    r.last_frame = info.frame_number;
    return r;
  });
  auto first = Writer::create(options(name));
  ASSERT_TRUE(first.ok());
  const uint64_t first_generation = (*first)->generation();
  ASSERT_TRUE(attached.wait_for(1));

  first->reset();
  auto second = Writer::create(options(name));
  ASSERT_TRUE(second.ok());
  ASSERT_TRUE((*second)->publish({42, monotonic_now_ns(), 0}, frame_positions(42, kVertices)).ok());

  const Report r = reader.report();
  EXPECT_TRUE(r.restart_rc == MT_CLIENT_E_RESTARTED || r.restart_rc == MT_CLIENT_E_CLOSED)
      << mt_client_strerror(r.restart_rc);
  EXPECT_EQ(r.generation_before, first_generation);
  EXPECT_EQ(r.generation_after, (*second)->generation());
  EXPECT_EQ(r.last_rc, MT_CLIENT_OK) << mt_client_strerror(r.last_rc);
  EXPECT_EQ(r.frames, 1u);
  EXPECT_EQ(r.last_frame, 42u);
}

TEST(ShmProcesses, WaitingReaderNoticesACrashedWritersReplacement) {
  const std::string name = unique_name("crash");
  Rendezvous ready;
  Child writer([&] {
    auto w = Writer::create(options(name));
    if (!w.ok()) return Report{.failures = 1};
    (void)(*w)->publish({0, monotonic_now_ns(), 0}, frame_positions(0, kVertices));
    ready.arrive();
    for (;;) ::pause();
  });
  ASSERT_TRUE(ready.wait_for(1));
  ClientPtr sut = open_client(name);
  ASSERT_NE(sut, nullptr);
  EXPECT_EQ(mt_client_writer_pid(sut.get()), writer.pid());
  writer.kill_and_reap();
  auto replacement = Writer::create(options(name));
  ASSERT_TRUE(replacement.ok()) << replacement.error().to_string();
  std::vector<float> p(kVertices * 3);
  const auto start = std::chrono::steady_clock::now();

  const int rc = mt_client_wait_newer(sut.get(), 0, 5000, p.data(), p.size(), nullptr);

  EXPECT_EQ(rc, MT_CLIENT_E_RESTARTED) << mt_client_last_error(sut.get());
  EXPECT_LT(std::chrono::steady_clock::now() - start, std::chrono::milliseconds(1000));
  ASSERT_EQ(mt_client_reopen(sut.get()), MT_CLIENT_OK);
  EXPECT_EQ(mt_client_generation(sut.get()), (*replacement)->generation());
}

// Issue 21, item 7: a writer killed without closing leaves a segment that still says LIVE; a
// reader waiting on it, and a reader attaching afterwards, are told the writer is gone
// instead of waiting for frames that never come.
TEST(ShmProcesses, ReadersOfAKilledWriterAreToldTheWriterIsGone) {
  const std::string name = unique_name("gone");
  Rendezvous ready;
  Child writer([&] {
    auto w = Writer::create(options(name));
    if (!w.ok()) return Report{.failures = 1};
    (void)(*w)->publish({0, monotonic_now_ns(), 0}, frame_positions(0, kVertices));
    ready.arrive();
    for (;;) ::pause();
  });
  ASSERT_TRUE(ready.wait_for(1));
  ClientPtr sut = open_client(name);
  ASSERT_NE(sut, nullptr);
  const pid_t writer_pid = writer.pid();
  writer.kill_and_reap();
  std::vector<float> p(kVertices * 3);
  const auto start = std::chrono::steady_clock::now();

  const int rc = mt_client_wait_newer(sut.get(), 0, 5000, p.data(), p.size(), nullptr);

  EXPECT_EQ(rc, MT_CLIENT_E_WRITER_GONE) << mt_client_last_error(sut.get());
  EXPECT_LT(std::chrono::steady_clock::now() - start, std::chrono::milliseconds(1000));
  const std::string said = mt_client_last_error(sut.get());
  EXPECT_NE(said.find("gone"), std::string::npos) << said;
  EXPECT_NE(said.find("pid " + std::to_string(writer_pid)), std::string::npos) << said;
  int open_rc = 0;
  std::string err;
  ClientPtr late = open_client(name, &open_rc, &err);
  EXPECT_EQ(late, nullptr);
  EXPECT_EQ(open_rc, MT_CLIENT_E_WRITER_GONE) << err;
  EXPECT_NE(err.find(name), std::string::npos) << err;
  EXPECT_EQ(mt_client_reopen(sut.get()), MT_CLIENT_E_WRITER_GONE);
  auto replacement = Writer::create(options(name));
  ASSERT_TRUE(replacement.ok()) << replacement.error().to_string();
  EXPECT_EQ(mt_client_reopen(sut.get()), MT_CLIENT_OK) << mt_client_last_error(sut.get());
}

}  // namespace
}  // namespace mt::shm
