// libmeshtalk-client against a real writer, and against segments corrupted on purpose.
#include <fcntl.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <sys/file.h>
#include <sys/mman.h>
#include <sys/stat.h>

#include <chrono>
#include <cstring>
#include <functional>
#include <thread>

#include "mt/core/clock.h"
#include "mt/core/posix.h"
#include "shm_test_util.h"

namespace mt::shm {
namespace {

using testing::ClientPtr;
using testing::frame_positions;
using testing::grid_options;
using ::testing::HasSubstr;
using testing::open_client;
using testing::unique_name;

constexpr uint32_t kV = 64;  // grid_options() default: 8 x 8

class ShmClient : public ::testing::Test {
 protected:
  void SetUp() override {
    name_ = unique_name("client");
    auto w = Writer::create(grid_options(name_));
    ASSERT_TRUE(w.ok()) << w.error().to_string();
    writer_ = std::move(*w);
  }
  void publish(uint64_t frame, uint32_t flags = 0) {
    ASSERT_TRUE(
        writer_->publish({frame, monotonic_now_ns(), flags}, frame_positions(frame, kV)).ok());
  }
  std::string name_;
  std::unique_ptr<Writer> writer_;
  std::vector<float> positions_ = std::vector<float>(kV * 3);
};

TEST(ShmClientOpen, MissingSegmentSaysSoByName) {
  const std::string name = unique_name("missing");
  int rc = 0;
  std::string err;
  ClientPtr sut = open_client(name, &rc, &err);
  EXPECT_EQ(sut, nullptr);
  EXPECT_EQ(rc, MT_CLIENT_E_NOENT);
  EXPECT_EQ(err, "no segment " + name + ": is the daemon running?");
}

TEST(ShmClientOpen, MalformedNameIsInvalid) {
  int rc = 0;
  std::string err;
  ClientPtr sut = open_client("no-slash", &rc, &err);
  EXPECT_EQ(rc, MT_CLIENT_E_INVALID);
  EXPECT_THAT(err, HasSubstr("no-slash"));
  mt_client* raw = nullptr;
  EXPECT_EQ(mt_client_open(nullptr, &raw, nullptr, 0), MT_CLIENT_E_INVALID);
  EXPECT_EQ(raw, nullptr);
}

TEST_F(ShmClient, ReportsTheSegmentsProperties) {
  ClientPtr sut = open_client(name_);
  ASSERT_NE(sut, nullptr);
  uint32_t num = 0, den = 0;
  mt_client_fps(sut.get(), &num, &den);
  EXPECT_EQ(mt_client_vertex_count(sut.get()), kV);
  EXPECT_EQ(mt_client_triangle_count(sut.get()), 7u * 7u * 2u);
  EXPECT_EQ(mt_client_slot_count(sut.get()), MT_SHM_DEFAULT_SLOTS);
  EXPECT_EQ(num, 30u);
  EXPECT_EQ(den, 1u);
  EXPECT_EQ(mt_client_generation(sut.get()), writer_->generation());
  EXPECT_EQ(mt_client_writer_pid(sut.get()), ::getpid());
}

TEST_F(ShmClient, CopiesTheTopology) {
  ClientPtr sut = open_client(name_);
  ASSERT_NE(sut, nullptr);
  std::vector<uint32_t> tri(mt_client_triangle_count(sut.get()) * 3);
  ASSERT_EQ(mt_client_copy_topology(sut.get(), tri.data(), tri.size()), MT_CLIENT_OK);
  EXPECT_EQ(tri, testing::grid_triangles(8, 8));
  EXPECT_EQ(mt_client_copy_topology(sut.get(), tri.data(), tri.size() - 1), MT_CLIENT_E_CAPACITY);
}

TEST_F(ShmClient, NothingToReadBeforeTheFirstPublish) {
  ClientPtr sut = open_client(name_);
  ASSERT_NE(sut, nullptr);
  EXPECT_EQ(mt_client_read_latest(sut.get(), positions_.data(), positions_.size(), nullptr),
            MT_CLIENT_E_NO_FRAME);
}

TEST_F(ShmClient, ReadsTheLatestFrameAndItsMetadata) {
  ClientPtr sut = open_client(name_);
  ASSERT_NE(sut, nullptr);
  const int64_t before = monotonic_now_ns();
  for (uint64_t f = 0; f < 10; ++f) publish(f, f == 9 ? MT_SHM_FLAG_SPEECH : 0);
  mt_frame_info info{};

  ASSERT_EQ(mt_client_read_latest(sut.get(), positions_.data(), positions_.size(), &info),
            MT_CLIENT_OK);

  EXPECT_EQ(info.frame_number, 9u);
  EXPECT_EQ(info.flags, MT_SHM_FLAG_SPEECH);
  EXPECT_GE(info.capture_ns, before);
  EXPECT_GE(info.publish_ns, info.capture_ns);
  EXPECT_EQ(testing::first_mismatch(9, positions_), -1);
  EXPECT_EQ(mt_client_torn_retries(sut.get()), 0u);
}

TEST_F(ShmClient, RefusesABufferTooSmall) {
  ClientPtr sut = open_client(name_);
  ASSERT_NE(sut, nullptr);
  publish(0);
  EXPECT_EQ(mt_client_read_latest(sut.get(), positions_.data(), positions_.size() - 1, nullptr),
            MT_CLIENT_E_CAPACITY);
  EXPECT_THAT(mt_client_last_error(sut.get()), HasSubstr("192 floats"));
}

TEST_F(ShmClient, WaitTimesOutWhenNothingNewArrives) {
  ClientPtr sut = open_client(name_);
  ASSERT_NE(sut, nullptr);
  publish(3);
  const auto start = std::chrono::steady_clock::now();
  const int rc =
      mt_client_wait_newer(sut.get(), 3, 50, positions_.data(), positions_.size(), nullptr);
  const auto waited = std::chrono::steady_clock::now() - start;
  EXPECT_EQ(rc, MT_CLIENT_E_TIMEOUT);
  EXPECT_GE(waited, std::chrono::milliseconds(45));
}

TEST_F(ShmClient, WaitReturnsAnOlderLatestAtOnceForAnyFrame) {
  ClientPtr sut = open_client(name_);
  ASSERT_NE(sut, nullptr);
  publish(3);
  mt_frame_info info{};
  ASSERT_EQ(mt_client_wait_newer(sut.get(), MT_CLIENT_ANY_FRAME, 0, positions_.data(),
                                 positions_.size(), &info),
            MT_CLIENT_OK);
  EXPECT_EQ(info.frame_number, 3u);
}

TEST_F(ShmClient, WaitWakesUpWhenTheWriterPublishes) {
  ClientPtr sut = open_client(name_);
  ASSERT_NE(sut, nullptr);
  publish(0);
  std::thread publisher([&] {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
    publish(1);
  });
  mt_frame_info info{};
  const auto start = std::chrono::steady_clock::now();
  const int rc =
      mt_client_wait_newer(sut.get(), 0, 5000, positions_.data(), positions_.size(), &info);
  const auto waited = std::chrono::steady_clock::now() - start;
  publisher.join();
  ASSERT_EQ(rc, MT_CLIENT_OK);
  EXPECT_EQ(info.frame_number, 1u);
  EXPECT_EQ(testing::first_mismatch(1, positions_), -1);
  EXPECT_LT(waited, std::chrono::milliseconds(1000));
}

TEST_F(ShmClient, RestartedWriterIsDetectedAndReopened) {
  ClientPtr sut = open_client(name_);
  ASSERT_NE(sut, nullptr);
  publish(7);
  const uint64_t old_generation = mt_client_generation(sut.get());
  writer_.reset();
  auto again = Writer::create(grid_options(name_));
  ASSERT_TRUE(again.ok());

  const int rc = mt_client_read_latest(sut.get(), positions_.data(), positions_.size(), nullptr);

  EXPECT_EQ(rc, MT_CLIENT_E_RESTARTED);
  EXPECT_THAT(mt_client_last_error(sut.get()), HasSubstr(name_));
  ASSERT_EQ(mt_client_reopen(sut.get()), MT_CLIENT_OK);
  EXPECT_EQ(mt_client_generation(sut.get()), (*again)->generation());
  EXPECT_NE(mt_client_generation(sut.get()), old_generation);
  EXPECT_EQ(mt_client_read_latest(sut.get(), positions_.data(), positions_.size(), nullptr),
            MT_CLIENT_E_NO_FRAME);
}

TEST_F(ShmClient, WaitingReaderLearnsOfAClosedWriterPromptly) {
  ClientPtr sut = open_client(name_);
  ASSERT_NE(sut, nullptr);
  std::thread closer([&] {
    std::this_thread::sleep_for(std::chrono::milliseconds(30));
    writer_.reset();
  });
  const auto start = std::chrono::steady_clock::now();
  const int rc = mt_client_wait_newer(sut.get(), MT_CLIENT_ANY_FRAME, 5000, positions_.data(),
                                      positions_.size(), nullptr);
  closer.join();
  EXPECT_EQ(rc, MT_CLIENT_E_CLOSED);
  EXPECT_LT(std::chrono::steady_clock::now() - start, std::chrono::milliseconds(1000));
  EXPECT_EQ(mt_client_reopen(sut.get()), MT_CLIENT_E_NOENT);
}

TEST(ShmClientApi, StrerrorCoversEveryCode) {
  for (int code = MT_CLIENT_OK; code >= MT_CLIENT_E_WRITER_GONE; --code)
    EXPECT_STRNE(mt_client_strerror(code), "unknown error") << code;
  EXPECT_STREQ(mt_client_strerror(42), "unknown error");
  mt_client_close(nullptr);  // allowed
}

// --- Corrupted segments ------------------------------------------------------------------

// The bytes of a valid segment, taken from a real writer, to be damaged and served under
// another name without a writer.
// The weights valid_image() carries (ABI 2).
const std::vector<std::string> kWeightNames = {"jawOpen", "eyeBlinkLeft"};
const std::vector<float> kWeights = {0.25f, 0.75f};

std::vector<unsigned char> valid_image() {
  const std::string name = unique_name("image");
  auto options = grid_options(name);
  options.weight_names = kWeightNames;
  auto w = Writer::create(options);
  EXPECT_TRUE(w.ok());
  EXPECT_TRUE((*w)->publish({0, 0, 0}, frame_positions(0, kV), kWeights).ok());
  UniqueFd fd(::shm_open(name.c_str(), O_RDONLY, 0));
  std::vector<unsigned char> bytes((*w)->segment_size());
  EXPECT_EQ(::pread(fd.get(), bytes.data(), bytes.size(), 0), static_cast<ssize_t>(bytes.size()));
  return bytes;
}

// Serves `bytes` as segment `name` (mode `mode`), flock()ed as a live writer holds its segment;
// removed when destroyed.
class ForgedSegment {
 public:
  ForgedSegment(const std::string& name, const std::vector<unsigned char>& bytes,
                mode_t mode = 0600)
      : name_(name), fd_(::shm_open(name.c_str(), O_RDWR | O_CREAT | O_EXCL, 0600)) {
    EXPECT_TRUE(fd_.valid());
    EXPECT_EQ(::write(fd_.get(), bytes.data(), bytes.size()), static_cast<ssize_t>(bytes.size()));
    EXPECT_EQ(::fchmod(fd_.get(), mode), 0);
    EXPECT_EQ(::flock(fd_.get(), LOCK_EX | LOCK_NB), 0);
  }
  ~ForgedSegment() { ::shm_unlink(name_.c_str()); }

