// meshtalk feed: microphone -> shared memory, without a model. Exercises the transport end to
// end with real capture timing: every 1/30 s of audio becomes one frame carrying the audio's
// capture time, a speech/silence flag from its level, and the degraded flag after lost audio.
// The mesh published is the template itself, unanimated (the model arrives with the daemon).
#include <cmath>
#include <cstdio>
#include <iostream>

#include "args.h"
#include "commands.h"
#include "frame_stream.h"
#include "meshtalk/shm_layout.h"
#include "mt/core/clock.h"
#include "mt/core/json.h"
#include "mt/core/log.h"
#include "mt/core/stats.h"
#include "mt/hostcommon/audio_spec.h"
#include "mt/mesh/mesh_io.h"
#include "mt/shm/writer.h"

namespace mt::cli {
namespace {

constexpr int kRate = 16000;
constexpr int kFps = 30;
// A frame is speech when its RMS is above -40 dBFS.
constexpr double kSpeechRms = 0.01;
// --seconds counts audio, but a device that delivers none (an ALSA card that is absent, which
// the source waits for) must not keep feed running for ever: it gives up this long after the
// audio asked for should have been there.
constexpr int64_t kWallGraceNs = 2 * kNsPerSec;

// First stream sample of frame k, the smallest p with p * 30 / 16000 == k.
uint64_t frame_start(uint64_t k) { return (k * kRate + kFps - 1) / kFps; }

}  // namespace

int cmd_feed(std::span<const std::string> argv) {
  std::string audio, shm_name, mesh_path, faults, alsa_config, group;
  uint64_t seconds = 0;
  bool loop = false, json = false;
  Args args("meshtalk feed --audio SPEC --shm NAME --mesh FILE [options]",
            "Capture audio and publish one frame per 1/30 s of it to a shared-memory segment:\n"
            "the template mesh (unanimated), the capture time of the frame's audio, and flags\n"
            "(speech or silence by level; degraded after lost audio). A transport and timing\n"
            "exerciser: it runs no model.\n"
            "SPEC: alsa:PCM_NAME | sim:FILE.wav | sim:tone:HZ | sim:babble:SEED | sim:noise:SEED\n"
            "      (and sim:talker:SEED in meshtalk-lab feed)");
  args.option("--audio", &audio, "SPEC", "audio source", Args::kRequired)
      .option("--shm", &shm_name, "NAME", "segment name, e.g. /meshtalk", Args::kRequired)
      .option("--mesh", &mesh_path, "FILE",
              "template mesh, OBJ or PLY (models/template.ply: the shipped model's)",
              Args::kRequired)
      .flag("--loop", &loop, "sim files: replay from the start when they end")
      .option("--faults", &faults, "SCRIPT", "inject faults, e.g. 'overrun@2+0.1; loss@5+1'")
      .option("--alsa-config", &alsa_config, "FILE", "ALSA configuration to resolve the PCM in")
      .option("--group", &group, "GROUP", "let GROUP read the segment (mode 0640)")
      .option("--seconds", &seconds, "N",
              "stop after N seconds of audio (default: until the "
              "source ends or a signal); a device that has not delivered them 2 s after that is "
              "an error")
      .flag("--json", &json, "print one JSON summary line on stdout at the end");
  if (auto code = args.parse(argv)) return *code;

  auto source = hostcommon::make_audio_source(audio, {.loop = loop, .faults = faults, .alsa_config = alsa_config});
  if (!source.ok()) {
    std::cerr << "meshtalk feed: " << source.error().message() << "\n";
    return 1;
  }
  auto face = mesh::read_mesh(mesh_path);
  if (!face.ok()) {
    std::cerr << "meshtalk feed: template: " << face.error().message() << "\n";
    return 1;
  }
  hal::AudioSource& mic = **source;
  if (Status s = mic.open(hal::AudioConfig{}); !s.ok()) {
    std::cerr << "meshtalk feed: " << s.error().message() << "\n";
    return 1;
  }
  shm::WriterOptions wo;
  wo.name = shm_name;
  wo.vertex_count = static_cast<uint32_t>(face->positions.size() / 3);
  wo.triangles = face->triangles;
  wo.fps_num = kFps;
  wo.group = group;
  auto writer = shm::Writer::create(wo);
  if (!writer.ok()) {
    std::cerr << "meshtalk feed: " << writer.error().message() << "\n";
    return 1;
  }
  install_stop_signals();
  MT_LOG(kInfo) << "feeding " << shm_name << " from " << mic.description();

  std::vector<float> block(160);
  uint64_t frame = 0, published = 0, speech = 0, overruns = 0, gone = 0;
  double sum_squares = 0;
  uint64_t in_frame = 0;         // samples of the current frame seen so far
  int64_t frame_capture_ns = 0;  // capture time of the current frame's first sample
  bool degraded = false, was_gone = false;
  std::vector<double> latency_ms;
  SlidingWindow latency_window(300);
  int64_t next_stats_ns = 0;
  const uint64_t stop_at = seconds > 0 ? seconds * kRate : UINT64_MAX;
  // Wall time, so that a device that never delivers still ends a --seconds run.
  const bool bounded = seconds > 0 && seconds <= static_cast<uint64_t>(INT64_MAX / kNsPerSec / 2);
  const int64_t give_up_ns =
      bounded ? monotonic_now_ns() + static_cast<int64_t>(seconds) * kNsPerSec + kWallGraceNs
              : INT64_MAX;
  uint64_t captured = 0;  // stream position reached, in samples (lost audio included)
  std::string failure, last_problem;

  while (!stop_requested()) {
    if (monotonic_now_ns() >= give_up_ns) {
      const double waited = static_cast<double>(seconds) + kWallGraceNs / 1e9;
      char what[160];
      if (captured == 0) {
        std::snprintf(what, sizeof what, " never delivered any audio in %.0f s", waited);
      } else {
        std::snprintf(what, sizeof what, " delivered only %.2f s of the %llu s of audio asked for "
                      "in %.0f s", static_cast<double>(captured) / kRate,
                      static_cast<unsigned long long>(seconds), waited);
      }
      failure = "the audio source " + audio + what +
                (last_problem.empty() ? std::string() : " (last: " + last_problem + ")");
      break;
    }
    auto r = mic.read(block, 200 * kNsPerMs);
    if (!r.ok()) {
      const Errc c = r.error().code();
      if (c != Errc::kTimeout) last_problem = r.error().message();
      if (c == Errc::kEndOfStream) break;
      if (c == Errc::kOverrun) {
        ++overruns;
        degraded = true;
        MT_LOG(kWarn) << r.error().message();
      } else if (c == Errc::kDeviceGone) {
        if (!was_gone) MT_LOG(kWarn) << r.error().message();
        was_gone = true;
        ++gone;
        degraded = true;
      } else if (c != Errc::kTimeout) {
        failure = r.error().message();
        break;
      }
      continue;
    }
    if (was_gone) MT_LOG(kInfo) << "audio back: " << mic.description();
    was_gone = false;
    const hal::AudioBlock& b = *r;
    captured = b.position + b.frames;
    for (std::size_t i = 0; i < b.frames; ++i) {
      const uint64_t pos = b.position + i;
      const uint64_t k = pos * kFps / kRate;
      if (k != frame || in_frame == 0) {
        if (k != frame && in_frame > 0) {
          // Publish the finished frame; a jump in k (lost audio) leaves a gap in frame numbers.
          const double rms = std::sqrt(sum_squares / static_cast<double>(in_frame));
          uint32_t flags = rms > kSpeechRms ? MT_SHM_FLAG_SPEECH : MT_SHM_FLAG_SILENCE;
          if (degraded) flags |= MT_SHM_FLAG_DEGRADED;
          Status s = (*writer)->publish({frame, frame_capture_ns, flags}, face->positions);
          if (!s.ok()) {
            failure = s.error().message();
            break;
          }
          const double lat = static_cast<double>(monotonic_now_ns() - frame_capture_ns) / 1e6;
          latency_ms.push_back(lat);
          latency_window.push(lat);
          ++published;
          speech += (flags & MT_SHM_FLAG_SPEECH) != 0;
          degraded = false;
        }
        frame = k;
        in_frame = 0;
        sum_squares = 0;
        frame_capture_ns = b.capture_ns + static_cast<int64_t>(i) * kNsPerSec / kRate;
        if (pos != frame_start(k)) degraded = true;  // the frame's start was lost
      }
      sum_squares += static_cast<double>(block[i]) * block[i];
      ++in_frame;
    }
    if (!failure.empty() || b.position + b.frames >= stop_at) break;
    if (const int64_t now = monotonic_now_ns(); now >= next_stats_ns) {
      next_stats_ns = now + kNsPerSec;
      shm::WriterStats st;
      st.audio_overruns = overruns;
      st.latency_p50_us = static_cast<uint32_t>(latency_window.quantile(0.5) * 1000);
      st.latency_p99_us = static_cast<uint32_t>(latency_window.quantile(0.99) * 1000);
      (*writer)->set_stats(st);
    }
  }

  if (json) {
    JsonObject o;
    o.add("frames", published)
        .add("speech_frames", speech)
        .add("overruns", overruns)
        .add("lost_frames", mic.lost_frames())
        .add("device_gone_reads", gone)
        .add("latency_ms_p50", quantile(latency_ms, 0.5))
        .add("latency_ms_p99", quantile(latency_ms, 0.99))
        .add("source", mic.description())
        .add("shm", shm_name);
    if (!failure.empty()) o.add("error", failure);
    std::cout << o.str() << "\n";
  }
  if (!failure.empty()) {
    std::cerr << "meshtalk feed: " << failure << "\n";
    return 1;
  }
  return 0;
}

}  // namespace mt::cli
