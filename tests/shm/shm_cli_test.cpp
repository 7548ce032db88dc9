// The `meshtalk` command line, run as a subprocess against writers in this test.
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <poll.h>
#include <signal.h>
#include <sys/wait.h>

#include <OpenMesh/Core/IO/MeshIO.hh>
#include <OpenMesh/Core/Mesh/TriMesh_ArrayKernelT.hh>
#include <atomic>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <future>
#include <optional>
#include <regex>
#include <sstream>
#include <thread>

#include "../support/subprocess.h"
#include "mt/core/clock.h"
#include "mt/core/version.h"
#include "shm_test_util.h"

namespace mt::shm {
namespace {

using testing::frame_positions;
using testing::grid_options;
using ::testing::HasSubstr;
using testing::unique_name;

using mt::testing::Outcome;

// Runs build/bin/meshtalk with `args` (tests/support/subprocess.h); sends SIGINT after
// `interrupt_after` when given; killed after 30 s.
Outcome meshtalk(const std::vector<std::string>& args,
                 std::optional<std::chrono::milliseconds> interrupt_after = std::nullopt) {
  return mt::testing::run_program(MESHTALK_BIN, args, std::chrono::seconds(30), interrupt_after);
}

// The number under `key` in a one-line JSON object, or -1.
double json_number(const std::string& json, const std::string& key) {
  std::smatch m;
  if (!std::regex_search(json, m, std::regex("\"" + key + "\":(-?[0-9.e+-]+)"))) return -1;
  return std::stod(m[1]);
}

// Publishes frames from another thread until stopped, every `period`, skipping the numbers
// in [skip_from, skip_to).
// Longer than `meshtalk` takes to start on a loaded machine under the sanitizers (it loads
// libtorch for its model commands): tests that must see a reader attached before the first
// frame start it with --wait-ms and create the segment after this.
constexpr std::chrono::milliseconds kWatchStartup{4000};

// The weights Publisher sends with frame f: weight j is (f % 100) / 100 for j = 0, else j / 10.
std::vector<float> frame_weights(uint64_t f, uint32_t count) {
  std::vector<float> w(count);
  for (uint32_t j = 0; j < count; ++j)
    w[j] = j == 0 ? static_cast<float>(f % 100) / 100.0f : static_cast<float>(j) / 10.0f;
  return w;
}

class Publisher {
 public:
  Publisher(Writer& w, std::chrono::milliseconds period, uint64_t skip_from = 0,
            uint64_t skip_to = 0)
      : thread_([&w, period, skip_from, skip_to, this] {
          for (uint64_t f = 0; !stop_.load(); ++f) {
            if (f >= skip_from && f < skip_to) continue;
            const uint32_t flags = f % 2 == 0 ? MT_SHM_FLAG_SPEECH : MT_SHM_FLAG_SILENCE;
            (void)w.publish({f, monotonic_now_ns(), flags}, frame_positions(f, w.vertex_count()),
                            frame_weights(f, w.weight_count()));
            std::this_thread::sleep_for(period);
          }
        }) {}
  ~Publisher() {
    stop_ = true;
    thread_.join();
  }