 private:
  std::string name_;
  UniqueFd fd_;
};

struct Damage {
  const char* what;
  std::function<void(std::vector<unsigned char>&, mt_shm_header&)> apply;
  int expected_code;
  const char* expected_text;
};

void PrintTo(const Damage& d, std::ostream* os) { *os << d.what; }

class ShmClientCorrupt : public ::testing::TestWithParam<Damage> {};

TEST_P(ShmClientCorrupt, IsRefusedWithAClearError) {
  std::vector<unsigned char> bytes = valid_image();
  mt_shm_header h;
  std::memcpy(&h, bytes.data(), sizeof h);
  GetParam().apply(bytes, h);
  if (bytes.size() >= sizeof h) std::memcpy(bytes.data(), &h, sizeof h);
  const std::string name = unique_name("forged");
  ForgedSegment forged(name, bytes);
  int rc = 0;
  std::string err;

  ClientPtr sut = open_client(name, &rc, &err);

  EXPECT_EQ(sut, nullptr);
  EXPECT_EQ(rc, GetParam().expected_code) << err;
  EXPECT_THAT(err, HasSubstr(name));
  EXPECT_THAT(err, HasSubstr(GetParam().expected_text));
}

using Bytes = std::vector<unsigned char>;
using H = mt_shm_header;

// The same damage, found by the in-memory check (the validation mt_client_open() runs on the
// one copy of the header it loads), without a file, an owner or a writer.
TEST_P(ShmClientCorrupt, IsRefusedInMemoryToo) {
  std::vector<unsigned char> bytes = valid_image();
  mt_shm_header h;
  std::memcpy(&h, bytes.data(), sizeof h);
  GetParam().apply(bytes, h);
  if (bytes.size() >= sizeof h) std::memcpy(bytes.data(), &h, sizeof h);
  std::vector<uint64_t> aligned(bytes.size() / 8 + 1);
  std::memcpy(aligned.data(), bytes.data(), bytes.size());
  char err[512] = {};

  const int rc = mt_client_check_image(aligned.data(), bytes.size(), err, sizeof err);

  EXPECT_EQ(rc, GetParam().expected_code) << err;
  EXPECT_THAT(err, HasSubstr(GetParam().expected_text));
}

INSTANTIATE_TEST_SUITE_P(
    Damages, ShmClientCorrupt,
    ::testing::Values(
        Damage{"bad_magic", [](Bytes&, H& h) { h.magic = 0x1234; }, MT_CLIENT_E_CORRUPT, "bad magic"},
        Damage{"magic_not_yet_written", [](Bytes&, H& h) { h.magic = 0; }, MT_CLIENT_E_NOT_READY,
               "not ready"},
        // A later ABI than this library reads: what an ABI 1 reader says of an ABI 2 segment.
        Damage{"later_abi", [](Bytes&, H& h) { h.abi_version = MT_SHM_ABI_VERSION + 1; },
               MT_CLIENT_E_VERSION, "ABI version 3, this library reads versions 1 to 2"},
        Damage{"abi_zero", [](Bytes&, H& h) { h.abi_version = 0; }, MT_CLIENT_E_VERSION,
               "ABI version 0"},
        Damage{"too_many_weights", [](Bytes&, H& h) { h.weight_count = MT_SHM_MAX_WEIGHTS + 1; },
               MT_CLIENT_E_CORRUPT, "weights (at most 1024)"},
        Damage{"weight_names_past_the_file",
               [](Bytes&, H& h) { h.weight_names_offset = UINT64_MAX - 4; }, MT_CLIENT_E_CORRUPT,
               "weight names at"},
        Damage{"weight_names_inside_the_topology",
               [](Bytes&, H& h) { h.weight_names_offset = h.topology_offset; },
               MT_CLIENT_E_CORRUPT, "overlap the topology"},
        Damage{"weight_names_table_too_small", [](Bytes&, H& h) { h.weight_names_size = 3; },
               MT_CLIENT_E_CORRUPT, "weight names at"},
        Damage{"weight_name_not_terminated",
               [](Bytes& b, H& h) { b[h.weight_names_offset + h.weight_names_size - 1] = 'x'; },
               MT_CLIENT_E_CORRUPT, "weight name 1 is empty, too long or not terminated"},
        Damage{"weight_name_not_printable",
               [](Bytes& b, H& h) { b[h.weight_names_offset + 2] = '\n'; }, MT_CLIENT_E_CORRUPT,
               "weight name 0 holds a character that is not printable"},
        Damage{"fewer_weights_than_names", [](Bytes&, H& h) { h.weight_count = 1; },
               MT_CLIENT_E_CORRUPT, "holds more than its 1 weight names"},
        Damage{"slot_too_small_for_the_weights",
               [](Bytes&, H& h) { h.slot_size = mt_shm_slot_size_for(h.vertex_count, 0); },
               MT_CLIENT_E_CORRUPT, "too small for 64 vertices and 2 weights"},
        Damage{"empty_file", [](Bytes& b, H&) { b.clear(); }, MT_CLIENT_E_NOT_READY, "empty"},
        Damage{"shorter_than_header", [](Bytes& b, H&) { b.resize(100); }, MT_CLIENT_E_CORRUPT,
               "less than the 256-byte header"},
        Damage{"truncated_ring", [](Bytes& b, H&) { b.resize(b.size() - 64); }, MT_CLIENT_E_CORRUPT,
               "but the file has"},
        Damage{"header_size_small", [](Bytes&, H& h) { h.header_size = 16; }, MT_CLIENT_E_CORRUPT,
               "header size"},
        Damage{"header_size_huge", [](Bytes&, H& h) { h.header_size = 0xFFFFFFFFu; },
               MT_CLIENT_E_CORRUPT, "header size"},
        Damage{"no_vertices", [](Bytes&, H& h) { h.vertex_count = 0; }, MT_CLIENT_E_CORRUPT,
               "out of range"},
        Damage{"too_many_vertices", [](Bytes&, H& h) { h.vertex_count = 0x80000000u; },
               MT_CLIENT_E_CORRUPT, "out of range"},
        Damage{"too_many_triangles", [](Bytes&, H& h) { h.triangle_count = 0xFFFFFFFFu; },
               MT_CLIENT_E_CORRUPT, "out of range"},
        Damage{"triangles_past_the_file", [](Bytes&, H& h) { h.triangle_count = 1u << 20; },
               MT_CLIENT_E_CORRUPT, "topology"},
        Damage{"topology_offset_overflows",
               [](Bytes&, H& h) { h.topology_offset = UINT64_MAX - 8; }, MT_CLIENT_E_CORRUPT,
               "topology"},
        Damage{"topology_inside_header", [](Bytes&, H& h) { h.topology_offset = 8; },
               MT_CLIENT_E_CORRUPT, "topology"},
        Damage{"slots_past_the_file", [](Bytes&, H& h) { h.slots_offset += 64 * 64; },
               MT_CLIENT_E_CORRUPT, "run past"},
        Damage{"slots_offset_overflows",
               [](Bytes&, H& h) { h.slots_offset = UINT64_MAX - 63; }, MT_CLIENT_E_CORRUPT,
               "run past"},
        Damage{"slots_misaligned", [](Bytes&, H& h) { h.slots_offset += 4; }, MT_CLIENT_E_CORRUPT,
               "slots"},
        Damage{"slots_overlap_topology", [](Bytes&, H& h) { h.slots_offset = 256; },
               MT_CLIENT_E_CORRUPT, "overlap"},
        Damage{"slot_too_small", [](Bytes&, H& h) { h.slot_size = 64; }, MT_CLIENT_E_CORRUPT,
               "slot size"},
        Damage{"slot_size_huge", [](Bytes&, H& h) { h.slot_size = 0xFFFFFFC0u; },
               MT_CLIENT_E_CORRUPT, "run past"},
        Damage{"too_few_slots", [](Bytes&, H& h) { h.slot_count = 2; }, MT_CLIENT_E_CORRUPT,
               "slot count"},
        Damage{"too_many_slots", [](Bytes&, H& h) { h.slot_count = 0xFFFFFFFFu; },
               MT_CLIENT_E_CORRUPT, "slot count"},
        Damage{"no_frame_rate", [](Bytes&, H& h) { h.fps_den = 0; }, MT_CLIENT_E_CORRUPT,
               "frame rate"},
        Damage{"triangle_index_out_of_range",
               [](Bytes& b, H& h) {
                 const uint32_t bad = h.vertex_count;
                 std::memcpy(b.data() + h.topology_offset + 4 * 7, &bad, 4);
               },
               MT_CLIENT_E_CORRUPT, "triangle 2 uses vertex 64 of 64"},
        Damage{"closed_by_its_writer", [](Bytes&, H& h) { h.state = MT_SHM_STATE_CLOSED; },
               MT_CLIENT_E_CLOSED, "closed"}),
    [](const ::testing::TestParamInfo<Damage>& p) { return std::string(p.param.what); });

TEST(ShmClientForged, UndamagedImageOpens) {
  const std::string name = unique_name("forged-ok");
  ForgedSegment forged(name, valid_image());
  int rc = -99;
  std::string err;
  ClientPtr sut = open_client(name, &rc, &err);
  ASSERT_NE(sut, nullptr) << err;
  std::vector<float> p(kV * 3);
  mt_frame_info info{};
  ASSERT_EQ(mt_client_read_latest(sut.get(), p.data(), p.size(), &info), MT_CLIENT_OK);
  EXPECT_EQ(testing::first_mismatch(0, p), -1);
}

TEST(ShmClientForged, TheWeightsAndTheirNamesComeWithTheFrame) {
  const std::string name = unique_name("forged-weights");
  ForgedSegment forged(name, valid_image());
  ClientPtr sut = open_client(name);
  ASSERT_NE(sut, nullptr);
  ASSERT_EQ(mt_client_weight_count(sut.get()), 2u);
  EXPECT_STREQ(mt_client_weight_name(sut.get(), 0), "jawOpen");
  EXPECT_STREQ(mt_client_weight_name(sut.get(), 1), "eyeBlinkLeft");
  EXPECT_EQ(mt_client_weight_name(sut.get(), 2), nullptr);
  std::vector<float> p(kV * 3), w(2, -1.0f);
  mt_frame_info info{};
  ASSERT_EQ(mt_client_read_frame(sut.get(), p.data(), p.size(), w.data(), w.size(), &info),
            MT_CLIENT_OK);
  EXPECT_EQ(w, kWeights);
  EXPECT_EQ(testing::first_mismatch(0, p), -1);
  std::vector<float> only(2, -1.0f);  // the weights alone
  ASSERT_EQ(mt_client_read_frame(sut.get(), nullptr, 0, only.data(), only.size(), nullptr),
            MT_CLIENT_OK);
  EXPECT_EQ(only, kWeights);
  EXPECT_EQ(mt_client_read_frame(sut.get(), nullptr, 0, only.data(), 1, nullptr),
            MT_CLIENT_E_CAPACITY);
  EXPECT_EQ(mt_client_read_frame(sut.get(), nullptr, 0, nullptr, 0, nullptr), MT_CLIENT_E_INVALID);
  ASSERT_EQ(mt_client_wait_frame(sut.get(), MT_CLIENT_ANY_FRAME, 0, nullptr, 0, only.data(),
                                 only.size(), &info),
            MT_CLIENT_OK);
  EXPECT_EQ(only, kWeights);
}

// The version rule (shm_layout.h, "Versions"): an ABI 1 segment, whose weight fields were
// reserved, reads as one without weights.
TEST(ShmClientForged, AnAbi1SegmentReadsAsOneWithoutWeights) {
  std::vector<unsigned char> bytes = valid_image();
  mt_shm_header h;
  std::memcpy(&h, bytes.data(), sizeof h);
  h.abi_version = 1;  // what an ABI 1 writer made, with whatever in the reserved words
  std::memcpy(bytes.data(), &h, sizeof h);
  const std::string name = unique_name("forged-abi1");
  ForgedSegment forged(name, bytes);
  int rc = -99;
  std::string err;
  ClientPtr sut = open_client(name, &rc, &err);
  ASSERT_NE(sut, nullptr) << err;
  EXPECT_EQ(mt_client_weight_count(sut.get()), 0u);
  std::vector<float> p(kV * 3), w(2, -1.0f);
  ASSERT_EQ(mt_client_read_frame(sut.get(), p.data(), p.size(), w.data(), w.size(), nullptr),
            MT_CLIENT_OK);
  EXPECT_EQ(testing::first_mismatch(0, p), -1);
  EXPECT_EQ(w, std::vector<float>(2, -1.0f)) << "no weights written";
}

TEST(ShmClientForged, UndamagedImagePassesTheInMemoryCheck) {
  const std::vector<unsigned char> bytes = valid_image();
  std::vector<uint64_t> aligned(bytes.size() / 8 + 1);
  std::memcpy(aligned.data(), bytes.data(), bytes.size());
  char err[512] = "untouched";
  EXPECT_EQ(mt_client_check_image(aligned.data(), bytes.size(), err, sizeof err), MT_CLIENT_OK);
  EXPECT_STREQ(err, "");
  EXPECT_EQ(mt_client_check_image(reinterpret_cast<unsigned char*>(aligned.data()) + 1,
                                  bytes.size() - 1, nullptr, 0),
            MT_CLIENT_E_INVALID);
}

// Issue 21, item 8: what the client uses comes from the header as it was validated at open;
// sizes and offsets forged into the header afterwards change nothing it reports or reads.
TEST_F(ShmClient, HeaderForgedAfterOpenChangesNothingTheClientUses) {
  ClientPtr sut = open_client(name_);
  ASSERT_NE(sut, nullptr);
  publish(5);
  UniqueFd fd(::shm_open(name_.c_str(), O_RDWR, 0));
  ASSERT_TRUE(fd.valid());
  void* map =
      ::mmap(nullptr, writer_->segment_size(), PROT_READ | PROT_WRITE, MAP_SHARED, fd.get(), 0);
  ASSERT_NE(map, MAP_FAILED);
  auto* h = static_cast<mt_shm_header*>(map);
  h->vertex_count = MT_SHM_MAX_VERTICES;
  h->triangle_count = 1;
  h->slot_count = MT_SHM_MAX_SLOTS;
  h->slot_size = 0xFFFFFFC0u;
  h->slots_offset = UINT64_MAX - 63;
  mt_frame_info info{};

  const int rc = mt_client_read_latest(sut.get(), positions_.data(), positions_.size(), &info);

  EXPECT_EQ(rc, MT_CLIENT_OK) << mt_client_last_error(sut.get());
  EXPECT_EQ(info.frame_number, 5u);
  EXPECT_EQ(testing::first_mismatch(5, positions_), -1);
  EXPECT_EQ(mt_client_vertex_count(sut.get()), kV);
  EXPECT_EQ(mt_client_triangle_count(sut.get()), 7u * 7u * 2u);
  EXPECT_EQ(mt_client_slot_count(sut.get()), MT_SHM_DEFAULT_SLOTS);
  ::munmap(map, writer_->segment_size());
}

// --- Whose segment it is ----------------------------------------------------------------

TEST(ShmClientOwner, SegmentOfAnotherUidThanExpectedIsRefused) {
  const std::string name = unique_name("owner");
  ForgedSegment forged(name, valid_image());
  const uint32_t someone_else = static_cast<uint32_t>(::geteuid()) + 1;
  int rc = 0;
  std::string err;

  ClientPtr sut = testing::open_client_expecting(name, someone_else, &rc, &err);

  EXPECT_EQ(sut, nullptr);
  EXPECT_EQ(rc, MT_CLIENT_E_OWNER) << err;
  EXPECT_THAT(err, HasSubstr(name));
  EXPECT_THAT(err, HasSubstr("belongs to uid " + std::to_string(::geteuid())));
  EXPECT_THAT(err, HasSubstr("uid " + std::to_string(someone_else)));
  EXPECT_STREQ(mt_client_strerror(rc), "segment not owned by the expected writer");
}

TEST(ShmClientOwner, SegmentOfTheExpectedUidOpens) {
  const std::string name = unique_name("owner-ok");
  ForgedSegment forged(name, valid_image());
  int rc = 0;
  std::string err;
  ClientPtr sut =
      testing::open_client_expecting(name, static_cast<uint32_t>(::geteuid()), &rc, &err);
  EXPECT_NE(sut, nullptr) << err;
}

TEST(ShmClientOwner, SegmentOthersMayWriteIsRefused) {
  const std::string name = unique_name("writable");
  ForgedSegment forged(name, valid_image(), 0662);
  int rc = 0;
  std::string err;
  ClientPtr sut = open_client(name, &rc, &err);
  EXPECT_EQ(sut, nullptr);
  EXPECT_EQ(rc, MT_CLIENT_E_OWNER) << err;
  EXPECT_THAT(err, HasSubstr("mode 0662"));
}

TEST(ShmClientOwner, OptionsFollowTheirVersionRule) {
  const std::string name = unique_name("options");
  ForgedSegment forged(name, valid_image());
  struct Newer {
    mt_client_options v1;
    uint64_t later_option;
  } newer{};
  mt_client_options_init(&newer.v1);
  newer.v1.struct_size = sizeof newer;
  mt_client* c = nullptr;
  char err[512] = {};

  EXPECT_EQ(mt_client_open_with(name.c_str(), &newer.v1, &c, err, sizeof err), MT_CLIENT_OK)
      << "unknown trailing options left at zero are harmless: " << err;
  mt_client_close(c);
  newer.later_option = 1;
  EXPECT_EQ(mt_client_open_with(name.c_str(), &newer.v1, &c, err, sizeof err), MT_CLIENT_E_INVALID);
  EXPECT_THAT(err, HasSubstr("cannot honour"));
  mt_client_options too_old;
  mt_client_options_init(&too_old);
  too_old.struct_size = 4;
  EXPECT_EQ(mt_client_open_with(name.c_str(), &too_old, &c, err, sizeof err), MT_CLIENT_E_INVALID);
  EXPECT_EQ(c, nullptr);
  EXPECT_EQ(mt_client_open_with(name.c_str(), nullptr, &c, err, sizeof err), MT_CLIENT_OK);
  mt_client_close(c);
}

// Issue 21, item 2: nobody pre-creates a well-formed segment (and holds its lock, as a live
// writer would); a reader must not take its frames for the daemon's.
TEST(ShmClientOtherUser, SegmentCreatedByAnotherUserIsRefusedByDefault) {
  if (!testing::OtherUserProcess::can_switch_user()) GTEST_SKIP() << "needs root to act as nobody";
  const std::string name = unique_name("squat-client");
  const std::vector<unsigned char> image = valid_image();
  testing::OtherUserProcess squatter([&] {
    const int fd = ::shm_open(name.c_str(), O_RDWR | O_CREAT | O_EXCL, 0644);
    return fd >= 0 &&
           ::write(fd, image.data(), image.size()) == static_cast<ssize_t>(image.size()) &&
           ::flock(fd, LOCK_EX) == 0;
  });
  ASSERT_TRUE(squatter.ok());
  int rc = 0;
  std::string err;

  ClientPtr sut = open_client(name, &rc, &err);

  EXPECT_EQ(sut, nullptr) << "a reader attached to another user's segment";
  EXPECT_EQ(rc, MT_CLIENT_E_OWNER);
  EXPECT_THAT(err, HasSubstr("uid 65534 (nobody)"));
  ClientPtr trusting = testing::open_client_expecting(name, testing::kOtherUid, &rc, &err);
  EXPECT_NE(trusting, nullptr) << "expected_uid names whom to trust: " << err;
  ::shm_unlink(name.c_str());
}

}  // namespace
}  // namespace mt::shm
