// Stands in for mt::hostcommon::make_talker_audio() (talker_audio.cpp) in fuzz_audio_spec: the
// talker spec's parsing (talker_source.cpp) runs up to the synthesis, which refuses as a talker
// without voices would.
#include "mt/hostcommon/talker_audio.h"

namespace mt::hostcommon {

Expected<TalkerAudio> make_talker_audio(uint64_t, const TalkerAudioOptions&) {
  return Error(Errc::kNotFound, "no speech synthesis in the fuzz build");
}

}  // namespace mt::hostcommon
