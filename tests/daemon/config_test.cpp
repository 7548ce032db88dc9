// meshtalkd's configuration: TOML file, command line, precedence, errors that name the place.
#include "mt/daemon/config.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <sys/stat.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <sstream>

namespace mt::daemon {
namespace {

using ::testing::HasSubstr;

const std::string kSource = MT_SOURCE_DIR;

class TempFile {
 public:
  explicit TempFile(const std::string& text, const std::string& ext = ".toml") {
    static int n = 0;
    path_ = (std::filesystem::temp_directory_path() /
             ("mt-config-" + std::to_string(::getpid()) + "-" + std::to_string(n++) + ext))
                .string();
    std::ofstream(path_) << text;
  }
  ~TempFile() { std::filesystem::remove(path_); }
  const std::string& path() const { return path_; }

 private:
  std::string path_;
};

std::string read_all(const std::string& path) {
  std::ifstream f(path);
  std::stringstream s;
  s << f.rdbuf();
  return s.str();
}

Expected<Config> resolve_args(std::vector<std::string> args) {
  auto cl = parse_command_line(args);
  if (!cl.ok()) return cl.error();
  return resolve(*cl);
}

TEST(Config, DefaultsAreThoseOfTheManual) {
  const Config sut;
  EXPECT_EQ(sut.period_ms, 10);
  EXPECT_EQ(sut.shm_name, "/meshtalk");
  EXPECT_EQ(sut.gpio, "none");
  EXPECT_EQ(sut.mute_mode, MuteMode::kClose);
  EXPECT_EQ(sut.slots, 4);
  EXPECT_TRUE(sut.watchdog);
}

TEST(Config, AFileSetsKeysAndLeavesTheOthersAtTheirDefaults) {
  TempFile f(R"(
[audio]
source = "alsa:hw:1,0"
period_ms = 20
[model]
path = "/opt/model.pt"
seed = 7
argmax = true
[gpio]
chip = "gpiod:gpiochip0"
mute_mode = "stop"
[daemon]
speech_threshold_dbfs = -35.5
)");
  Config sut;
  ASSERT_TRUE(load_config_file(f.path(), &sut).ok());
  EXPECT_EQ(sut.audio_source, "alsa:hw:1,0");
  EXPECT_EQ(sut.period_ms, 20);
  EXPECT_EQ(sut.model_path, "/opt/model.pt");
  EXPECT_EQ(sut.seed, 7u);
  EXPECT_TRUE(sut.argmax);
  EXPECT_EQ(sut.gpio, "gpiod:gpiochip0");
  EXPECT_EQ(sut.mute_mode, MuteMode::kStop);
  EXPECT_DOUBLE_EQ(sut.speech_threshold_dbfs, -35.5);
  EXPECT_EQ(sut.periods, 4);
  EXPECT_EQ(sut.config_file, f.path());
}

TEST(Config, CommandLineOverridesTheFile) {
  TempFile f("[audio]\nsource = \"sim:silence\"\n[model]\npath = \"a.mtd\"\nseed = 2\n");
  auto sut = resolve_args({"--config", f.path(), "--seed", "3", "--model=b.pt", "--argmax"});
  ASSERT_TRUE(sut.ok()) << sut.error().message();
  EXPECT_EQ(sut->seed, 3u);
  EXPECT_EQ(sut->model_path, "b.pt");
  EXPECT_TRUE(sut->argmax);
  EXPECT_EQ(sut->audio_source, "sim:silence");
}

TEST(Config, BooleanFlagsTakeTrueFalseAndNo) {
  auto on = resolve_args({"--audio", "sim:silence", "--model", "m.pt", "--watchdog=false"});
  ASSERT_TRUE(on.ok()) << on.error().message();
  EXPECT_FALSE(on->watchdog);
  auto off = resolve_args({"--audio", "sim:silence", "--model", "m.pt", "--loop", "--no-loop"});
  ASSERT_TRUE(off.ok());
  EXPECT_FALSE(off->loop);
}

TEST(Config, ATomlSyntaxErrorNamesFileAndLine) {
  TempFile f("[audio]\nsource = \"x\"\nperiod_ms = = 3\n");
  Config sut;
  Status s = load_config_file(f.path(), &sut);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.code(), Errc::kBadFormat);
  EXPECT_THAT(s.error().message(), HasSubstr(f.path() + ":3:"));
}

TEST(Config, AConfigurationPathThatIsNoFileSaysWhatItIs) {
  Config sut;
  const std::string dir = std::filesystem::temp_directory_path().string();
  EXPECT_EQ(load_config_file("/nonexistent/m.toml", &sut).error().message(),
            "configuration file /nonexistent/m.toml does not exist");
  EXPECT_EQ(load_config_file(dir, &sut).error().message(),
            "configuration file " + dir + " is a directory");
  const std::string fifo = dir + "/mt-config-fifo-" + std::to_string(::getpid());
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0600), 0);
  const Status s = load_config_file(fifo, &sut);
  std::filesystem::remove(fifo);
  ASSERT_FALSE(s.ok());
  EXPECT_THAT(s.error().message(), HasSubstr(fifo + " is not a regular file"));
}

