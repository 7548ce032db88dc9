// meshtalk bench shm: time Writer::publish() and mt_client_read_latest() for one frame.
// meshtalk-lab bench --model M: the runtime, see sim/lab/cmd_bench_model.cpp.
#include <sys/mman.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <iostream>

#include "args.h"
#include "commands.h"
#include "frame_stream.h"
#include "meshtalk/shm_layout.h"
#include "mt/core/clock.h"
#include "mt/core/json.h"
#include "mt/core/stats.h"
#include "mt/shm/writer.h"

namespace mt::cli {

int cmd_bench(std::span<const std::string> argv, const CommandFn& model_bench) {
  // `bench --model M ...` and `bench model --model M ...`: the runtime, the lab's.
  bool model = !argv.empty() && argv[0] == "model";
  for (const std::string& a : argv) model = model || a == "--model" || a.rfind("--model=", 0) == 0;
  if (model && !model_bench) {
    std::cerr << "meshtalk bench: a model is benchmarked by the lab's tool: meshtalk-lab bench "
                 "--model M (see meshtalk-lab bench model --help)\n";
    return kExitUsage;
  }
  if (model) return model_bench(argv[0] == "model" ? argv.subspan(1) : argv);
  std::string what;
  uint32_t vertices = 6706;
  uint64_t iterations = 5000;
  uint32_t slots = MT_SHM_DEFAULT_SLOTS;
  bool json = false;
  Args args(
      "meshtalk bench shm [--vertices V] [--iterations N] [--json]\n"
      "       meshtalk-lab bench --model M [--float F] [--heads H] [--json]  (the lab's)",
      "Publish N frames of V vertices into a private segment and copy each out again\n"
      "with libmeshtalk-client in this process; report median and p99 times.");
  args.positional("WHAT", &what, "what to measure: shm")
      .option("--vertices", &vertices, "V", "vertices per frame (default 6706, the narrow face)")
      .option("--iterations", &iterations, "N", "frames to time (default 5000)")
      .option("--slots", &slots, "K", "ring slots (default 4)")
      .flag("--json", &json, "print one JSON line on stdout");
  if (auto code = args.parse(argv)) return *code;
  if (what != "shm") {
    std::cerr << "error: unknown benchmark '" << what << "' (known: shm)\n";
    return kExitUsage;
  }
  if (iterations == 0 || vertices < 3) {
    std::cerr << "error: need --iterations >= 1 and --vertices >= 3\n";
    return kExitUsage;
  }
  // Before building the triangle list: 99999999 vertices took 12 s and gigabytes to reach
  // the writer's refusal.
  if (vertices > MT_SHM_MAX_VERTICES) {
    std::cerr << "error: --vertices " << vertices << " is out of range (3.." << MT_SHM_MAX_VERTICES
              << ", what a segment holds)\n";
    return kExitUsage;
  }
  if (slots < MT_SHM_MIN_SLOTS || slots > MT_SHM_MAX_SLOTS) {
    std::cerr << "error: --slots " << slots << " is out of range (" << MT_SHM_MIN_SLOTS << ".."
              << MT_SHM_MAX_SLOTS << ")\n";
    return kExitUsage;
  }

  shm::WriterOptions opt;
  opt.name = "/meshtalk-bench-" + std::to_string(::getpid());
  opt.vertex_count = vertices;
  opt.slot_count = slots;
  for (uint32_t i = 0; i + 2 < vertices; ++i)
    opt.triangles.insert(opt.triangles.end(), {i, i + 1, i + 2});
  auto writer = shm::Writer::create(opt);
  if (!writer) {
    std::cerr << "meshtalk bench: " << writer.error().to_string() << "\n";
    return 1;
  }
  char err[512];
  mt_client* raw = nullptr;
  if (mt_client_open(opt.name.c_str(), &raw, err, sizeof err) != MT_CLIENT_OK) {
    std::cerr << "meshtalk bench: " << err << "\n";
    return 1;
  }
  ClientPtr client(raw);

  const std::size_t n = std::size_t{vertices} * 3;
  std::vector<float> frame(n), copy(n);
  for (std::size_t i = 0; i < n; ++i) frame[i] = static_cast<float>(std::sin(0.001 * double(i)));
  std::vector<double> publish_us, read_us;
  const uint64_t warmup = std::min<uint64_t>(100, iterations);
  uint64_t bad = 0;
  for (uint64_t i = 0; i < warmup + iterations; ++i) {
    frame[0] = static_cast<float>(i);
    const shm::FrameMeta meta{i, monotonic_now_ns(), MT_SHM_FLAG_SPEECH};
    const auto t0 = std::chrono::steady_clock::now();
    Status st = (*writer)->publish(meta, frame);
    const auto t1 = std::chrono::steady_clock::now();
    mt_frame_info info{};
    const int rc = mt_client_read_latest(client.get(), copy.data(), copy.size(), &info);
    const auto t2 = std::chrono::steady_clock::now();
    if (!st.ok() || rc != MT_CLIENT_OK || info.frame_number != i || copy[0] != frame[0]) ++bad;
    if (i < warmup) continue;
    publish_us.push_back(std::chrono::duration<double, std::micro>(t1 - t0).count());
    read_us.push_back(std::chrono::duration<double, std::micro>(t2 - t1).count());
  }
  const uint64_t torn = mt_client_torn_retries(client.get());
  client.reset();
  writer->reset();  // removes the segment and its lock file
  if (bad > 0) {
    std::cerr << "meshtalk bench: " << bad << " frames did not round-trip\n";
    return 1;
  }
  const double bytes = static_cast<double>(n * sizeof(float));
  if (json) {
    JsonObject out;
    out.add("bench", "shm")
        .add("vertices", vertices)
        .add("iterations", iterations)
        .add("frame_bytes", bytes)
        .add("publish_us", quantile(publish_us, 0.5))
        .add("publish_us_p99", quantile(publish_us, 0.99))
        .add("read_us", quantile(read_us, 0.5))
        .add("read_us_p99", quantile(read_us, 0.99))
        .add("torn_retries", torn);
    std::cout << out.str() << std::endl;
  } else {
    std::printf(
        "shm, %u vertices (%.0f bytes per frame), %llu iterations\n"
        "  publish: median %.2f us, p99 %.2f us\n"
        "  read:    median %.2f us, p99 %.2f us\n",
        vertices, bytes, static_cast<unsigned long long>(iterations), quantile(publish_us, 0.5),
        quantile(publish_us, 0.99), quantile(read_us, 0.5), quantile(read_us, 0.99));
  }
  return 0;
}

}  // namespace mt::cli
