// Turns an audio source description from the command line or a configuration file into an
// AudioSource. Shared by every program that captures: `meshtalk feed` and `meshtalkd`.
//   alsa:PCM_NAME          ALSA capture (hal_alsa), e.g. alsa:default, alsa:hw:1,0; opened with
//                          wait_for_device (a headset's microphone may come and go)
//   sim:FILE.wav           the simulated microphone replaying a file at real-time pace
//   sim:tone:440 | sim:babble:SEED | sim:noise:SEED | sim:silence   synthetic signals
// with an optional fault script wrapped around it (sim/fault_injecting_source.h), and the
// sources a program registers besides (register_audio_source): the lab's programs add the
// synthetic talker, sim:talker:SEED[:N] (talker_source.h); meshtalkd does not link it.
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

// kInvalidArgument naming the spec when it has no known prefix or a bad fault script (a
// sim:talker: spec in a program without the talker says so); the sim file's own errors
// (kNotFound, kBadFormat) name the file; a registered source's errors are its own.
Expected<std::unique_ptr<hal::AudioSource>> make_audio_source(const std::string& spec,
                                                              const AudioSpecOptions& options);

// Makes the source of a spec that begins with a registered prefix (the whole spec is passed).
using AudioSourceMaker = Expected<std::unique_ptr<hal::AudioSource>> (*)(
    const std::string& spec, const AudioSpecOptions& options);

// Adds a source for the specs that begin with `prefix` ("sim:talker:"), tried before the
// built-in ones; `usage` ("sim:talker:SEED[:SENTENCES]") joins the list an unknown spec's error
// gives. Registering a prefix again replaces it. Call from main() or a test's set-up, before
// any thread calls make_audio_source().
void register_audio_source(const std::string& prefix, const std::string& usage,
                           AudioSourceMaker make);

}  // namespace mt::hostcommon
