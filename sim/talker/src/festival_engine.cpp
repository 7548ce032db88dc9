#include "mt/talker/festival_engine.h"

namespace mt::talker {

// PLACEHOLDER until the engine lands.
Expected<const SpeechEngine*> festival_engine() {
  return Error(Errc::kNotSupported, "the festival engine is not built yet");
}

}  // namespace mt::talker
