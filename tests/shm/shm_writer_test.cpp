// mt::shm::Writer: creation, access, exclusivity, stale replacement, publishing.
#include <dirent.h>
#include <fcntl.h>
#include <gmock/gmock.h>
#include <grp.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/file.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <sys/wait.h>

#include "shm_test_util.h"

namespace mt::shm {
namespace {

using testing::ClientPtr;
using testing::grid_options;
using ::testing::HasSubstr;
using testing::open_client;
using testing::OtherUserProcess;
using testing::unique_name;

bool segment_exists(const std::string& name) {
  struct stat st {};
  return ::stat(("/dev/shm" + name).c_str(), &st) == 0;
}

bool path_exists(const std::string& path) {
  struct stat st {};
  return ::lstat(path.c_str(), &st) == 0;
}

// Where the writer of `name` keeps its lock with the default lock directory.
std::string lock_path_of(const std::string& name) {
  return default_lock_directory() + name + ".lock";
}

// A fresh directory under /tmp, removed with everything in it (lock files only) at the end.
class TempDir {
 public:
  explicit TempDir(const std::string& tag) {
    std::string templ = "/tmp/mt-test-" + tag + "-XXXXXX";
    EXPECT_NE(::mkdtemp(templ.data()), nullptr);
    path_ = templ;
  }
  ~TempDir() { remove_tree(path_); }
  const std::string& path() const { return path_; }