TEST(Config, AnUnknownKeyIsNamedWithItsLine) {
  TempFile f("[audio]\nsource = \"x\"\n\n[model]\npaht = \"typo.pt\"\n");
  Config sut;
  Status s = load_config_file(f.path(), &sut);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.code(), Errc::kInvalidArgument);
  EXPECT_THAT(s.error().message(), HasSubstr(f.path() + ":5: model.paht: unknown key"));
}

TEST(Config, AnUnknownSectionIsNamed) {
  TempFile f("[microphone]\nsource = \"x\"\n");
  Config sut;
  Status s = load_config_file(f.path(), &sut);
  ASSERT_FALSE(s.ok());
  EXPECT_THAT(s.error().message(), HasSubstr("microphone: unknown section"));
}

// Issue 20: the senders live in nested tables, [output.livelink].
TEST(Config, NestedOutputTablesSetTheirKeys) {
  TempFile f("[output.livelink]\nenabled = true\nport = 12345\nsubject = \"face\"\n");
  Config sut;
  Status s = load_config_file(f.path(), &sut);
  ASSERT_TRUE(s.ok()) << s.error().message();
  EXPECT_TRUE(sut.livelink_enabled);
  EXPECT_EQ(sut.livelink_port, 12345);
  EXPECT_EQ(sut.livelink_subject, "face");
  EXPECT_EQ(sut.livelink_address, "127.0.0.1");  // the default
}

TEST(Config, AFileWithOnlyAnOutputTableAndTheRestOnTheCommandLineWorks) {
  TempFile f("[output.livelink]\nenabled = true\naddress = \"::1\"\n");
  auto c = resolve_args({"--config", f.path(), "--audio", "sim:silence", "--model", "m.mtd"});
  ASSERT_TRUE(c.ok()) << c.error().message();
  EXPECT_TRUE(c->livelink_enabled);
  EXPECT_EQ(c->livelink_address, "::1");
  EXPECT_EQ(c->audio_source, "sim:silence");
  auto flag = resolve_args(
      {"--audio", "sim:silence", "--model", "m.mtd", "--livelink", "--livelink-port", "9999"});
  ASSERT_TRUE(flag.ok()) << flag.error().message();
  EXPECT_TRUE(flag->livelink_enabled);
  EXPECT_EQ(flag->livelink_port, 9999);
}