 private:
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

TEST(MeshtalkCli, HelpListsCommandsAndExitsZero) {
  const Outcome top = meshtalk({"--help"});
  const Outcome watch = meshtalk({"watch", "--help"});
  EXPECT_EQ(top.exit_code, 0);
  EXPECT_THAT(top.out, HasSubstr("watch"));
  EXPECT_THAT(top.out, HasSubstr("record"));
  EXPECT_THAT(top.out, HasSubstr("bench"));
  EXPECT_EQ(watch.exit_code, 0);
  EXPECT_THAT(watch.out, HasSubstr("--shm NAME"));
}

TEST(MeshtalkCli, VersionIsTheProjectsVersion) {
  const Outcome sut = meshtalk({"--version"});
  EXPECT_EQ(sut.exit_code, 0);
  EXPECT_EQ(sut.out, std::string("meshtalk ") + mt::kVersion + "\n");
}

TEST(MeshtalkCli, UnknownFlagIsRejectedByName) {
  const Outcome sut = meshtalk({"watch", "--shm", "/x", "--bogus"});
  EXPECT_EQ(sut.exit_code, 2);
  EXPECT_THAT(sut.err, HasSubstr("unknown flag --bogus"));
}

TEST(MeshtalkCli, UnparsableValueIsRejectedNamingFlagAndValue) {
  const Outcome sut = meshtalk({"watch", "--shm", "/x", "--frames", "ten"});
  EXPECT_EQ(sut.exit_code, 2);
  EXPECT_THAT(sut.err, HasSubstr("'ten'"));
  EXPECT_THAT(sut.err, HasSubstr("--frames"));
}

TEST(MeshtalkCli, MissingRequiredFlagAndUnknownCommandAreUsageErrors) {
  EXPECT_EQ(meshtalk({"watch"}).exit_code, 2);
  EXPECT_THAT(meshtalk({"watch"}).err, HasSubstr("--shm"));
  EXPECT_EQ(meshtalk({"frobnicate"}).exit_code, 2);
  EXPECT_EQ(meshtalk({"record", "--shm", "/x", "--out", "/tmp", "--format", "stl"}).exit_code, 2);
}

TEST(MeshtalkCli, WatchWithoutSegmentSaysSoAndFails) {
  const std::string name = unique_name("cli-none");
  const Outcome sut = meshtalk({"watch", "--shm", name, "--json"});
  EXPECT_NE(sut.exit_code, 0);
  EXPECT_THAT(sut.err, HasSubstr("no segment " + name + ": is the daemon running?"));
  EXPECT_EQ(sut.out, "");
}

TEST(MeshtalkCli, WatchWaitsForASegmentThatAppearsLaterAndGivesUpNamingTheWait) {
  const std::string name = unique_name("cli-late");
  const auto start = std::chrono::steady_clock::now();
  const Outcome absent = meshtalk({"watch", "--shm", name, "--wait-ms", "300"});
  EXPECT_GE(std::chrono::steady_clock::now() - start, std::chrono::milliseconds(300));
  EXPECT_EQ(absent.exit_code, 1);
  EXPECT_THAT(absent.err,
              HasSubstr("no segment " + name + ": is the daemon running? (waited 300 ms)"));

  auto watcher = std::async(std::launch::async, [&] {
    return meshtalk({"watch", "--shm", name, "--frames", "1", "--json", "--wait-ms", "20000"});
  });
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  auto writer = Writer::create(grid_options(name));
  ASSERT_TRUE(writer.ok()) << writer.error().message();
  Publisher publisher(**writer, std::chrono::milliseconds(20));
  const Outcome sut = watcher.get();
  EXPECT_EQ(sut.exit_code, 0) << sut.err;
  EXPECT_EQ(json_number(sut.out, "frames"), 1);
}

TEST(MeshtalkCli, WatchFailsWhenNoFrameArrivesInTime) {
  const std::string name = unique_name("cli-quiet");
  auto writer = Writer::create(grid_options(name));
  ASSERT_TRUE(writer.ok());
  const Outcome sut = meshtalk({"watch", "--shm", name, "--timeout-ms", "200", "--json"});
  EXPECT_EQ(sut.exit_code, 1);
  EXPECT_THAT(sut.err, HasSubstr("no frame from " + name + " within 200 ms"));
  EXPECT_EQ(json_number(sut.out, "frames"), 0);
}

// Issue 21, item 7: the segment of a killed writer still says LIVE; watch must say the writer
// is gone, not time out waiting for frames.
TEST(MeshtalkCli, WatchOfAKilledWritersSegmentSaysTheWriterIsGone) {
  const std::string name = unique_name("cli-gone");
  int ready[2];
  ASSERT_EQ(::pipe(ready), 0);
  const pid_t child = ::fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    auto w = Writer::create(grid_options(name));
    const char byte = w.ok() ? 'y' : 'n';
    (void)!::write(ready[1], &byte, 1);
    for (;;) ::pause();
  }
  char byte = 0;
  ASSERT_EQ(::read(ready[0], &byte, 1), 1);
  ASSERT_EQ(byte, 'y');
  ::kill(child, SIGKILL);
  ::waitpid(child, nullptr, 0);
  ::close(ready[0]);
  ::close(ready[1]);

  const Outcome sut = meshtalk({"watch", "--shm", name, "--timeout-ms", "5000", "--json"});