 private:
  static void remove_tree(const std::string& path) {
    if (DIR* dir = ::opendir(path.c_str())) {
      while (dirent* e = ::readdir(dir)) {
        const std::string n = e->d_name;
        if (n == "." || n == "..") continue;
        if (e->d_type == DT_DIR)
          remove_tree(path + "/" + n);
        else
          ::unlink((path + "/" + n).c_str());
      }
      ::closedir(dir);
    }
    ::rmdir(path.c_str());
  }
  std::string path_;
};

struct stat stat_segment(const std::string& name) {
  struct stat st {};
  EXPECT_EQ(::stat(("/dev/shm" + name).c_str(), &st), 0) << name;
  return st;
}

// A group other than our effective one when there is one (root may use any group).
std::optional<gid_t> other_group() {
  if (::geteuid() == 0) {
    if (struct group* g = ::getgrgid(1)) return g->gr_gid;
  }
  std::vector<gid_t> groups(static_cast<std::size_t>(::getgroups(0, nullptr)));
  ::getgroups(static_cast<int>(groups.size()), groups.data());
  for (gid_t g : groups) {
    if (g != ::getegid()) return g;
  }
  return std::nullopt;
}

TEST(ShmWriter, CreatesSegmentReadableByOwnerOnlyWhateverTheUmask) {
  const std::string name = unique_name("mode");
  const mode_t old_umask = ::umask(0);
  auto sut = Writer::create(grid_options(name));
  ::umask(old_umask);
  ASSERT_TRUE(sut.ok()) << sut.error().to_string();
  EXPECT_EQ(stat_segment(name).st_mode & 07777, 0600u);
}

TEST(ShmWriter, ConfiguredGroupGivesMode0640AndThatGroup) {
  const auto gid = other_group();
  if (!gid) GTEST_SKIP() << "no second group to test with";
  const std::string name = unique_name("group");
  auto options = grid_options(name);
  options.group = std::to_string(*gid);
  auto sut = Writer::create(options);
  ASSERT_TRUE(sut.ok()) << sut.error().to_string();
  const struct stat st = stat_segment(name);
  EXPECT_EQ(st.st_mode & 07777, 0640u);
  EXPECT_EQ(st.st_gid, *gid);
}

TEST(ShmWriter, GroupMayBeGivenByName) {
  const auto gid = other_group();
  if (!gid) GTEST_SKIP() << "no second group to test with";
  struct group* g = ::getgrgid(*gid);
  if (g == nullptr) GTEST_SKIP() << "group " << *gid << " has no name";
  const std::string name = unique_name("groupname");
  auto options = grid_options(name);
  options.group = g->gr_name;
  auto sut = Writer::create(options);
  ASSERT_TRUE(sut.ok()) << sut.error().to_string();
  EXPECT_EQ(stat_segment(name).st_gid, *gid);
}

TEST(ShmWriter, UnknownGroupIsRefusedAndLeavesNothing) {
  const std::string name = unique_name("nogroup");
  auto options = grid_options(name);
  options.group = "no-such-group-meshtalk";
  auto sut = Writer::create(options);
  ASSERT_FALSE(sut.ok());
  EXPECT_EQ(sut.error().code(), Errc::kNotFound);
  EXPECT_THAT(sut.error().message(), HasSubstr("no-such-group-meshtalk"));
  EXPECT_FALSE(segment_exists(name));
}

TEST(ShmWriter, SecondLiveWriterIsRefusedNamingSegmentAndPid) {
  const std::string name = unique_name("busy");
  auto first = Writer::create(grid_options(name));
  ASSERT_TRUE(first.ok()) << first.error().to_string();
  auto sut = Writer::create(grid_options(name));
  ASSERT_FALSE(sut.ok());
  EXPECT_EQ(sut.error().code(), Errc::kBusy);
  EXPECT_THAT(sut.error().message(), HasSubstr(name));
  EXPECT_THAT(sut.error().message(), HasSubstr("pid " + std::to_string(::getpid())));
  EXPECT_TRUE(segment_exists(name)) << "the refused writer must not touch the live segment";
}

TEST(ShmWriter, NameIsFreeAgainAfterTheWriterIsDestroyed) {
  const std::string name = unique_name("reuse");
  {
    auto first = Writer::create(grid_options(name));
    ASSERT_TRUE(first.ok());
  }
  auto sut = Writer::create(grid_options(name));
  EXPECT_TRUE(sut.ok()) << sut.error().to_string();
}

TEST(ShmWriter, StaleSegmentOfKilledWriterIsReplaced) {
  const std::string name = unique_name("stale");
  int ready[2];
  ASSERT_EQ(::pipe(ready), 0);
  const pid_t child = ::fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    auto w = Writer::create(grid_options(name));
    if (w.ok()) (void)(*w)->publish({0, 1, 0}, testing::frame_positions(0, 64));
    const char byte = w.ok() ? 'y' : 'n';
    (void)!::write(ready[1], &byte, 1);
    ::pause();
    ::_exit(0);
  }
  char byte = 0;
  ASSERT_EQ(::read(ready[0], &byte, 1), 1);
  ASSERT_EQ(byte, 'y');
  ::kill(child, SIGKILL);
  ::waitpid(child, nullptr, 0);
  ::close(ready[0]);
  ::close(ready[1]);
  ASSERT_TRUE(segment_exists(name)) << "the killed writer's segment should still be there";
  ASSERT_TRUE(path_exists(lock_path_of(name))) << "a killed writer cannot remove its lock file";

  auto sut = Writer::create(grid_options(name));

  ASSERT_TRUE(sut.ok()) << sut.error().to_string();
  ClientPtr fresh = open_client(name);
  ASSERT_NE(fresh, nullptr);
  EXPECT_EQ(mt_client_writer_pid(fresh.get()), ::getpid());
  EXPECT_EQ(mt_client_generation(fresh.get()), (*sut)->generation());
  sut->reset();
  EXPECT_FALSE(path_exists(lock_path_of(name))) << "the reused stale lock file is removed on exit";
}

// A reader that holds a lock on a dead writer's segment does not keep it alive for writers.
TEST(ShmWriter, StaleSegmentLockedByAReaderIsStillReplaced) {
  const std::string name = unique_name("stale-held");
  const pid_t child = ::fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    auto w = Writer::create(grid_options(name));
    ::_exit(w.ok() ? 0 : 1);  // no destructor: as if killed
  }
  int status = 0;
  ASSERT_EQ(::waitpid(child, &status, 0), child);
  ASSERT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0);
  UniqueFd reader(::shm_open(name.c_str(), O_RDONLY, 0));
  ASSERT_TRUE(reader.valid());
  ASSERT_EQ(::flock(reader.get(), LOCK_SH | LOCK_NB), 0);

  auto sut = Writer::create(grid_options(name));

  ASSERT_TRUE(sut.ok()) << sut.error().to_string();
  EXPECT_EQ(open_client(name) != nullptr, true);
}