TEST(Config, TheOscTableSetsItsKeysAndRefusesAnUnknownProtocol) {
  TempFile f(
      "[output.osc]\nenabled = true\nprotocol = \"vrchat\"\nprefix = \"FT/v2/\"\nport = 9001\n");
  Config sut;
  Status s = load_config_file(f.path(), &sut);
  ASSERT_TRUE(s.ok()) << s.error().message();
  EXPECT_TRUE(sut.osc_enabled);
  EXPECT_EQ(sut.osc_protocol, "vrchat");
  EXPECT_EQ(sut.osc_prefix, "FT/v2/");
  EXPECT_EQ(sut.osc_port, 9001);
  EXPECT_EQ(sut.osc_address, "127.0.0.1");  // the defaults
  EXPECT_EQ(sut.osc_shapes, "perfect-sync");
  EXPECT_EQ(Config{}.osc_port, 0) << "0: the protocol's port";
  TempFile bad("[output.osc]\nprotocol = \"midi\"\n");
  s = load_config_file(bad.path(), &sut);
  ASSERT_FALSE(s.ok());
  EXPECT_THAT(s.error().message(), HasSubstr("output.osc.protocol"));
  EXPECT_THAT(s.error().message(), HasSubstr("midi"));
  auto flags = resolve_args({"--audio", "sim:silence", "--model", "m.mtd", "--osc", "--osc-shapes",
                             "vrm", "--osc-address", "10.0.0.2"});
  ASSERT_TRUE(flags.ok()) << flags.error().message();
  EXPECT_TRUE(flags->osc_enabled);
  EXPECT_EQ(flags->osc_shapes, "vrm");
  EXPECT_EQ(flags->osc_address, "10.0.0.2");
}

TEST(Config, UnknownNestedKeysAndSectionsAreNamed) {
  TempFile key("[output.livelink]\nenabeld = true\n");
  Config sut;
  Status s = load_config_file(key.path(), &sut);
  ASSERT_FALSE(s.ok());
  EXPECT_THAT(s.error().message(), HasSubstr("output.livelink.enabeld: unknown key"));
  TempFile section("[output.smoke_signals]\nenabled = true\n");
  s = load_config_file(section.path(), &sut);
  ASSERT_FALSE(s.ok());
  EXPECT_THAT(s.error().message(), HasSubstr("output.smoke_signals: unknown section"));
  TempFile bare("[output]\nport = 1\n");
  s = load_config_file(bare.path(), &sut);
  ASSERT_FALSE(s.ok());
  EXPECT_THAT(s.error().message(), HasSubstr("output.port"));
  TempFile range("[output.livelink]\nport = 70000\n");
  s = load_config_file(range.path(), &sut);
  ASSERT_FALSE(s.ok());
  EXPECT_THAT(s.error().message(), HasSubstr("output.livelink.port"));
}

TEST(Config, AValueOfTheWrongTypeOrOutOfRangeNamesKeyAndValue) {
  TempFile type("[audio]\nperiod_ms = \"ten\"\n");
  TempFile range("[audio]\nperiod_ms = 5000\n");
  TempFile choice("[gpio]\nmute_mode = \"pause\"\n");
  Config sut;
  Status t = load_config_file(type.path(), &sut);
  Status r = load_config_file(range.path(), &sut);
  Status c = load_config_file(choice.path(), &sut);
  ASSERT_FALSE(t.ok());
  ASSERT_FALSE(r.ok());
  ASSERT_FALSE(c.ok());
  EXPECT_THAT(t.error().message(), HasSubstr(":2: audio.period_ms: expected an integer"));
  EXPECT_THAT(r.error().message(), HasSubstr("audio.period_ms: 5000 is out of range (5..1000)"));
  EXPECT_THAT(c.error().message(), HasSubstr("gpio.mute_mode: 'pause' is not one of close, stop"));
}

// A NaN passes `v < min || v > max` (every comparison with NaN is false): without its own check
// `speech_threshold_dbfs = nan` flags every frame as silence.
TEST(Config, ANonFiniteNumberInTheFileIsRefusedNamingFileAndKey) {
  for (const char* value : {"nan", "+nan", "-nan", "inf", "-inf"}) {
    TempFile f(std::string("[daemon]\nspeech_threshold_dbfs = ") + value + "\n");
    Config sut;
    Status s = load_config_file(f.path(), &sut);
    ASSERT_FALSE(s.ok()) << value;
    EXPECT_EQ(s.code(), Errc::kInvalidArgument);
    EXPECT_THAT(s.error().message(), HasSubstr(f.path() + ":2: daemon.speech_threshold_dbfs: "))
        << value;
    EXPECT_THAT(s.error().message(), HasSubstr("is not finite (-120..0)")) << value;
    EXPECT_EQ(sut.speech_threshold_dbfs, Config{}.speech_threshold_dbfs) << value;
  }
}

