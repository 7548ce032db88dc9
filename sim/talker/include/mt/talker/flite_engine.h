// The flite speech engine of the synthetic talker (speech_engine.h). PLACEHOLDER: being written.
#pragma once

#include "mt/core/error.h"
#include "mt/talker/speech_engine.h"

namespace mt::talker {

// The process-wide flite engine, made on first use (thread-safe).
Expected<const SpeechEngine*> flite_engine();

}  // namespace mt::talker