TEST(ShmWriter, LockFileLivesInTheLockDirectoryNotInDevShm) {
  const std::string name = unique_name("lockplace");
  auto sut = Writer::create(grid_options(name));
  ASSERT_TRUE(sut.ok()) << sut.error().to_string();
  EXPECT_EQ((*sut)->lock_path(), lock_path_of(name));
  EXPECT_TRUE(path_exists(lock_path_of(name)));
  EXPECT_FALSE(segment_exists(name + ".lock"));
  struct stat st {};
  ASSERT_EQ(::stat(lock_path_of(name).c_str(), &st), 0);
  EXPECT_EQ(st.st_mode & 07777, 0600u);
}

TEST(ShmWriter, LockFileIsRemovedOnCleanExit) {
  const std::string name = unique_name("lockgone");
  auto sut = Writer::create(grid_options(name));
  ASSERT_TRUE(sut.ok()) << sut.error().to_string();

  sut->reset();

  EXPECT_FALSE(path_exists(lock_path_of(name)));
  EXPECT_FALSE(segment_exists(name + ".lock"));
}

// Issue 21, item 1: "/L", then "/L.lock", then "/L" again. The second must not take the first's
// lock for a stale segment, the third must be refused, and both segments stay whole.
TEST(ShmWriter, SegmentNamedLikeAnotherSegmentsLockLeavesBothIntact) {
  const std::string name = unique_name("L");
  auto first = Writer::create(grid_options(name));
  ASSERT_TRUE(first.ok()) << first.error().to_string();
  auto second = Writer::create(grid_options(name + ".lock"));
  ASSERT_TRUE(second.ok()) << second.error().to_string();

  auto sut = Writer::create(grid_options(name));

  ASSERT_FALSE(sut.ok()) << "a third writer on a live name must be refused";
  EXPECT_EQ(sut.error().code(), Errc::kBusy) << sut.error().to_string();
  ClientPtr of_first = open_client(name);
  ASSERT_NE(of_first, nullptr);
  EXPECT_EQ(mt_client_generation(of_first.get()), (*first)->generation());
  int rc = 0;
  std::string err;
  ClientPtr of_second = open_client(name + ".lock", &rc, &err);
  ASSERT_NE(of_second, nullptr) << err;
  EXPECT_EQ(mt_client_generation(of_second.get()), (*second)->generation());
  EXPECT_EQ(stat_segment(name + ".lock").st_size, static_cast<off_t>((*second)->segment_size()));
}

TEST(ShmWriter, LockDirectoryIsCreatedWritableByItsOwnerOnly) {
  TempDir parent("lockdir");
  auto options = grid_options(unique_name("lockdir"));
  options.lock_directory = parent.path() + "/locks";
  const mode_t old_umask = ::umask(0);
  auto sut = Writer::create(options);
  ::umask(old_umask);
  ASSERT_TRUE(sut.ok()) << sut.error().to_string();
  struct stat st {};
  ASSERT_EQ(::stat(options.lock_directory.c_str(), &st), 0);
  EXPECT_EQ(st.st_mode & 07777, 0700u);
  EXPECT_EQ(st.st_uid, ::geteuid());
  EXPECT_EQ((*sut)->lock_path(), options.lock_directory + options.name + ".lock");
}

