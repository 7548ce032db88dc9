// meta.json validation (inference/src/meta.cpp): any text either parses into a ModelMeta whose
// counts are within the documented bounds, or is refused with kBadFormat; never a crash.
#include <cstdint>
#include <cstdlib>
#include <string>

#include "mt/inference/model.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  auto meta = mt::inference::parse_model_meta(text, "fuzz.pt");
  if (!meta.ok()) {
    if (meta.error().code() != mt::Errc::kBadFormat) std::abort();
    return 0;
  }
  // What callers do next with an accepted meta, on an hour of audio: the frame arithmetic
  // must not overflow (UBSan would stop here).
  (void)meta->frames_for_mel(0);
  (void)meta->frames_for_mel(360'000);
  (void)meta->frames_for_samples(int64_t{meta->sample_rate} * 3600);
  return 0;
}