TEST(Config, ANonFiniteNumberIsRefusedForEveryNumericKey) {
  for (const auto& k : config_keys()) {
    if (!std::holds_alternative<double Config::*>(k.field)) continue;
    TempFile f("[" + std::string(k.section) + "]\n" + k.name + " = nan\n");
    Config sut;
    Status s = load_config_file(f.path(), &sut);
    ASSERT_FALSE(s.ok()) << k.dotted();
    EXPECT_THAT(s.error().message(), HasSubstr(k.dotted() + ": nan is not finite")) << k.dotted();
  }
  for (const auto& k : config_keys()) {
    if (!std::holds_alternative<int Config::*>(k.field) &&
        !std::holds_alternative<uint64_t Config::*>(k.field))
      continue;
    TempFile f("[" + std::string(k.section) + "]\n" + k.name + " = inf\n");
    Config sut;
    EXPECT_FALSE(load_config_file(f.path(), &sut).ok()) << k.dotted();
  }
}

TEST(Config, ANonFiniteFlagValueIsRefusedAsNotFinite) {
  for (const char* value : {"nan", "inf", "-inf", "1e999"}) {
    auto sut = resolve_args({"--speech-threshold-dbfs", value});
    ASSERT_FALSE(sut.ok()) << value;
    EXPECT_THAT(sut.error().message(), HasSubstr("--speech-threshold-dbfs: "));
    EXPECT_THAT(sut.error().message(), HasSubstr("is not finite (-120..0)")) << value;
  }
}

// A newline in a segment name was accepted (issue 21, item 6): it ends up in logs, unit files
// and /dev/shm listings as two lines.
TEST(Config, ASegmentNameWithAControlCharacterIsRefused) {
  for (const char* name : {"/mesh\ntalk", "/mesh\ttalk", "/mesh\x7f"}) {
    auto sut = resolve_args({"--audio", "sim:silence", "--model", "m.pt", "--shm", name});
    ASSERT_FALSE(sut.ok());
    EXPECT_THAT(sut.error().message(), HasSubstr("shm.name / --shm: "));
    EXPECT_THAT(sut.error().message(), HasSubstr("may not contain control characters"));
  }
  EXPECT_TRUE(
      resolve_args({"--audio", "sim:silence", "--model", "m.pt", "--shm", "/mesh-talk_2"}).ok());
}

TEST(Config, AMissingFileIsNotFoundNamingIt) {
  Config sut;
  Status s = load_config_file("/nonexistent/meshtalkd.toml", &sut);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.code(), Errc::kNotFound);
  EXPECT_THAT(s.error().message(), HasSubstr("/nonexistent/meshtalkd.toml"));
}

TEST(Config, BadFlagsAreNamed) {
  EXPECT_THAT(resolve_args({"--bogus"}).error().message(), HasSubstr("unknown flag --bogus"));
  EXPECT_THAT(resolve_args({"--seed"}).error().message(), HasSubstr("--seed needs a value"));
  EXPECT_THAT(resolve_args({"--seed", "two"}).error().message(),
              HasSubstr("--seed: 'two' is not a whole number"));
  EXPECT_THAT(resolve_args({"stray"}).error().message(), HasSubstr("unexpected argument 'stray'"));
  EXPECT_THAT(resolve_args({"--argmax=maybe"}).error().message(),
              HasSubstr("--argmax: 'maybe' is not true or false"));
}