TEST(ShmWriter, LockDirectoryOthersMayWriteIsRefused) {
  TempDir dir("lockdir-open");
  ASSERT_EQ(::chmod(dir.path().c_str(), 0777), 0);
  auto options = grid_options(unique_name("lockdir-open"));
  options.lock_directory = dir.path();
  auto sut = Writer::create(options);
  ASSERT_FALSE(sut.ok());
  EXPECT_EQ(sut.error().code(), Errc::kPermissionDenied);
  EXPECT_THAT(sut.error().message(), HasSubstr("0777"));
  EXPECT_FALSE(segment_exists(options.name));
}

// Two writers of one user whose environments give different lock directories: the segment's
// own lock still keeps the second from replacing the live one.
TEST(ShmWriter, LiveWriterWithAnotherLockDirectoryIsNotReplaced) {
  TempDir a("lockdir-a"), b("lockdir-b");
  const std::string name = unique_name("twodirs");
  auto first_options = grid_options(name);
  first_options.lock_directory = a.path();
  auto first = Writer::create(first_options);
  ASSERT_TRUE(first.ok()) << first.error().to_string();
  auto options = grid_options(name);
  options.lock_directory = b.path();

  auto sut = Writer::create(options);

  ASSERT_FALSE(sut.ok());
  EXPECT_EQ(sut.error().code(), Errc::kBusy);
  EXPECT_THAT(sut.error().message(), HasSubstr("pid " + std::to_string(::getpid())));
  ClientPtr reader = open_client(name);
  ASSERT_NE(reader, nullptr);
  EXPECT_EQ(mt_client_generation(reader.get()), (*first)->generation());
}

// --- Another local user (root only: a child process becomes nobody) ---------------------

// Issue 21, item 2: nobody pre-creates the segment; the writer must neither use nor remove it.
TEST(ShmWriterOtherUser, SegmentPreCreatedByAnotherUserIsRefusedNamingTheOwner) {
  if (!OtherUserProcess::can_switch_user()) GTEST_SKIP() << "needs root to act as nobody";
  const std::string name = unique_name("squat");
  OtherUserProcess squatter([&] {
    const int fd = ::shm_open(name.c_str(), O_RDWR | O_CREAT | O_EXCL, 0644);
    return fd >= 0 && ::ftruncate(fd, 4096) == 0;
  });
  ASSERT_TRUE(squatter.ok());

  auto sut = Writer::create(grid_options(name));

  ASSERT_FALSE(sut.ok()) << "the writer took over another user's segment";
  EXPECT_EQ(sut.error().code(), Errc::kPermissionDenied) << sut.error().to_string();
  EXPECT_THAT(sut.error().message(), HasSubstr(name));
  EXPECT_THAT(sut.error().message(), HasSubstr("uid 65534"));
  EXPECT_THAT(sut.error().message(), HasSubstr("nobody"));
  ASSERT_TRUE(segment_exists(name)) << "another user's file must never be unlinked";
  EXPECT_EQ(stat_segment(name).st_uid, testing::kOtherUid);
  EXPECT_EQ(stat_segment(name).st_size, 4096);
  ::shm_unlink(name.c_str());
}

// Issue 21, item 2: nobody pre-creates "<name>.lock" in /dev/shm and holds a flock on it.
TEST(ShmWriterOtherUser, LockSquattedInDevShmByAnotherUserDoesNotBlockTheWriter) {
  if (!OtherUserProcess::can_switch_user()) GTEST_SKIP() << "needs root to act as nobody";
  const std::string name = unique_name("squatlock");
  OtherUserProcess squatter([&] {
    const int fd = ::shm_open((name + ".lock").c_str(), O_RDWR | O_CREAT | O_EXCL, 0644);
    if (fd < 0 || ::write(fd, "1\n", 2) != 2) return false;  // "held by writer pid 1"
    return ::flock(fd, LOCK_EX) == 0;
  });
  ASSERT_TRUE(squatter.ok());

  auto sut = Writer::create(grid_options(name));

  ASSERT_TRUE(sut.ok()) << sut.error().to_string();
  EXPECT_EQ(stat_segment(name).st_uid, ::geteuid());
  ::shm_unlink((name + ".lock").c_str());
}

