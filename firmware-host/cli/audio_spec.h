// Turns an audio source description from the command line into an AudioSource:
//   alsa:PCM_NAME          ALSA capture (hal_alsa), e.g. alsa:default, alsa:hw:1,0
//   sim:FILE.wav           the simulated microphone replaying a file at real-time pace
//   sim:tone:440 | sim:babble:SEED | sim:noise:SEED | sim:silence   synthetic signals
// with an optional fault script wrapped around it (sim/fault_injecting_source.h).
// Shared by the commands that capture (feed now, the daemon later).
#pragma once

#include <memory>
#include <string>

#include "mt/core/clock.h"
#include "mt/core/error.h"
#include "mt/hal/audio_source.h"

namespace mt::cli {

struct AudioSpecOptions {
  bool loop = false;          // sim files: replay from the start when they end
  std::string faults;         // fault script ("overrun@2+0.1; loss@5+1"), empty for none
  std::string alsa_config;    // ALSA configuration file to resolve the PCM name in
  Clock* clock = nullptr;     // sim: the clock that paces it (nullptr: real time)
};

// kInvalidArgument naming the spec when it has no known prefix or a bad fault script;
// the sim file's own errors (kNotFound, kBadFormat) name the file.
Expected<std::unique_ptr<hal::AudioSource>> make_audio_source(const std::string& spec,
                                                              const AudioSpecOptions& options);

}  // namespace mt::cli