TEST(Config, ValidationNamesTheMissingOrConflictingKey) {
  EXPECT_THAT(resolve_args({"--model", "m.pt"}).error().message(), HasSubstr("no audio source"));
  EXPECT_THAT(resolve_args({"--audio", "sim:silence"}).error().message(), HasSubstr("no model"));
  EXPECT_THAT(resolve_args({"--audio", "sim:silence", "--model", "m", "--gpio", "gpiochip0"})
                  .error()
                  .message(),
              HasSubstr("'gpiochip0' is not gpiod:CHIP, sim or none"));
  EXPECT_THAT(
      resolve_args({"--audio", "sim:silence", "--model", "m", "--gpio", "sim", "--led-line", "0"})
          .error()
          .message(),
      HasSubstr("gpio.mute_line and gpio.led_line are both line 0"));
  EXPECT_THAT(resolve_args({"--audio", "sim:silence", "--model", "m", "--shm", "meshtalk"})
                  .error()
                  .message(),
              HasSubstr("must start with '/'"));
  EXPECT_THAT(resolve_args({"--audio", "alsa:default", "--model", "m", "--faults", "loss@1+1"})
                  .error()
                  .message(),
              HasSubstr("fault injection needs a sim: source"));
}

TEST(Config, ValidationErrorsOfAFileNameTheFile) {
  TempFile f("[model]\npath = \"m.pt\"\n");
  auto sut = resolve_args({"--config", f.path()});
  ASSERT_FALSE(sut.ok());
  EXPECT_THAT(sut.error().message(), HasSubstr("(configuration " + f.path() + ")"));
}

TEST(Config, TomlOutputReadsBackToTheSameConfiguration) {
  Config c;
  c.audio_source = "sim:talker:3";
  c.model_path = "/m \"quoted\".pt";
  // Found by fuzzing (fuzz_config): a control character was written raw, which TOML refuses.
  c.template_path = std::string("/t\r\x01\x7f\t\\.obj");
  c.seed = 18446744073709551615ull >> 1;
  c.mute_mode = MuteMode::kStop;
  c.speech_threshold_dbfs = -37.25;
  TempFile f(to_toml(c));
  Config sut;
  ASSERT_TRUE(load_config_file(f.path(), &sut).ok());
  sut.config_file.clear();
  EXPECT_EQ(sut, c);
}

TEST(Config, ChangedKeysListsExactlyTheKeysThatDiffer) {
  Config a, b;
  b.seed = 5;
  b.slots = 8;
  EXPECT_EQ(changed_keys(a, b), (std::vector<std::string>{"model.seed", "shm.slots"}));
  EXPECT_TRUE(changed_keys(a, a).empty());
}

TEST(Config, EveryKeyHasAFlagAndTheExampleFileAndTheManualHaveEveryKey) {
  const std::string example_path = kSource + "/firmware-host/daemon/meshtalkd.toml";
  const std::string manual = read_all(kSource + "/docs/daemon.md");
  const std::string example = read_all(example_path);
  Config parsed;
  ASSERT_TRUE(load_config_file(example_path, &parsed).ok());
  for (const ConfigKey& k : config_keys()) {
    EXPECT_EQ(find_key_by_flag(k.flag), &k) << k.dotted();
    EXPECT_THAT(example, HasSubstr(std::string(k.name) + " = ")) << k.dotted();
    EXPECT_THAT(manual, HasSubstr("`" + k.dotted() + "`")) << k.dotted();
    EXPECT_THAT(manual, HasSubstr("`" + std::string(k.flag))) << k.flag;
  }
}

TEST(Config, TheExampleFileHoldsTheDefaultsBesidesItsPaths) {
  Config sut;
  ASSERT_TRUE(load_config_file(kSource + "/firmware-host/daemon/meshtalkd.toml", &sut).ok());
  const Config defaults;
  for (const std::string& k : changed_keys(defaults, sut))
    EXPECT_THAT(k, ::testing::AnyOf("audio.source", "model.path")) << k;
}

TEST(Config, UsageListsEveryFlag) {
  const std::string sut = usage();
  for (const ConfigKey& k : config_keys()) EXPECT_THAT(sut, HasSubstr(k.flag));
  EXPECT_THAT(sut, HasSubstr("--check-config"));
}

}  // namespace
}  // namespace mt::daemon