TEST(ShmWriterOtherUser, AnotherUserCannotCreateFilesInTheLockDirectory) {
  if (!OtherUserProcess::can_switch_user()) GTEST_SKIP() << "needs root to act as nobody";
  auto w = Writer::create(grid_options(unique_name("lockdir-nobody")));
  ASSERT_TRUE(w.ok()) << w.error().to_string();
  const std::string intruder = default_lock_directory() + "/mt-test-intruder.lock";

  OtherUserProcess sut([&] {
    const int fd = ::open(intruder.c_str(), O_RDWR | O_CREAT | O_EXCL, 0644);
    return fd < 0 && (errno == EACCES || errno == EPERM);
  });

  EXPECT_TRUE(sut.ok()) << "nobody could create " << intruder;
  ::unlink(intruder.c_str());
}

TEST(ShmWriter, DestructorMarksClosedAndUnlinks) {
  const std::string name = unique_name("close");
  auto sut = Writer::create(grid_options(name));
  ASSERT_TRUE(sut.ok());
  ClientPtr reader = open_client(name);
  ASSERT_NE(reader, nullptr);

  sut->reset();

  EXPECT_FALSE(segment_exists(name));
  std::vector<float> p(64 * 3);
  EXPECT_EQ(mt_client_read_latest(reader.get(), p.data(), p.size(), nullptr), MT_CLIENT_E_CLOSED);
}

TEST(ShmWriter, EveryWriterGetsANewGeneration) {
  const std::string name = unique_name("gen");
  uint64_t first = 0;
  {
    auto w = Writer::create(grid_options(name));
    ASSERT_TRUE(w.ok());
    first = (*w)->generation();
  }
  auto sut = Writer::create(grid_options(name));
  ASSERT_TRUE(sut.ok());
  EXPECT_NE((*sut)->generation(), 0u);
  EXPECT_NE((*sut)->generation(), first);
}

TEST(ShmWriter, BadNamesAreRefusedAtTheFrontDoor) {
  for (const std::string& bad :
       std::vector<std::string>{"", "meshtalk", "/", "/a/b", "/..", "/" + std::string(251, 'n')}) {
    auto options = grid_options(bad);
    auto sut = Writer::create(options);
    ASSERT_FALSE(sut.ok()) << "'" << bad << "'";
    EXPECT_EQ(sut.error().code(), Errc::kInvalidArgument) << bad;
    EXPECT_THAT(sut.error().message(), HasSubstr("segment name")) << bad;
  }
}

TEST(ShmWriter, BadOptionsAreRefusedAndLeaveNothing) {
  const std::string name = unique_name("opts");
  auto no_vertices = grid_options(name);
  no_vertices.vertex_count = 0;
  auto bad_index = grid_options(name);
  bad_index.triangles.back() = 64;
  auto ragged = grid_options(name);
  ragged.triangles.pop_back();
  auto few_slots = grid_options(name);
  few_slots.slot_count = 2;
  auto no_rate = grid_options(name);
  no_rate.fps_den = 0;
  auto empty_weight_name = grid_options(name);
  empty_weight_name.weight_names = {"jawOpen", ""};
  auto spaced_weight_name = grid_options(name);
  spaced_weight_name.weight_names = {"jaw open"};
  auto long_weight_name = grid_options(name);
  long_weight_name.weight_names = {std::string(MT_SHM_WEIGHT_NAME_MAX + 1, 'a')};
  auto too_many_weights = grid_options(name);
  too_many_weights.weight_names.assign(MT_SHM_MAX_WEIGHTS + 1, "w");
  for (const auto& options : {no_vertices, bad_index, ragged, few_slots, no_rate, empty_weight_name,
                              spaced_weight_name, long_weight_name, too_many_weights}) {
    auto sut = Writer::create(options);
    ASSERT_FALSE(sut.ok());
    EXPECT_EQ(sut.error().code(), Errc::kInvalidArgument) << sut.error().message();
  }
  EXPECT_FALSE(segment_exists(name));
}

