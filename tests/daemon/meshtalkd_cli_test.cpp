// The meshtalkd binary as an operator and systemd see it: command line, --check-config,
// signals, systemd notifications, a second daemon, and `meshtalk watch` on its segment.
#include <fcntl.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/mman.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>

#include "../support/osc_receiver.h"
#include "mt/core/version.h"
#include "process_util.h"

namespace mt::daemon {
namespace {

using testing::Child;
using ::testing::HasSubstr;
using namespace std::chrono_literals;

const std::string kDaemon = MESHTALKD_BIN;

class TempFile {
 public:
  explicit TempFile(const std::string& tag) {
    static int n = 0;
    path_ = (std::filesystem::temp_directory_path() /
             ("mt-meshtalkd-" + tag + "-" + std::to_string(::getpid()) + "-" + std::to_string(n++)))
                .string();
  }
  ~TempFile() { std::filesystem::remove(path_); }
  void write(const std::string& text) const {
    const std::string tmp = path_ + ".tmp";
    std::ofstream(tmp) << text;
    std::filesystem::rename(tmp, path_);  // a reload never sees half a file
  }
  const std::string& path() const { return path_; }

 private:
  std::string path_;
};

std::string config_text(const std::string& shm, const std::string& model, uint64_t seed = 1,
                        const std::string& extra = "") {
  return "[audio]\nsource = \"sim:babble:2\"\n[model]\npath = \"" + model +
         "\"\nseed = " + std::to_string(seed) + "\n[shm]\nname = \"" + shm +
         "\"\n[daemon]\nstatus_interval_ms = 200\nlog_level = \"info\"\n" + extra;
}

bool segment_exists(const std::string& name) {
  const int fd = ::shm_open(name.c_str(), O_RDONLY, 0);
  if (fd >= 0) ::close(fd);
  return fd >= 0;
}

// The number under `key` in the last JSON line that has it, or -1.
double last_json_number(const std::string& text, const std::string& key) {
  return testing::json_number(text, key, /*last=*/true);
}

std::unique_ptr<Child> start_daemon(const std::vector<std::string>& args,
                                    const std::vector<std::string>& env = {}) {
  auto c = Child::spawn(kDaemon, args, env);
  EXPECT_TRUE(c);
  if (c) {
    EXPECT_TRUE(c->wait_for_output("\"event\":\"status\"", 30s)) << c->err();
  }
  return c;
}

std::vector<std::string> sim_daemon_args(const std::string& shm) {
  return {"--audio",       "sim:babble:2",         "--model", testing::kDeviceModel, "--shm", shm,
          "--json-status", "--status-interval-ms", "200"};
}

TEST(Meshtalkd, HelpListsTheFlagsAndExitsZero) {
  auto sut = Child::spawn(kDaemon, {"--help"});
  ASSERT_TRUE(sut);
  EXPECT_EQ(sut->wait(), 0);
  EXPECT_THAT(sut->out(), HasSubstr("--check-config"));
  EXPECT_THAT(sut->out(), HasSubstr("--max-latency-ms"));
}

TEST(Meshtalkd, VersionIsTheProjectsVersion) {
  auto sut = Child::spawn(kDaemon, {"--version"});
  ASSERT_TRUE(sut);
  EXPECT_EQ(sut->wait(), 0);
  EXPECT_EQ(sut->out(), std::string("meshtalkd ") + mt::kVersion + "\n");
}

TEST(Meshtalkd, AnUnknownFlagIsAUsageErrorNamingIt) {
  auto sut = Child::spawn(kDaemon, {"--model", "m.pt", "--bogus"});
  ASSERT_TRUE(sut);
  EXPECT_EQ(sut->wait(), 2);
  EXPECT_THAT(sut->err(), HasSubstr("unknown flag --bogus"));
}

TEST(Meshtalkd, CheckConfigAcceptsAGoodConfigurationAndSaysWhatItWouldRun) {
  TempFile f("good");
  f.write(config_text(testing::unique_segment("check"), testing::kDeviceModel, 1,
                      "[gpio]\nchip = \"sim\"\n"));
  auto sut = Child::spawn(kDaemon, {"--config", f.path(), "--check-config"});
  ASSERT_TRUE(sut);
  EXPECT_EQ(sut->wait(), 0) << sut->err();
  EXPECT_THAT(sut->out(), HasSubstr("configuration OK"));
  EXPECT_THAT(sut->out(), HasSubstr("model_int8.mtd (int8, native, "));
  EXPECT_THAT(sut->out(), HasSubstr("meshtalkd-sim"));
}

// Issue 20: the senders and the weights are part of what --check-config says it would run, and
// one that cannot work is a configuration problem naming it.
TEST(Meshtalkd, CheckConfigListsTheWeightsAndTheSendersAndRefusesOneThatCannotWork) {
  TempFile f("outputs");
  f.write(config_text(testing::unique_segment("check-out"), testing::kDeviceModel, 1,
                      "[output.livelink]\nenabled = true\nport = 45678\nsubject = \"face\"\n"));
  auto sut = Child::spawn(kDaemon, {"--config", f.path(), "--check-config"});
  ASSERT_TRUE(sut);
  EXPECT_EQ(sut->wait(), 0) << sut->err();
  EXPECT_THAT(sut->out(), HasSubstr("67 weights"));
  EXPECT_THAT(sut->out(), HasSubstr("Live Link Face to 127.0.0.1:45678 (subject face)"));
  auto both = Child::spawn(
      kDaemon, {"--config", f.path(), "--check-config", "--osc", "--osc-protocol", "vrchat"});
  ASSERT_TRUE(both);
  EXPECT_EQ(both->wait(), 0) << both->err();
  EXPECT_THAT(both->out(), HasSubstr("; OSC VRChat Unified Expressions (/avatar/parameters/v2/) to "
                                     "127.0.0.1:9000, 96 shapes in 96 datagrams a frame"));
  auto unresolved = Child::spawn(
      kDaemon, {"--config", f.path(), "--check-config", "--livelink-address", "no.such.invalid"});
  ASSERT_TRUE(unresolved);
  EXPECT_EQ(unresolved->wait(), 1);
  EXPECT_THAT(unresolved->err(), HasSubstr("output.livelink: address 'no.such.invalid'"));
}

// meshtalkd links no libtorch: a TorchScript file is refused with the way to a device file.
TEST(Meshtalkd, ATorchScriptModelFileIsRefusedNamingTheDeviceFileToMake) {
  for (const std::string& model : {testing::kFloatModel, testing::kInt8Model}) {
    TempFile f("torchscript");
    f.write(config_text(testing::unique_segment("ts"), model, 1));
    auto sut = Child::spawn(kDaemon, {"--config", f.path(), "--check-config"});
    ASSERT_TRUE(sut);
    EXPECT_EQ(sut->wait(), 1);
    EXPECT_THAT(sut->err(), HasSubstr(model + ": not a device model file"));
    EXPECT_THAT(sut->err(), HasSubstr("meshtalk-lab model device"));
  }
}

TEST(Meshtalkd, CheckConfigNamesTheFileLineAndKeyOfABadOne) {
  TempFile typo("typo");
  typo.write("[audio]\nsource = \"sim:silence\"\n[model]\npaht = \"m.pt\"\n");
  TempFile missing("missing");
  missing.write(config_text("/mt-x", "/nonexistent/model.pt"));

  auto t = Child::spawn(kDaemon, {"--config", typo.path(), "--check-config"});
  auto m = Child::spawn(kDaemon, {"--config", missing.path(), "--check-config"});
  ASSERT_TRUE(t && m);

  EXPECT_EQ(t->wait(), 1);
  EXPECT_THAT(t->err(), HasSubstr(typo.path() + ":4: model.paht: unknown key"));
  EXPECT_EQ(m->wait(), 1);
  EXPECT_THAT(m->err(), HasSubstr("/nonexistent/model.pt"));
}

TEST(Meshtalkd, PrintConfigShowsTheFileWithTheFlagsOverIt) {
  TempFile f("print");
  f.write(config_text("/mt-print", testing::kDeviceModel, 4));
  auto sut = Child::spawn(kDaemon, {"--config", f.path(), "--seed", "9", "--print-config"});
  ASSERT_TRUE(sut);
  EXPECT_EQ(sut->wait(), 0) << sut->err();
  EXPECT_THAT(sut->out(), HasSubstr("seed = 9"));
  EXPECT_THAT(sut->out(), HasSubstr("name = \"/mt-print\""));
}

TEST(Meshtalkd, SigtermStopsCleanlyUnlinksTheSegmentAndExitsZero) {
  const std::string shm = testing::unique_segment("term");
  auto sut = start_daemon(sim_daemon_args(shm));
  ASSERT_TRUE(sut);
  ASSERT_TRUE(
      testing::eventually([&] { return last_json_number(sut->out(), "frames") > 10; }, 10s));
  EXPECT_TRUE(segment_exists(shm));

  sut->signal(SIGTERM);

  EXPECT_EQ(sut->wait(), 0) << sut->err();
  EXPECT_FALSE(segment_exists(shm));
  EXPECT_THAT(sut->out(), HasSubstr("\"event\":\"exit\""));
  // The exit line still has the inference thread's CPU time (its clock ends with it).
  EXPECT_GT(last_json_number(sut->out(), "inference_cpu_ms"), 0) << sut->out();
  EXPECT_THAT(sut->err(), HasSubstr("stopping on SIGTERM"));
}

// ---- SIGTERM in every state ends the process within 2 s, exit 0 (issue 21) -----------------
// (The states only a test inside the process can make — a reload that never finishes, a
// model far slower than real time, a read() that never returns — are DaemonStop in
// daemon_faults_test.cpp.)

constexpr auto kStopLimit = 2000ms;

// SIGTERM, then the milliseconds until the process has exited; its exit code in *code.
long sigterm_to_exit_ms(Child& c, int* code) {
  const auto t0 = std::chrono::steady_clock::now();
  c.signal(SIGTERM);
  *code = c.wait(10s);
  return static_cast<long>(
      std::chrono::duration_cast<std::chrono::milliseconds>(std::chrono::steady_clock::now() - t0)
          .count());
}

void expect_stops_in_time(Child& c, const std::string& state) {
  int code = -1;
  const long ms = sigterm_to_exit_ms(c, &code);
  EXPECT_EQ(code, 0) << state << "\n" << c.err();
  EXPECT_LE(ms, kStopLimit.count()) << state << ": " << ms << " ms";
  EXPECT_THAT(c.out(), HasSubstr("\"event\":\"exit\"")) << state;
  ::testing::Test::RecordProperty("stop_ms_" + state, static_cast<int>(ms));
}

TEST(MeshtalkdStop, SigtermWhileTheSourceStallsEndsItWithinTwoSeconds) {
  std::vector<std::string> args = sim_daemon_args(testing::unique_segment("stop-stall"));
  args.insert(args.end(), {"--faults", "stall@0.5+1000"});
  auto sut = start_daemon(args);
  ASSERT_TRUE(sut);
  ASSERT_TRUE(
      testing::eventually([&] { return last_json_number(sut->out(), "frames_degraded") > 5; }, 10s))
      << "the stall is bridged with silence";

  expect_stops_in_time(*sut, "stalled");
}

TEST(MeshtalkdStop, SigtermWhileWaitingForAnAbsentMicrophoneEndsItWithinTwoSeconds) {
  std::vector<std::string> args = sim_daemon_args(testing::unique_segment("stop-absent"));
  args[1] = "alsa:hw:9,0";  // "hw" is defined, card 9 is not there: waited for
  auto sut = start_daemon(args);
  ASSERT_TRUE(sut);
  ASSERT_TRUE(testing::eventually(
      [&] { return sut->err().find("waiting for it to come back") != std::string::npos; }, 10s))
      << sut->err();

  expect_stops_in_time(*sut, "absent");
}

TEST(MeshtalkdStop, SigtermWhileMutedEndsItWithinTwoSeconds) {
  std::vector<std::string> args = sim_daemon_args(testing::unique_segment("stop-muted"));
  args.insert(args.end(), {"--gpio", "sim"});
  auto sut = start_daemon(args);
  ASSERT_TRUE(sut);
  sut->signal(SIGUSR1);
  ASSERT_TRUE(testing::eventually(
      [&] { return sut->out().find("\"state\":\"muted\"") != std::string::npos; }, 10s));

  expect_stops_in_time(*sut, "muted");
}

// The reload loads another model; SIGTERM follows its log line at once, mostly while it loads.
TEST(MeshtalkdStop, SigtermJustAfterASighupReloadBeganEndsItWithinTwoSeconds) {
  const std::string shm = testing::unique_segment("stop-reload");
  TempFile f("stop-reload");
  f.write(config_text(shm, testing::kDeviceModel, 1));
  auto sut = start_daemon({"--config", f.path(), "--json-status"});
  ASSERT_TRUE(sut);
  f.write(config_text(shm, testing::kDeviceModel, 1));
  sut->signal(SIGHUP);
  ASSERT_TRUE(testing::eventually(
      [&] { return sut->err().find("SIGHUP: reloading") != std::string::npos; }, 10s))
      << sut->err();

  expect_stops_in_time(*sut, "reloading");
}

TEST(Meshtalkd, SighupReloadsTheFileAndABadOneKeepsTheRunningModel) {
  const std::string shm = testing::unique_segment("hup");
  TempFile f("hup");
  f.write(config_text(shm, testing::kDeviceModel, 1));
  auto sut = start_daemon({"--config", f.path(), "--json-status"});
  ASSERT_TRUE(sut);

  f.write(config_text(shm, testing::kDeviceModel, 2));
  sut->signal(SIGHUP);
  ASSERT_TRUE(
      testing::eventually([&] { return last_json_number(sut->out(), "reloads") == 1; }, 20s))
      << sut->err();
  f.write(config_text(shm, "/nonexistent/new-model.pt", 2));
  sut->signal(SIGHUP);
  ASSERT_TRUE(testing::eventually(
      [&] { return last_json_number(sut->out(), "reloads_refused") == 1; }, 20s))
      << sut->err();
  const double frames = last_json_number(sut->out(), "frames");
  ASSERT_TRUE(testing::eventually(
      [&] { return last_json_number(sut->out(), "frames") > frames + 10; }, 10s))
      << "the old model keeps running";
  sut->signal(SIGTERM);

  EXPECT_EQ(sut->wait(), 0);
  EXPECT_THAT(sut->err(), HasSubstr("reload refused"));
  EXPECT_THAT(sut->err(), HasSubstr("/nonexistent/new-model.pt"));
}

// Issue 20: the senders' keys reload: SIGHUP turns a VMC sender into a VRChat one elsewhere.
TEST(Meshtalkd, SighupReplacesTheOscSender) {
  mt::testing::OscReceiver vmc, vrchat;
  const std::string shm = testing::unique_segment("hup-osc");
  TempFile f("hup-osc");
  f.write(config_text(shm, testing::kDeviceModel, 1,
                      "[output.osc]\nenabled = true\nport = " + std::to_string(vmc.port()) + "\n"));
  auto sut = start_daemon({"--config", f.path(), "--json-status"});
  ASSERT_TRUE(sut);
  vmc.receive(53);
  ASSERT_GE(vmc.messages.size(), 53u) << sut->err();
  EXPECT_EQ(vmc.messages[0].path, "/VMC/Ext/Blend/Val");

  f.write(config_text(shm, testing::kDeviceModel, 1,
                      "[output.osc]\nenabled = true\nprotocol = \"vrchat\"\nport = " +
                          std::to_string(vrchat.port()) + "\n"));
  sut->signal(SIGHUP);
  ASSERT_TRUE(
      testing::eventually([&] { return last_json_number(sut->out(), "reloads") == 1; }, 20s))
      << sut->err();
  vrchat.receive(96);
  ASSERT_GE(vrchat.messages.size(), 96u) << sut->err();
  EXPECT_EQ(vrchat.messages[0].path.rfind("/avatar/parameters/v2/", 0), 0u);
  sut->signal(SIGTERM);
  EXPECT_EQ(sut->wait(), 0);
}

TEST(Meshtalkd, NotifiesSystemdOfReadyStatusWatchdogAndStopping) {
  const std::string path = "/tmp/mt-notify-" + std::to_string(::getpid()) + ".sock";
  ::unlink(path.c_str());
  const int sock = ::socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC, 0);
  ASSERT_GE(sock, 0);
  sockaddr_un addr{};
  addr.sun_family = AF_UNIX;
  std::snprintf(addr.sun_path, sizeof addr.sun_path, "%s", path.c_str());
  ASSERT_EQ(::bind(sock, reinterpret_cast<sockaddr*>(&addr), sizeof addr), 0);
  timeval tv{0, 100000};
  ::setsockopt(sock, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
  std::vector<std::string> messages;
  auto receive = [&] {
    char buf[512];
    for (ssize_t n; (n = ::recv(sock, buf, sizeof buf, 0)) > 0;)
      messages.emplace_back(buf, static_cast<std::size_t>(n));
  };
  const std::string shm = testing::unique_segment("notify");
  auto sut = start_daemon(sim_daemon_args(shm), {"NOTIFY_SOCKET=" + path, "WATCHDOG_USEC=400000"});
  ASSERT_TRUE(sut);

  const auto until = std::chrono::steady_clock::now() + 1500ms;
  while (std::chrono::steady_clock::now() < until) receive();
  sut->signal(SIGTERM);
  EXPECT_EQ(sut->wait(), 0);
  receive();
  ::close(sock);
  ::unlink(path.c_str());

  auto index_of = [&](const std::string& text) -> long {
    for (std::size_t i = 0; i < messages.size(); ++i)
      if (messages[i].find(text) != std::string::npos) return static_cast<long>(i);
    return -1;
  };
  const long watchdogs = std::count(messages.begin(), messages.end(), "WATCHDOG=1");
  ASSERT_GE(index_of("READY=1"), 0);
  EXPECT_GE(index_of("STATUS=capturing, "), 0);
  EXPECT_GE(watchdogs, 3) << "every 200 ms (half of WATCHDOG_USEC) for 1.5 s";
  ASSERT_GE(index_of("STOPPING=1"), 0);
  EXPECT_LT(index_of("READY=1"), index_of("STOPPING=1"));
}

TEST(Meshtalkd, ASecondDaemonOnTheSameSegmentIsRefusedNamingThePid) {
  const std::string shm = testing::unique_segment("second");
  auto first = start_daemon(sim_daemon_args(shm));
  ASSERT_TRUE(first);

  auto second = Child::spawn(kDaemon, sim_daemon_args(shm));
  ASSERT_TRUE(second);

  EXPECT_EQ(second->wait(), 1);
  EXPECT_THAT(second->err(),
              HasSubstr("already published by writer pid " + std::to_string(first->pid())));
  const double frames = last_json_number(first->out(), "frames");
  EXPECT_TRUE(
      testing::eventually([&] { return last_json_number(first->out(), "frames") > frames; }, 10s))
      << "the first one is undisturbed";
  first->signal(SIGTERM);
  EXPECT_EQ(first->wait(), 0);
}

TEST(Meshtalkd, WatchShowsTheDaemonsStatisticsFromTheSegmentHeader) {
  const std::string shm = testing::unique_segment("watch");
  auto daemon = start_daemon(sim_daemon_args(shm));
  ASSERT_TRUE(daemon);

  auto sut = Child::spawn(
      MESHTALK_BIN, {"watch", "--shm", shm, "--frames", "40", "--json", "--wait-ms", "20000"});
  ASSERT_TRUE(sut);
  EXPECT_EQ(sut->wait(), 0) << sut->err();
  daemon->signal(SIGTERM);
  EXPECT_EQ(daemon->wait(), 0);

  const std::string json = sut->out();
  EXPECT_EQ(last_json_number(json, "frames"), 40);
  EXPECT_EQ(last_json_number(json, "missed"), 0) << json;
  EXPECT_GE(last_json_number(json, "frames_published"), 40);
  EXPECT_EQ(last_json_number(json, "frames_dropped"), 0);
  EXPECT_EQ(last_json_number(json, "audio_overruns"), 0);
  EXPECT_GT(last_json_number(json, "latency_ms_p50"), 100);  // the model's look-ahead
  EXPECT_GE(last_json_number(json, "latency_ms_p99"), last_json_number(json, "latency_ms_p50"));
}

TEST(Meshtalkd, WithASimulatedChipSigusr1FlipsMuteAndSigusr2TheWearSensor) {
  const std::string shm = testing::unique_segment("usr");
  std::vector<std::string> args = sim_daemon_args(shm);
  args.insert(args.end(), {"--gpio", "sim"});
  auto sut = start_daemon(args);
  ASSERT_TRUE(sut);
  ASSERT_THAT(sut->out(), HasSubstr("\"led\":true"));

  sut->signal(SIGUSR1);
  EXPECT_TRUE(testing::eventually(
      [&] { return sut->out().find("\"state\":\"muted\"") != std::string::npos; }, 10s));
  sut->signal(SIGUSR2);
  EXPECT_TRUE(testing::eventually(
      [&] { return sut->out().find("\"state\":\"idle\"") != std::string::npos; }, 10s));
  sut->signal(SIGTERM);

  EXPECT_EQ(sut->wait(), 0);
  EXPECT_THAT(sut->out(), HasSubstr("\"led\":false"));
}

TEST(Meshtalkd, AFiniteFileSourceEndsTheDaemonWithExitZero) {
  const std::string shm = testing::unique_segment("file");
  // 1.4 s of a real voice (alsa-utils, which scripts/setup.sh installs).
  auto sut =
      Child::spawn(kDaemon, {"--audio", "sim:/usr/share/sounds/alsa/Front_Center.wav", "--model",
                             testing::kDeviceModel, "--shm", shm, "--json-status"});
  ASSERT_TRUE(sut);

  EXPECT_EQ(sut->wait(60s), 0) << sut->err();

  EXPECT_THAT(sut->out(), HasSubstr("\"event\":\"exit\""));
  EXPECT_GT(last_json_number(sut->out(), "frames"), 30);
  EXPECT_FALSE(segment_exists(shm));
}

}  // namespace
}  // namespace mt::daemon
