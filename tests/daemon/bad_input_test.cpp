// The bad-input table (issue 21): what a careless or hostile user hands meshtalkd and meshtalk —
// broken configuration files, flags, models, templates, audio files and specs, GPIO chips,
// segment names — each refused with the exit code and a message that names the real cause,
// never a crash, a hang or silence. One row per input; the parsers' own edge cases are in their
// unit tests and fuzz seeds (tests/fuzz/corpus/).
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <iterator>
#include <random>
#include <string>
#include <vector>

#include "process_util.h"

namespace mt::daemon {
namespace {

namespace fs = std::filesystem;
using testing::Child;
using namespace std::chrono_literals;

enum class Tool { kMeshtalkd, kMeshtalk, kMeshtalkLab };

// A file the row writes into its folder before running. `content` is the text, or one of:
//   "<dir>" a folder, "<fifo>" a FIFO, "<garbage>" 4 KiB of random bytes, "<half-model>" the
//   first half of the float test model, "<model>" a link to it (in a folder without its
//   template), "<wav:RATE:FRAMES>" a 16-bit mono WAV of silence.
// {dir} and {model} in the text are replaced as in the arguments.
struct File {
  std::string name;
  std::string content;
};

struct Row {
  std::string name;
  Tool tool;
  std::vector<std::string> args;  // {dir}: the row's folder, {model}: the test device model
                                  // file, {model_pt}: its TorchScript file, {shm}: a segment
                                  // name of its own
  std::vector<File> files;
  int exit_code;
  std::string message;  // what stderr must hold
};

void PrintTo(const Row& row, std::ostream* os) { *os << row.name; }

// A configuration file holding the model path, then `extra`.
File config(const std::string& extra) {
  return {"c.toml", "[model]\npath = \"{model}\"\n" + extra};
}

// meshtalkd --check-config with a configuration file (and a silent source from the flags).
Row config_row(std::string name, const std::string& extra, std::string message) {
  return {std::move(name),
          Tool::kMeshtalkd,
          {"--config", "{dir}/c.toml", "--audio", "sim:silence", "--check-config"},
          {config(extra)},
          1,
          std::move(message)};
}

// meshtalkd --check-config --config {dir}/c.toml, with `files` as they are (no model path).
Row config_file_row(std::string name, std::vector<File> files, std::string message) {
  return {std::move(name),
          Tool::kMeshtalkd,
          {"--config", "{dir}/c.toml", "--check-config"},
          std::move(files),
          1,
          std::move(message)};
}

// meshtalkd --check-config on a silent source with the test model, plus `args`.
Row check_row(std::string name, std::vector<std::string> args, std::vector<File> files,
              std::string message, int exit_code = 1) {
  std::vector<std::string> a = {"--audio", "sim:silence", "--model",       "{model}",
                                "--shm",   "{shm}",       "--check-config"};
  a.insert(a.end(), args.begin(), args.end());
  return {std::move(name), Tool::kMeshtalkd, a, std::move(files), exit_code, std::move(message)};
}

// The same with --audio replaced.
Row audio_row(std::string name, const std::string& spec, std::vector<File> files,
              std::string message) {
  return {std::move(name),
          Tool::kMeshtalkd,
          {"--model", "{model}", "--shm", "{shm}", "--check-config", "--audio", spec},
          std::move(files),
          1,
          std::move(message)};
}

Row tool_row(std::string name, std::vector<std::string> args, std::vector<File> files,
             int exit_code, std::string message) {
  return {std::move(name),  Tool::kMeshtalk, std::move(args),
          std::move(files), exit_code,       std::move(message)};
}

// The same for the lab's tool, meshtalk-lab.
Row lab_row(std::string name, std::vector<std::string> args, std::vector<File> files, int exit_code,
            std::string message) {
  Row r =
      tool_row(std::move(name), std::move(args), std::move(files), exit_code, std::move(message));
  r.tool = Tool::kMeshtalkLab;
  return r;
}

const std::vector<Row>& rows() {
  static const std::vector<Row> r = {
      // ---- configuration files ----
      config_row("ConfigUnknownSection", "[microphone]\nsource = \"x\"\n",
                 "c.toml:3: microphone: unknown section"),
      config_row("ConfigUnknownKey", "[daemon]\nstatus_intervl_ms = 5\n",
                 "c.toml:4: daemon.status_intervl_ms: unknown key"),
      config_row("ConfigStringForANumber", "[daemon]\nstatus_interval_ms = \"fast\"\n",
                 "c.toml:4: daemon.status_interval_ms: expected an integer"),
      config_row("ConfigNan", "[daemon]\nspeech_threshold_dbfs = nan\n",
                 "daemon.speech_threshold_dbfs: nan is not finite"),
      config_row("ConfigInfinity", "[daemon]\nspeech_threshold_dbfs = -inf\n",
                 "daemon.speech_threshold_dbfs: -inf is not finite"),
      config_row("ConfigNegativeSeed", "seed = -1\n", "model.seed: -1 is out of range"),
      config_row("ConfigFractionForAnInteger", "[audio]\nperiod_ms = 1e99\n",
                 "audio.period_ms: expected an integer"),
      config_row("ConfigSlotsOutOfRange", "[shm]\nslots = 2000\n",
                 "shm.slots: 2000 is out of range (3..1024)"),
      config_row("ConfigDuplicateKey", "[daemon]\nlog_level = \"info\"\nlog_level = \"debug\"\n",
                 "c.toml:5:13: Error while parsing key-value pair: cannot redefine"),
      config_row("ConfigSyntaxError", "[audio\n", "c.toml:3:7: Error while parsing table header"),
      config_row("ConfigUnknownChoice", "[gpio]\nmute_mode = \"loud\"\n",
                 "gpio.mute_mode: 'loud' is not one of close, stop"),
      config_row("ConfigUnknownLogLevel", "[daemon]\nlog_level = \"chatty\"\n",
                 "daemon.log_level: 'chatty' is not one of debug, info, warn, error"),
      config_row("ConfigSegmentNameWithANewline", "[shm]\nname = \"/a\\nb\"\n",
                 "shm.name / --shm: '/a\nb'"),
      config_row("ConfigSegmentNameWithASlash", "[shm]\nname = \"/a/b\"\n",
                 "a segment name may not contain '/' after the first"),
      config_row("ConfigSegmentNameTooLong", "[shm]\nname = \"/" + std::string(300, 'a') + "\"\n",
                 "shm.name"),
      config_row("ConfigSectionIsAKey", "audio = 3\n", "model.audio: unknown key"),
      config_file_row("ConfigBinaryGarbage", {{"c.toml", "<garbage>"}}, "c.toml:1:"),
      config_file_row("ConfigIsADirectory", {{"c.toml", "<dir>"}},
                      "configuration file {dir}/c.toml is a directory"),
      config_file_row("ConfigIsAFifo", {{"c.toml", "<fifo>"}},
                      "configuration file {dir}/c.toml is not a regular file"),
      config_file_row("ConfigMissing", {}, "configuration file {dir}/c.toml does not exist"),

      // ---- flags ----
      {"FlagUnknown", Tool::kMeshtalkd, {"--frobnicate"}, {}, 2, "--frobnicate"},
      {"FlagWithoutItsValue", Tool::kMeshtalkd, {"--model"}, {}, 2, "--model"},
      check_row("FlagNotANumber", {"--slots", "many"}, {}, "--slots: 'many' is not a whole number"),
      check_row("FlagOutOfRange", {"--slots", "0"}, {}, "--slots: 0 is out of range (3..1024)"),
      check_row("FlagNegativePeriod", {"--period-ms", "-5"}, {},
                "--period-ms: -5 is out of range (5..1000)"),
      {"NoModelAtAll",
       Tool::kMeshtalkd,
       {"--audio", "sim:silence", "--check-config"},
       {},
       1,
       "no model: set model.path or --model"},

      // ---- models ----
      check_row("ModelMissing", {"--model", "{dir}/none.pt"}, {},
                "model file {dir}/none.pt does not exist"),
      check_row("ModelIsADirectory", {"--model", "{dir}/m.pt"}, {{"m.pt", "<dir>"}},
                "model file {dir}/m.pt is a directory"),
      check_row("ModelEmpty", {"--model", "{dir}/m.mtd"}, {{"m.mtd", ""}},
                "{dir}/m.mtd: not a model file"),
      check_row("ModelTruncated", {"--model", "{dir}/m.mtd"}, {{"m.mtd", "<half-model>"}},
                "{dir}/m.mtd: the file's checksum does not match its contents"),
      check_row("ModelGarbage", {"--model", "{dir}/m.mtd"}, {{"m.mtd", "<garbage>"}},
                "not a model file"),
      check_row("ModelText", {"--model", "{dir}/m.mtd"}, {{"m.mtd", "hello\n"}},
                "not a model file"),
      check_row("ModelTorchScript", {"--model", "{model_pt}"}, {},
                "this program runs device model files only"),

      // ---- templates ----
      check_row("TemplateNan", {"--template", "{dir}/t.obj"}, {{"t.obj", "v nan 0 0\n"}},
                "t.obj:1:3: vertex coordinate 0 is 'nan', not finite"),
      check_row("TemplateFarAway", {"--template", "{dir}/t.obj"}, {{"t.obj", "v 1e38 0 0\n"}},
                "t.obj:1:3: vertex 1 is 1e+38 from the origin, beyond the bound"),
      check_row("TemplateJunkInAVertex", {"--template", "{dir}/t.obj"},
                {{"t.obj", "v 1.0 abc 2.0\n"}},
                "t.obj:1:7: vertex coordinate 1 is 'abc', not a number"),
      check_row("TemplateFaceIndexOutOfRange", {"--template", "{dir}/t.obj"},
                {{"t.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n"}},
                "t.obj:4:7: face vertex reference 9 is out of range"),
      check_row("TemplateOfAnotherFace", {"--template", "{dir}/t.obj"},
                {{"t.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"}},
                "t.obj: 3 vertices, but the model"),
      check_row("TemplateBinaryGarbage", {"--template", "{dir}/t.obj"}, {{"t.obj", "<garbage>"}},
                "binary data, not OBJ text"),
      check_row("TemplatePlyBodyTooShort", {"--template", "{dir}/t.ply"},
                {{"t.ply",
                  "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\n"
                  "property float y\nproperty float z\nend_header\n0 0 0\n"}},
                "t.ply: the body ends before PLY vertex 2"),
      check_row("TemplateUnsupportedFormat", {"--template", "{dir}/t.stl"},
                {{"t.stl", "solid x\nendsolid x\n"}}, "mesh format '.stl' not supported"),
      check_row("TemplateMissing", {"--template", "{dir}/none.obj"}, {},
                "mesh file {dir}/none.obj does not exist"),
      check_row("DefaultTemplateMissing", {"--model", "{dir}/m.pt"}, {{"m.pt", "<model>"}},
                "default template: mesh file {dir}/template.ply does not exist (the model's "
                "folder ships none: write it from the face model with `meshtalk-lab facekit "
                "template --out {dir}/template.ply`"),
      check_row("FacekitFlagRemoved", {"--facekit", "{dir}"}, {},
                "unknown flag --facekit (removed: the default template is template.ply beside "
                "the model",
                2),
      config_row("FacekitKeyRemoved", "facekit = \"\"\n",
                 "c.toml:3: model.facekit: unknown key (removed: the default template is "
                 "template.ply beside the model"),
      check_row("EngineFlagRemoved", {"--engine", "onednn"}, {},
                "unknown flag --engine (removed: meshtalkd runs device model files on its native "
                "int8 kernels",
                2),
      config_row(
          "ThreadsKeyRemoved", "threads = 2\n",
          "c.toml:3: model.threads: unknown key (removed: meshtalkd runs device model files"),
      config_row("Int8FallbackKeyRemoved", "int8_fallback = \"m.pt\"\n",
                 "c.toml:3: model.int8_fallback: unknown key (removed: use model.fallback"),

      // ---- audio ----
      audio_row("AudioFileMissing", "sim:{dir}/none.wav", {},
                "audio file {dir}/none.wav does not exist"),
      audio_row("AudioFileIsADirectory", "sim:{dir}/a.wav", {{"a.wav", "<dir>"}},
                "audio file {dir}/a.wav is a directory"),
      audio_row("AudioFileGarbage", "sim:{dir}/a.wav", {{"a.wav", "<garbage>"}},
                "audio file {dir}/a.wav cannot be read"),
      audio_row("AudioFileWithoutFrames", "sim:{dir}/a.wav", {{"a.wav", "<wav:16000:0>"}},
                "audio file {dir}/a.wav is empty"),
      audio_row("AudioFileAtOneHertz", "sim:{dir}/a.wav", {{"a.wav", "<wav:1:100>"}},
                "sample rate 1 Hz is below 8000 Hz"),
      audio_row("AudioSpecUnknownScheme", "pulse:default", {},
                "audio source 'pulse:default': expected alsa:PCM_NAME"),
      audio_row("AudioSpecEmpty", "", {}, "no audio source: set audio.source or --audio"),
      audio_row("AudioNoiseSeedBeyond64Bits", "sim:noise:18446744073709551616", {},
                "seed 18446744073709551616 is out of range"),
      audio_row("AudioToneAboveNyquist", "sim:tone:1e9", {},
                "tone:1e+09: 1e+09 Hz is not below the Nyquist frequency 8000 Hz"),
      audio_row("AudioToneNan", "sim:tone:nan", {},
                "signal 'tone:nan': needs a positive frequency"),
      audio_row("AudioTalkerInTheDaemon", "sim:talker:1", {},
                "the synthetic talker belongs to the lab and is not part of this program"),
      check_row("FaultScriptUnknownKind", {"--faults", "explode@1+1"}, {},
                "unknown fault kind 'explode'"),
      check_row("FaultScriptNegativeTime", {"--faults", "stall@-1+1"}, {},
                "fault script entry 'stall@-1+1': bad start time"),
      // Not found by --check-config (which opens no PCM): the daemon stops at once.
      {"AlsaPcmNotDefined",
       Tool::kMeshtalkd,
       {"--audio", "alsa:nosuchpcm", "--model", "{model}", "--shm", "{shm}"},
       {},
       1,
       "cannot open the microphone: no such ALSA device 'nosuchpcm'"},

      // ---- GPIO ----
      check_row("GpioUnknownBackEnd", {"--gpio", "spi:0"}, {},
                "'spi:0' is not gpiod:CHIP, sim or none"),
      check_row("GpioChipMissing", {"--gpio", "gpiod:/dev/gpiochip97"}, {},
                "no GPIO chip '/dev/gpiochip97'"),

      // ---- the meshtalk tool ----
      tool_row("ToolUnknownCommand", {"frobnicate"}, {}, 2, "unknown command 'frobnicate'"),
      tool_row("WatchBadSegmentName", {"watch", "--shm", "no slash", "--wait-ms", "100"}, {}, 1,
               "bad segment name \"no slash\": a segment name must start with '/'"),
      tool_row("WatchAbsentSegment", {"watch", "--shm", "{shm}", "--wait-ms", "100"}, {}, 1,
               "no segment {shm}: is the daemon running?"),
      tool_row("RecordAbsentSegment",
               {"record", "--shm", "{shm}", "--out", "{dir}/rec", "--wait-ms", "100"}, {}, 1,
               "no segment {shm}: is the daemon running?"),
      tool_row("BenchShmTooManyVertices", {"bench", "shm", "--vertices", "99999999"}, {}, 2,
               "--vertices 99999999 is out of range"),
      tool_row("BenchModelIsTheLabs", {"bench", "--model", "{model}"}, {}, 2,
               "a model is benchmarked by the lab's tool: meshtalk-lab bench --model M"),
      tool_row("FeedTalkerIsTheLabs",
               {"feed", "--audio", "sim:talker:3", "--shm", "{shm}", "--mesh", "{dir}/t.ply"}, {},
               1, "the synthetic talker belongs to the lab and is not part of this program"),
      tool_row("FeedWithoutAMesh", {"feed", "--audio", "sim:silence", "--shm", "{shm}"}, {}, 2,
               "--mesh"),
      lab_row("LabUnknownCommand", {"frobnicate"}, {}, 2, "unknown command 'frobnicate'"),
      lab_row("AnimateAudioMissing",
              {"animate", "--model", "{model}", "--audio", "{dir}/none.wav", "--out", "{dir}/out"},
              {}, 1, "audio file {dir}/none.wav does not exist"),
      lab_row("AnimateAudioGarbage",
              {"animate", "--model", "{model}", "--audio", "{dir}/a.wav", "--out", "{dir}/out"},
              {{"a.wav", "<garbage>"}}, 1, "audio file {dir}/a.wav cannot be read"),
      lab_row("AnimateModelGarbage",
              {"animate", "--model", "{dir}/m.pt", "--audio", "{dir}/a.wav", "--out", "{dir}/out"},
              {{"m.pt", "<garbage>"}, {"a.wav", "<wav:16000:16000>"}}, 1,
              "not a TorchScript model file"),
      lab_row("FeedTalkerWithoutSentences",
              {"feed", "--audio", "sim:talker:1:0", "--shm", "{shm}", "--mesh", "{dir}/t.ply"}, {},
              1, "expected sim:talker:SEED or sim:talker:SEED:SENTENCES (1..100)"),
      tool_row("FeedAudioMissing",
               {"feed", "--audio", "sim:{dir}/none.wav", "--shm", "{shm}", "--mesh", "{dir}/t.ply"},
               {}, 1, "audio file {dir}/none.wav does not exist"),
  };
  return r;
}

std::string replace_all(std::string s, const std::string& from, const std::string& to) {
  for (std::size_t at = s.find(from); at != std::string::npos; at = s.find(from, at + to.size()))
    s.replace(at, from.size(), to);
  return s;
}

std::string wav(int rate, int frames) {
  std::string out;
  auto put32 = [&](uint32_t v) {
    for (int i = 0; i < 4; ++i) out += static_cast<char>((v >> (8 * i)) & 0xff);
  };
  auto put16 = [&](uint16_t v) {
    out += static_cast<char>(v & 0xff);
    out += static_cast<char>(v >> 8);
  };
  const auto data = static_cast<uint32_t>(frames) * 2;
  out += "RIFF";
  put32(36 + data);
  out += "WAVEfmt ";
  put32(16);
  put16(1);  // PCM
  put16(1);  // mono
  put32(static_cast<uint32_t>(rate));
  put32(static_cast<uint32_t>(rate) * 2);
  put16(2);
  put16(16);
  out += "data";
  put32(data);
  out.append(data, '\0');
  return out;
}

void write_file(const fs::path& path, const std::string& content, const std::string& dir) {
  if (content == "<dir>") {
    fs::create_directory(path);
  } else if (content == "<fifo>") {
    ASSERT_EQ(::mkfifo(path.c_str(), 0600), 0) << path;
  } else if (content == "<model>") {
    fs::create_symlink(testing::kDeviceModel, path);
  } else {
    std::string bytes;
    if (content == "<garbage>") {
      std::mt19937 rng(21);
      for (int i = 0; i < 4096; ++i) bytes += static_cast<char>(rng() & 0xff);
    } else if (content == "<half-model>") {
      std::ifstream in(testing::kDeviceModel, std::ios::binary);
      bytes.assign(std::istreambuf_iterator<char>(in), {});
      ASSERT_GT(bytes.size(), 1000u) << testing::kDeviceModel;
      bytes.resize(bytes.size() / 2);
    } else if (content.rfind("<wav:", 0) == 0) {
      int rate = 0, frames = 0;
      ASSERT_EQ(std::sscanf(content.c_str(), "<wav:%d:%d>", &rate, &frames), 2) << content;
      bytes = wav(rate, frames);
    } else {
      bytes = replace_all(replace_all(content, "{dir}", dir), "{model}", testing::kDeviceModel);
    }
    std::ofstream(path, std::ios::binary) << bytes;
  }
}

class BadInput : public ::testing::TestWithParam<Row> {};

TEST_P(BadInput, IsRefusedNamingTheCause) {
  const Row& row = GetParam();
  const fs::path dir =
      fs::temp_directory_path() / ("mt-bad-input-" + row.name + "-" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  const std::string shm = testing::unique_segment("bad");
  auto expand = [&](const std::string& s) {
    return replace_all(replace_all(replace_all(replace_all(s, "{dir}", dir.string()), "{model}",
                                               testing::kDeviceModel),
                                   "{model_pt}", testing::kInt8Model),
                       "{shm}", shm);
  };
  for (const File& f : row.files) write_file(dir / f.name, f.content, dir.string());
  std::vector<std::string> args;
  for (const std::string& a : row.args) args.push_back(expand(a));

  const char* program = row.tool == Tool::kMeshtalkd  ? MESHTALKD_BIN
                        : row.tool == Tool::kMeshtalk ? MESHTALK_BIN
                                                      : MESHTALK_LAB_BIN;
  auto child = Child::spawn(program, args);
  ASSERT_TRUE(child);
  const int code = child->wait(60s);
  std::cout << "exit " << code << ", stderr: " << child->err();  // the message, for a reader
  EXPECT_NE(code, -1) << "hung for 60 s";
  EXPECT_EQ(code, row.exit_code) << "stderr: " << child->err();
  EXPECT_THAT(child->err(), ::testing::HasSubstr(expand(row.message)));
  EXPECT_EQ(child->err().find("terminate called"), std::string::npos) << child->err();
  fs::remove_all(dir);
}

INSTANTIATE_TEST_SUITE_P(Table, BadInput, ::testing::ValuesIn(rows()),
                         [](const ::testing::TestParamInfo<Row>& i) { return i.param.name; });

}  // namespace
}  // namespace mt::daemon
