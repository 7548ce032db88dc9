// The synthetic talker as an audio source spec, sim:talker:SEED[:SENTENCES] (talker_audio.h:
// a held-out voice saying SENTENCES, default 4, 1..100, held-out sentences), for the lab's
// programs: the lab tool `meshtalk-lab` and the tests call register_talker_source() once at
// start; meshtalkd and the device tool do not link it (the device carries no speech synthesis).
#pragma once

#include <memory>
#include <string>

#include "mt/core/error.h"
#include "mt/hal/audio_source.h"
#include "mt/hostcommon/audio_spec.h"

namespace mt::hostcommon {

// Adds "sim:talker:" to make_audio_source() (register_audio_source, same thread rules).
void register_talker_source();

// The source of a "sim:talker:..." spec: kInvalidArgument naming the spec for a bad seed or
// sentence count; the talker's errors (kNotFound: no espeak-ng data or word list) otherwise.
Expected<std::unique_ptr<hal::AudioSource>> make_talker_source(const std::string& spec,
                                                               const AudioSpecOptions& options);

}  // namespace mt::hostcommon