  EXPECT_EQ(sut.exit_code, 1);
  EXPECT_THAT(sut.err, HasSubstr("gone"));
  EXPECT_THAT(sut.err, HasSubstr("pid " + std::to_string(child)));
  EXPECT_THAT(sut.err, ::testing::Not(HasSubstr("within 5000 ms")));
}

TEST(MeshtalkCli, WatchJsonCountsFramesAndGaps) {
  const std::string name = unique_name("cli-watch");
  // Frames 0, 1, 2, ... every 50 ms with 40..44 left out: 60 frames seen means 5 missed.
  // The pace leaves a loaded CI machine (sanitizer builds, tests in parallel) time to keep up:
  // a reader that falls a frame behind reads the latest and counts the skipped ones as missed.
  auto run = std::async(std::launch::async, [&] {
    return meshtalk({"watch", "--shm", name, "--frames", "60", "--json", "--timeout-ms", "5000",
                     "--wait-ms", "30000"});
  });
  // watch must be attached before frame 0. It starts slowly (meshtalk loads libtorch: seconds
  // under the sanitizers), so create the segment only once it is surely waiting for it; it
  // then attaches within its 20 ms polling interval.
  std::this_thread::sleep_for(kWatchStartup);
  auto writer = Writer::create(grid_options(name));
  ASSERT_TRUE(writer.ok());
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  Publisher publisher(**writer, std::chrono::milliseconds(50), 40, 45);

  const Outcome sut = run.get();

  EXPECT_EQ(sut.exit_code, 0) << sut.err;
  EXPECT_EQ(json_number(sut.out, "frames"), 60);
  EXPECT_EQ(json_number(sut.out, "missed"), 5) << sut.out;
  EXPECT_EQ(json_number(sut.out, "restarts"), 0);
  EXPECT_EQ(json_number(sut.out, "vertex_count"), 64);
  EXPECT_EQ(json_number(sut.out, "flags_speech"), 30);
  EXPECT_GT(json_number(sut.out, "fps"), 10);  // 20 frames a second published
  EXPECT_GE(json_number(sut.out, "age_ms_p50"), 0);
  EXPECT_GE(json_number(sut.out, "age_ms_p99"), json_number(sut.out, "age_ms_p50"));
  EXPECT_GE(json_number(sut.out, "torn_retries"), 0);
  EXPECT_EQ(std::count(sut.out.begin(), sut.out.end(), '\n'), 1) << "exactly one JSON line";
}

TEST(MeshtalkCli, WatchJsonReportsTheWritersStatisticsFromTheHeader) {
  const std::string name = unique_name("cli-stats");
  auto writer = Writer::create(grid_options(name));
  ASSERT_TRUE(writer.ok());
  WriterStats stats;
  stats.frames_dropped = 3;
  stats.audio_overruns = 2;
  stats.latency_p50_us = 140'500;
  stats.latency_p99_us = 180'250;
  (*writer)->set_stats(stats);
  Publisher publisher(**writer, std::chrono::milliseconds(20));

  const Outcome sut =
      meshtalk({"watch", "--shm", name, "--frames", "5", "--json", "--timeout-ms", "5000"});

  EXPECT_EQ(sut.exit_code, 0) << sut.err;
  EXPECT_GE(json_number(sut.out, "frames_published"), 5);
  EXPECT_EQ(json_number(sut.out, "frames_dropped"), 3);
  EXPECT_EQ(json_number(sut.out, "audio_overruns"), 2);
  EXPECT_DOUBLE_EQ(json_number(sut.out, "latency_ms_p50"), 140.5);
  EXPECT_DOUBLE_EQ(json_number(sut.out, "latency_ms_p99"), 180.25);
  const Outcome human = meshtalk({"watch", "--shm", name, "--frames", "3", "--timeout-ms", "5000"});
  EXPECT_THAT(human.out,
              HasSubstr("3 dropped, 2 audio overruns, latency p50 140.5 ms p99 180.2 ms"));
}

TEST(MeshtalkCli, WatchFollowsARestartedWriter) {
  const std::string name = unique_name("cli-restart");
  auto run = std::async(std::launch::async, [&] {
    return meshtalk({"watch", "--shm", name, "--frames", "20", "--json", "--timeout-ms", "5000",
                     "--wait-ms", "30000"});
  });
  // As in WatchJsonCountsFramesAndGaps: the segment appears once watch is waiting for it, and
  // a pace slow enough for a loaded machine keeps missed at 0.
  std::this_thread::sleep_for(kWatchStartup);
  auto writer = Writer::create(grid_options(name));
  ASSERT_TRUE(writer.ok());
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  for (uint64_t f = 0; f < 10; ++f) {
    ASSERT_TRUE((*writer)->publish({f, monotonic_now_ns(), 0}, frame_positions(f, 64)).ok());
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  writer->reset();
  auto again = Writer::create(grid_options(name));
  ASSERT_TRUE(again.ok());
  Publisher publisher(**again, std::chrono::milliseconds(50));

  const Outcome sut = run.get();

  EXPECT_EQ(sut.exit_code, 0) << sut.err;
  EXPECT_EQ(json_number(sut.out, "frames"), 20);
  EXPECT_EQ(json_number(sut.out, "restarts"), 1) << sut.out;
  EXPECT_EQ(json_number(sut.out, "missed"), 0) << sut.out;
}

TEST(MeshtalkCli, WatchStopsOnSigintAndStillSummarises) {
  const std::string name = unique_name("cli-sigint");
  auto writer = Writer::create(grid_options(name));
  ASSERT_TRUE(writer.ok());
  Publisher publisher(**writer, std::chrono::milliseconds(10));

  // The signal must come after watch has installed its handler: meshtalk loads libtorch (for
  // its model commands) at start-up, which takes a second or more on a loaded machine.
  const Outcome sut =
      meshtalk({"watch", "--shm", name, "--json", "--timeout-ms", "-1"}, kWatchStartup);

  EXPECT_EQ(sut.exit_code, 0) << sut.err;
  EXPECT_GT(json_number(sut.out, "frames"), 5);
}

TEST(MeshtalkCli, RecordWritesReadablePlyFilesWithTheSegmentsMesh) {
  const std::string name = unique_name("cli-record");
  const auto dir =
      std::filesystem::temp_directory_path() / ("mt-record-" + std::to_string(::getpid()));
  std::filesystem::remove_all(dir);
  auto writer = Writer::create(grid_options(name, 10, 6));
  ASSERT_TRUE(writer.ok());
  Publisher publisher(**writer, std::chrono::milliseconds(10));

  const Outcome sut = meshtalk(
      {"record", "--shm", name, "--out", (dir / "sub").string(), "--frames", "3", "--json"});

  EXPECT_EQ(sut.exit_code, 0) << sut.err;
  EXPECT_EQ(json_number(sut.out, "frames"), 3);
  std::vector<std::filesystem::path> files;
  for (const auto& e : std::filesystem::directory_iterator(dir / "sub")) files.push_back(e.path());
  ASSERT_EQ(files.size(), 3u);
  for (const auto& f : files) {
    EXPECT_THAT(f.filename().string(), ::testing::MatchesRegex("frame_[0-9]{6}\\.ply"));
    OpenMesh::TriMesh_ArrayKernelT<> mesh;
    ASSERT_TRUE(OpenMesh::IO::read_mesh(mesh, f.string())) << f;
    EXPECT_EQ(mesh.n_vertices(), 60u);
    EXPECT_EQ(mesh.n_faces(), 9u * 5u * 2u);
    const uint64_t frame = std::stoull(f.filename().string().substr(6, 6));
    const auto p = mesh.point(OpenMesh::VertexHandle(7));
    EXPECT_EQ(p[0], testing::expected_coordinate(frame, 21));
    EXPECT_EQ(p[2], testing::expected_coordinate(frame, 23));
  }
  std::filesystem::remove_all(dir);
}

TEST(MeshtalkCli, RecordWritesTheWeightsBesideTheMeshesAsCsv) {
  const std::string name = unique_name("cli-record-weights");
  const auto dir =
      std::filesystem::temp_directory_path() / ("mt-record-w-" + std::to_string(::getpid()));
  std::filesystem::remove_all(dir);
  auto options = grid_options(name);
  options.weight_names = {"jawOpen", "mouthClose", "eyeBlinkLeft"};
  auto writer = Writer::create(options);
  ASSERT_TRUE(writer.ok());
  Publisher publisher(**writer, std::chrono::milliseconds(10));

  const Outcome sut =
      meshtalk({"record", "--shm", name, "--out", dir.string(), "--frames", "4", "--json"});

  EXPECT_EQ(sut.exit_code, 0) << sut.err;
  EXPECT_EQ(json_number(sut.out, "weight_count"), 3);
  std::ifstream csv(dir / "weights.csv");
  std::string line;
  ASSERT_TRUE(std::getline(csv, line));
  EXPECT_EQ(line, "frame,capture_ns,jawOpen,mouthClose,eyeBlinkLeft");
  int rows = 0;
  while (std::getline(csv, line)) {
    std::stringstream fields(line);
    std::string frame, capture, w0, w1, w2;
    ASSERT_TRUE(std::getline(fields, frame, ',') && std::getline(fields, capture, ',') &&
                std::getline(fields, w0, ',') && std::getline(fields, w1, ',') &&
                std::getline(fields, w2, ','))
        << line;
    const auto w = frame_weights(std::stoull(frame), 3);
    EXPECT_EQ(std::stof(w0), w[0]) << line;
    EXPECT_EQ(std::stof(w1), w[1]) << line;
    EXPECT_EQ(std::stof(w2), w[2]) << line;
    EXPECT_GT(std::stoll(capture), 0);
    EXPECT_TRUE(std::filesystem::exists(
        dir / ("frame_" + std::string(6 - frame.size(), '0') + frame + ".ply")))
        << frame;
    ++rows;
  }
  EXPECT_EQ(rows, 4);
  std::filesystem::remove_all(dir);
}

TEST(MeshtalkCli, WatchWeightsShowsTheFramesWeightsByName) {
  const std::string name = unique_name("cli-watch-weights");
  auto options = grid_options(name);
  options.weight_names = {"jawOpen", "mouthClose"};
  auto writer = Writer::create(options);
  ASSERT_TRUE(writer.ok());
  Publisher publisher(**writer, std::chrono::milliseconds(10));

  const Outcome sut = meshtalk(
      {"watch", "--shm", name, "--frames", "5", "--weights", "--json", "--timeout-ms", "5000"});

  EXPECT_EQ(sut.exit_code, 0) << sut.err;
  EXPECT_EQ(json_number(sut.out, "weight_count"), 2);
  EXPECT_THAT(sut.out, HasSubstr("\"weights_mean\":{\"jawOpen\":"));
  EXPECT_THAT(sut.out, HasSubstr("\"mouthClose\":0.1"));
  const Outcome human =
      meshtalk({"watch", "--shm", name, "--frames", "3", "--weights", "--timeout-ms", "5000"});
  EXPECT_EQ(human.exit_code, 0) << human.err;
  EXPECT_THAT(human.out, HasSubstr("weights over 3 frames (mean / largest):"));
  EXPECT_THAT(human.out, HasSubstr("  mouthClose             0.100 / 0.100\n"));
}

TEST(MeshtalkCli, WatchWeightsOfASegmentWithoutSaysSo) {
  const std::string name = unique_name("cli-watch-noweights");
  auto writer = Writer::create(grid_options(name));
  ASSERT_TRUE(writer.ok());
  Publisher publisher(**writer, std::chrono::milliseconds(10));
  const Outcome sut =
      meshtalk({"watch", "--shm", name, "--frames", "2", "--weights", "--timeout-ms", "5000"});
  EXPECT_EQ(sut.exit_code, 0) << sut.err;
  EXPECT_THAT(sut.err, HasSubstr("carries no weights"));
}

TEST(MeshtalkCli, RecordWritesObjOnRequest) {
  const std::string name = unique_name("cli-obj");
  const auto dir =
      std::filesystem::temp_directory_path() / ("mt-obj-" + std::to_string(::getpid()));
  std::filesystem::remove_all(dir);
  auto writer = Writer::create(grid_options(name));
  ASSERT_TRUE(writer.ok());
  Publisher publisher(**writer, std::chrono::milliseconds(10));

  const Outcome sut = meshtalk(
      {"record", "--shm", name, "--out", dir.string(), "--frames", "1", "--format", "obj"});

  EXPECT_EQ(sut.exit_code, 0) << sut.err;
  std::vector<std::filesystem::path> files;
  for (const auto& e : std::filesystem::directory_iterator(dir)) files.push_back(e.path());
  ASSERT_EQ(files.size(), 1u);
  EXPECT_EQ(files[0].extension(), ".obj");
  OpenMesh::TriMesh_ArrayKernelT<> mesh;
  ASSERT_TRUE(OpenMesh::IO::read_mesh(mesh, files[0].string()));
  EXPECT_EQ(mesh.n_vertices(), 64u);
  std::filesystem::remove_all(dir);
}

TEST(MeshtalkCli, RecordIntoAnUnwritablePlaceFailsClearly) {
  const Outcome sut = meshtalk({"record", "--shm", "/x", "--out", "/dev/null/frames"});
  EXPECT_EQ(sut.exit_code, 1);
  EXPECT_THAT(sut.err, HasSubstr("cannot create output folder /dev/null/frames"));
}

TEST(MeshtalkCli, BenchReportsPublishAndReadMedians) {
  const Outcome sut = meshtalk({"bench", "shm", "--iterations", "200", "--json"});
  EXPECT_EQ(sut.exit_code, 0) << sut.err;
  EXPECT_GT(json_number(sut.out, "publish_us"), 0);
  EXPECT_GT(json_number(sut.out, "read_us"), 0);
  EXPECT_EQ(json_number(sut.out, "vertices"), 6706);
}

}  // namespace
}  // namespace mt::shm

// ---- meshtalk feed: the simulated microphone feeding the transport --------------------------

namespace mt::shm {
namespace {

std::string write_grid_ply(const std::string& tag) {
  const auto path = std::filesystem::temp_directory_path() /
                    ("mt-feed-" + tag + "-" + std::to_string(::getpid()) + ".ply");
  OpenMesh::TriMesh_ArrayKernelT<> mesh;
  std::vector<OpenMesh::VertexHandle> v;
  for (int i = 0; i < 16; ++i) v.push_back(mesh.add_vertex({float(i % 4), float(i / 4), 0.0f}));
  const auto tris = testing::grid_triangles(4, 4);
  for (std::size_t t = 0; t < tris.size(); t += 3)
    mesh.add_face(v[tris[t]], v[tris[t + 1]], v[tris[t + 2]]);
  EXPECT_TRUE(OpenMesh::IO::write_mesh(mesh, path.string()));
  return path.string();
}

TEST(MeshtalkFeed, PublishesOneFramePerThirtiethOfASecondOfAudio) {
  const std::string name = unique_name("feed");
  const std::string ply = write_grid_ply("rate");
  auto feeder = std::async(std::launch::async, [&] {
    return meshtalk({"feed", "--audio", "sim:babble:2", "--shm", name, "--mesh", ply, "--seconds",
                     "8", "--json"});
  });
  // watch waits for the feeder to create the segment (its start-up is slow on a loaded machine)
  // and so attaches at an unknown point of the babble. Its phrases last at most 3 s and a pause
  // of at least 0.3 s comes every 4 s, so any 4 s (120 frames) holds both speech and silence;
  // 8 s of audio leave watch 4 s to attach.
  const Outcome sut = meshtalk({"watch", "--shm", name, "--frames", "120", "--json", "--timeout-ms",
                                "3000", "--wait-ms", "30000"});
  const Outcome fed = feeder.get();

  EXPECT_EQ(sut.exit_code, 0) << sut.err;
  EXPECT_EQ(json_number(sut.out, "frames"), 120);
  EXPECT_EQ(json_number(sut.out, "vertex_count"), 16);
  EXPECT_NEAR(json_number(sut.out, "fps"), 30, 3);
  EXPECT_GT(json_number(sut.out, "flags_speech"), 0);   // babble has phrases...
  EXPECT_GT(json_number(sut.out, "flags_silence"), 0);  // ...and pauses
  EXPECT_EQ(fed.exit_code, 0) << fed.err;
  EXPECT_LT(json_number(fed.out, "latency_ms_p50"), 100);
  // The microphone is paced in real time: a feeder starved of CPU for longer than the device
  // buffer (40 ms) overruns, as it would on a headset, and then frames are missing and
  // flagged degraded. Without an overrun every frame of the 8 s must be there.
  if (json_number(fed.out, "overruns") == 0) {
    EXPECT_EQ(json_number(sut.out, "missed"), 0) << sut.out;
    EXPECT_EQ(json_number(sut.out, "flags_degraded"), 0);
    EXPECT_NEAR(json_number(fed.out, "frames"), 240, 1);  // 8 s of audio
  } else {
    EXPECT_GE(json_number(sut.out, "flags_degraded") + json_number(sut.out, "missed"), 1);
  }
  std::filesystem::remove(ply);
}

TEST(MeshtalkFeed, LostAudioLeavesAGapAndFlagsTheNextFrameDegraded) {
  const std::string name = unique_name("feed-faults");
  const std::string ply = write_grid_ply("faults");
  auto feeder = std::async(std::launch::async, [&] {
    return meshtalk({"feed", "--audio", "sim:tone:300", "--shm", name, "--mesh", ply, "--faults",
                     "overrun@1+0.3", "--seconds", "2", "--json"});
  });
  const Outcome sut = meshtalk({"watch", "--shm", name, "--frames", "40", "--json", "--timeout-ms",
                                "3000", "--wait-ms", "30000"});
  const Outcome fed = feeder.get();

  EXPECT_EQ(sut.exit_code, 0) << sut.err;
  EXPECT_GE(json_number(sut.out, "missed"), 8) << sut.out;  // 300 ms = 9 frames
  EXPECT_GE(json_number(sut.out, "flags_degraded"), 1) << sut.out;
  // The injected one; a CPU-starved feeder may overrun once more on its own (see above).
  EXPECT_GE(json_number(fed.out, "overruns"), 1) << fed.out;
  EXPECT_GE(json_number(fed.out, "lost_frames"), 4800 - 320) << fed.out;
  std::filesystem::remove(ply);
}

TEST(MeshtalkFeed, AnUnknownAudioSourceIsNamed) {
  const Outcome sut = meshtalk({"feed", "--audio", "mic0", "--shm", "/x", "--mesh", "/x.ply"});
  EXPECT_EQ(sut.exit_code, 1);
  EXPECT_THAT(sut.err, HasSubstr("'mic0'"));
}

TEST(MeshtalkFeed, AMissingWavFileIsNamed) {
  const std::string ply = write_grid_ply("missing");
  const Outcome sut =
      meshtalk({"feed", "--audio", "sim:/nonexistent/talk.wav", "--shm", "/x", "--mesh", ply});
  EXPECT_EQ(sut.exit_code, 1);
  EXPECT_THAT(sut.err, HasSubstr("/nonexistent/talk.wav"));
  std::filesystem::remove(ply);
}

TEST(MeshtalkFeed, AMissingAlsaDeviceFailsWhenTheConfigurationIsMissing) {
  const std::string ply = write_grid_ply("alsa");
  const Outcome sut = meshtalk({"feed", "--audio", "alsa:mic", "--alsa-config",
                                "/nonexistent/asound.conf", "--shm", "/x", "--mesh", ply});
  EXPECT_EQ(sut.exit_code, 1);
  EXPECT_THAT(sut.err, HasSubstr("/nonexistent/asound.conf"));
  std::filesystem::remove(ply);
}

TEST(MeshtalkFeed, ADeviceThatNeverDeliversEndsASecondsRunNamingTheDevice) {
  // hw:9,0 is a defined ALSA name whose card is absent: the source waits for it with backoff.
  const std::string ply = write_grid_ply("absent");
  const auto t0 = std::chrono::steady_clock::now();
  const Outcome sut = meshtalk({"feed", "--audio", "alsa:hw:9,0", "--seconds", "1", "--shm",
                                unique_name("feed-absent"), "--mesh", ply});
  const auto took = std::chrono::steady_clock::now() - t0;

  EXPECT_EQ(sut.exit_code, 1) << sut.err;
  EXPECT_THAT(sut.err, HasSubstr("alsa:hw:9,0 never delivered any audio"));
  // 1 s of audio plus the 2 s grace, and the start-up of a loaded machine.
  EXPECT_LT(took, std::chrono::seconds(20));
  std::filesystem::remove(ply);
}

}  // namespace
}  // namespace mt::shm