TEST(ShmWriter, PublishRefusesWrongSize) {
  auto sut = Writer::create(grid_options(unique_name("size")));
  ASSERT_TRUE(sut.ok());
  std::vector<float> short_frame(64 * 3 - 1);
  Status st = (*sut)->publish({0, 0, 0}, short_frame);
  ASSERT_FALSE(st.ok());
  EXPECT_EQ(st.code(), Errc::kInvalidArgument);
  EXPECT_THAT(st.error().message(), HasSubstr("191 floats"));
}

TEST(ShmWriter, PublishRefusesWeightsThatDoNotMatchTheNames) {
  auto options = grid_options(unique_name("weights"));
  options.weight_names = {"jawOpen", "mouthClose", "eyeBlinkLeft"};
  auto sut = Writer::create(options);
  ASSERT_TRUE(sut.ok()) << sut.error().message();
  EXPECT_EQ((*sut)->weight_count(), 3u);
  const auto p = testing::frame_positions(0, 64);
  Status none = (*sut)->publish({0, 0, 0}, p);
  ASSERT_FALSE(none.ok());
  EXPECT_THAT(none.error().message(), HasSubstr("got 0 weights, the segment carries 3"));
  EXPECT_FALSE((*sut)->publish({0, 0, 0}, p, std::vector<float>(4)).ok());
  EXPECT_TRUE((*sut)->publish({0, 0, 0}, p, std::vector<float>(3, 0.5f)).ok());
}

TEST(ShmWriter, PublishRefusesFrameNumbersThatDoNotIncrease) {
  auto sut = Writer::create(grid_options(unique_name("order")));
  ASSERT_TRUE(sut.ok());
  const auto p = testing::frame_positions(5, 64);
  ASSERT_TRUE((*sut)->publish({5, 0, 0}, p).ok());
  EXPECT_EQ((*sut)->publish({5, 0, 0}, p).code(), Errc::kInvalidArgument);
  EXPECT_EQ((*sut)->publish({4, 0, 0}, p).code(), Errc::kInvalidArgument);
  EXPECT_EQ((*sut)->publish({MT_SHM_NO_FRAME, 0, 0}, p).code(), Errc::kInvalidArgument);
  EXPECT_TRUE((*sut)->publish({9, 0, 0}, p).ok());
}

TEST(ShmWriter, StatisticsReachReaders) {
  const std::string name = unique_name("stats");
  auto sut = Writer::create(grid_options(name));
  ASSERT_TRUE(sut.ok());
  ASSERT_TRUE((*sut)->publish({0, 0, 0}, testing::frame_positions(0, 64)).ok());
  ASSERT_TRUE((*sut)->publish({1, 0, 0}, testing::frame_positions(1, 64)).ok());
  (*sut)->set_stats({.frames_dropped = 3,
                     .audio_overruns = 2,
                     .latency_p50_us = 140000,
                     .latency_p99_us = 151000});
  ClientPtr reader = open_client(name);
  ASSERT_NE(reader, nullptr);
  mt_client_stats stats{};
  ASSERT_EQ(mt_client_stats_read(reader.get(), &stats), MT_CLIENT_OK);
  EXPECT_EQ(stats.frames_published, 2u);
  EXPECT_EQ(stats.frames_dropped, 3u);
  EXPECT_EQ(stats.audio_overruns, 2u);
  EXPECT_EQ(stats.latency_p50_us, 140000u);
  EXPECT_EQ(stats.latency_p99_us, 151000u);
}

}  // namespace
}  // namespace mt::shm
