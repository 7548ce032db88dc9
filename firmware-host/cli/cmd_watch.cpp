// meshtalk watch: attach to a segment and report what a renderer would see.
#include <unistd.h>

#include <algorithm>
#include <cinttypes>
#include <cstdio>
#include <iostream>

#include "args.h"
#include "commands.h"
#include "frame_stream.h"
#include "mt/core/clock.h"
#include "mt/core/json.h"
#include "mt/core/stats.h"

namespace mt::cli {

int cmd_watch(std::span<const std::string> argv) {
  std::string name;
  uint64_t frames_wanted = 0;
  int timeout_ms = 2000;
  int wait_ms = 0;
  bool json = false, show_weights = false;
  Args args(
      "meshtalk watch --shm NAME [--frames N] [--timeout-ms T] [--wait-ms W] [--weights] [--json]",
      "Attach to a mesh segment through libmeshtalk-client and report frame rate, frame\n"
      "age (now minus capture time), torn-read retries, missed frames and writer\n"
      "restarts (re-attaching automatically), then the writer's statistics from the\n"
      "segment header (frames published and dropped, audio overruns, sound-to-mesh\n"
      "latency p50/p99). --weights: the frames' blendshape weights too (the largest in each\n"
      "report line; mean and largest of each at the end). Stops after N frames or on\n"
      "SIGINT/SIGTERM.");
  args.option("--shm", &name, "NAME", "segment name, e.g. /meshtalk", Args::kRequired)
      .option("--frames", &frames_wanted, "N", "stop after N frames (default 0: until a signal)")
      .option("--timeout-ms", &timeout_ms, "T",
              "fail when no frame arrives for T ms (default 2000; < 0: wait forever)")
      .option("--wait-ms", &wait_ms, "W",
              "wait up to W ms for the segment to appear (default 0: fail at once)")
      .flag("--weights", &show_weights, "show the blendshape weights the frames carry")
      .flag("--json", &json, "print one JSON summary line on stdout at the end");
  if (auto code = args.parse(argv)) return *code;

  install_stop_signals();
  auto stream = FrameStream::open(name, wait_ms);
  if (!stream) {
    std::cerr << "meshtalk watch: " << stream.error().message() << "\n";
    return 1;
  }
  FrameStream& s = **stream;
  const bool tty = ::isatty(STDERR_FILENO) == 1;
  const bool progress = tty || !json;

  uint64_t frames = 0, missed = 0, speech = 0, silence = 0, muted = 0, degraded = 0;
  uint64_t last_frame = 0;
  int64_t first_ns = 0, last_ns = 0, next_report_ns = monotonic_now_ns() + kNsPerSec;
  std::vector<double> ages_ms;
  std::string failure;
  std::vector<std::string> names = s.weight_names();
  std::vector<double> weight_sum(names.size(), 0.0), weight_max(names.size(), 0.0);
  uint64_t weighted_frames = 0;
  if (show_weights && names.empty())
    std::fprintf(stderr,
                 "meshtalk watch: %s carries no weights (an ABI 1 writer, or a daemon "
                 "without expression shapes)\n",
                 name.c_str());
  while (frames_wanted == 0 || frames < frames_wanted) {
    Status st = s.next(timeout_ms);
    if (!st.ok()) {
      if (st.code() != Errc::kEndOfStream) failure = st.error().message();
      break;
    }
    const int64_t now = monotonic_now_ns();
    const mt_frame_info& info = s.info();
    if (frames > 0 && !s.new_writer() && info.frame_number > last_frame + 1)
      missed += info.frame_number - last_frame - 1;
    last_frame = info.frame_number;
    if (frames == 0) first_ns = now;
    last_ns = now;
    ++frames;
    ages_ms.push_back(static_cast<double>(now - info.capture_ns) / static_cast<double>(kNsPerMs));
    speech += (info.flags & MT_SHM_FLAG_SPEECH) != 0;
    silence += (info.flags & MT_SHM_FLAG_SILENCE) != 0;
    muted += (info.flags & MT_SHM_FLAG_MUTED) != 0;
    degraded += (info.flags & MT_SHM_FLAG_DEGRADED) != 0;
    if (s.new_writer()) {  // another writer may carry other weights
      names = s.weight_names();
      weight_sum.assign(names.size(), 0.0);
      weight_max.assign(names.size(), 0.0);
      weighted_frames = 0;
    }
    const auto w = s.weights();
    if (w.size() == names.size() && !w.empty()) {
      ++weighted_frames;
      for (std::size_t j = 0; j < w.size(); ++j) {
        weight_sum[j] += w[j];
        weight_max[j] = std::max<double>(weight_max[j], w[j]);
      }
    }
    if (progress && now >= next_report_ns) {
      next_report_ns = now + kNsPerSec;
      std::string top;
      if (show_weights && !w.empty()) {  // this frame's five largest
        std::vector<std::size_t> order(w.size());
        for (std::size_t j = 0; j < order.size(); ++j) order[j] = j;
        const std::size_t n = std::min<std::size_t>(5, order.size());
        std::partial_sort(order.begin(), order.begin() + static_cast<std::ptrdiff_t>(n),
                          order.end(), [&](std::size_t a, std::size_t b) { return w[a] > w[b]; });
        for (std::size_t t = 0; t < n; ++t) {
          char item[96];
          std::snprintf(item, sizeof item, "  %s %.2f", names[order[t]].c_str(),
                        static_cast<double>(w[order[t]]));
          top += item;
        }
      }
      std::fprintf(stderr,
                   "%s%s frame %" PRIu64 "  age %.1f ms  missed %" PRIu64 "  torn %" PRIu64
                   "  restarts %u%s%s",
                   tty ? "\r" : "", name.c_str(), info.frame_number, ages_ms.back(), missed,
                   mt_client_torn_retries(s.client()), s.restarts(), top.c_str(),
                   tty ? "\033[K" : "\n");
    }
  }
  if (tty && progress) std::fprintf(stderr, "\n");

  // The writer's own statistics from the segment header (meshtalkd fills them in).
  mt_client_stats header{};
  const bool have_header = mt_client_stats_read(s.client(), &header) == MT_CLIENT_OK;
  const double header_p50_ms = static_cast<double>(header.latency_p50_us) / 1000.0;
  const double header_p99_ms = static_cast<double>(header.latency_p99_us) / 1000.0;
  const double seconds = static_cast<double>(last_ns - first_ns) / static_cast<double>(kNsPerSec);
  const double fps = frames > 1 && seconds > 0 ? static_cast<double>(frames - 1) / seconds : 0.0;
  uint32_t fps_num = 0, fps_den = 1;
  mt_client_fps(s.client(), &fps_num, &fps_den);
  if (!failure.empty()) std::cerr << "meshtalk watch: " << failure << "\n";
  if (json) {
    JsonObject out;
    out.add("shm", name)
        .add("frames", frames)
        .add("fps", fps)
        .add("missed", missed)
        .add("torn_retries", mt_client_torn_retries(s.client()))
        .add("restarts", s.restarts())
        .add("age_ms_p50", quantile(ages_ms, 0.5))
        .add("age_ms_p99", quantile(ages_ms, 0.99))
        .add("flags_speech", speech)
        .add("flags_silence", silence)
        .add("flags_muted", muted)
        .add("flags_degraded", degraded)
        .add("vertex_count", mt_client_vertex_count(s.client()))
        .add("triangle_count", mt_client_triangle_count(s.client()))
        .add("writer_fps", static_cast<double>(fps_num) / static_cast<double>(fps_den))
        .add("generation", mt_client_generation(s.client()));
    out.add("weight_count", static_cast<uint64_t>(names.size()));
    if (show_weights && weighted_frames > 0) {
      JsonObject mean, largest;
      for (std::size_t j = 0; j < names.size(); ++j) {
        mean.add(names[j], weight_sum[j] / static_cast<double>(weighted_frames));
        largest.add(names[j], weight_max[j]);
      }
      out.add_raw("weights_mean", mean.str()).add_raw("weights_max", largest.str());
    }
    if (have_header) {
      out.add("frames_published", header.frames_published)
          .add("frames_dropped", header.frames_dropped)
          .add("audio_overruns", header.audio_overruns)
          .add("latency_ms_p50", header_p50_ms)
          .add("latency_ms_p99", header_p99_ms);
    }
    out.add("ok", failure.empty());
    std::cout << out.str() << std::endl;
  } else {
    std::printf("%" PRIu64 " frames, %.2f fps, missed %" PRIu64 ", torn retries %" PRIu64
                ", restarts %u, age p50 %.2f ms p99 %.2f ms\n",
                frames, fps, missed, mt_client_torn_retries(s.client()), s.restarts(),
                quantile(ages_ms, 0.5), quantile(ages_ms, 0.99));
    if (have_header)
      std::printf("writer: %" PRIu64 " frames published, %" PRIu64 " dropped, %" PRIu64
                  " audio overruns, latency p50 %.1f ms p99 %.1f ms\n",
                  header.frames_published, header.frames_dropped, header.audio_overruns,
                  header_p50_ms, header_p99_ms);
    if (show_weights && weighted_frames > 0) {
      std::printf("weights over %" PRIu64 " frames (mean / largest):\n", weighted_frames);
      for (std::size_t j = 0; j < names.size(); ++j)
        std::printf("  %-22s %.3f / %.3f\n", names[j].c_str(),
                    weight_sum[j] / static_cast<double>(weighted_frames), weight_max[j]);
    }
  }
  return failure.empty() ? 0 : 1;
}

}  // namespace mt::cli
