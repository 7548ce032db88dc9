// The --audio spec (firmware-host/common/src/audio_spec.cpp, with the talker's spec of
// talker_source.cpp registered as the tool does): input is "SPEC\nFAULTS" (the
// source description and the fault script of AudioSpecOptions). make_audio_source() builds
// the source or refuses with a message; nothing is opened (alsa:NAME is only constructed).
// Specs that name a file (sim:PATH) are left out: the fuzzer would read whatever files its
// names hit; the file path has its own target (fuzz_wav).
#include <cstdint>
#include <cstdlib>
#include <string>

#include "mt/hostcommon/audio_spec.h"
#include "mt/hostcommon/talker_source.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, std::size_t size) {
  static const bool registered = (mt::hostcommon::register_talker_source(), true);
  (void)registered;
  const std::string input(reinterpret_cast<const char*>(data), size);
  const auto nl = input.find('\n');
  const std::string spec = input.substr(0, nl);
  mt::hostcommon::AudioSpecOptions options;
  if (nl != std::string::npos) options.faults = input.substr(nl + 1);
  if (spec.rfind("sim:", 0) == 0) {
    bool parsed = false;
    for (const char* kind : {"tone:", "sine:", "noise", "babble", "silence", "talker:"})
      parsed = parsed || spec.compare(4, std::string::traits_type::length(kind), kind) == 0;
    if (!parsed) return 0;
  }
  auto source = mt::hostcommon::make_audio_source(spec, options);
  if (!source.ok()) {
    if (source.error().message().empty()) std::abort();
    return 0;
  }
  (void)(*source)->description();
  return 0;
}
