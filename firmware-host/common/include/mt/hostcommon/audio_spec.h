// Turns an audio source description from the command line or a configuration file into an
// AudioSource. Shared by every program that captures: `meshtalk feed` and `meshtalkd`.
//   alsa:PCM_NAME          ALSA capture (hal_alsa), e.g. alsa:default, alsa:hw:1,0; opened with
//                          wait_for_device (a headset's microphone may come and go)
//   sim:FILE.wav           the simulated microphone replaying a file at real-time pace
//   sim:tone:440 | sim:babble:SEED | sim:noise:SEED | sim:silence   synthetic signals
//   sim:talker:SEED[:N]    the synthetic talker saying N (default 4) held-out sentences with a
//                          held-out voice (talker_audio.h), replayed like a file
// with an optional fault script wrapped around it (sim/fault_injecting_source.h).
//
// Threads: any thread; the source returned is closed and belongs to the caller.
#pragma once

#include <memory>
#include <string>

#include "mt/core/clock.h"
#include "mt/core/error.h"
#include "mt/hal/audio_source.h"

namespace mt::hostcommon {

struct AudioSpecOptions {
  bool loop = false;        // sim files and the talker: replay from the start when they end
  std::string faults;       // fault script ("overrun@2+0.1; loss@5+1"), empty for none
  std::string alsa_config;  // ALSA configuration file to resolve the PCM name in
  Clock* clock = nullptr;   // sim: the clock that paces it (nullptr: real time)
};

// kInvalidArgument naming the spec when it has no known prefix, a bad talker seed or a bad
// fault script; the sim file's own errors (kNotFound, kBadFormat) name the file; the talker's
// (kNotFound: no espeak-ng data or word list) name what is missing.
Expected<std::unique_ptr<hal::AudioSource>> make_audio_source(const std::string& spec,
                                                              const AudioSpecOptions& options);

}  // namespace mt::hostcommon
