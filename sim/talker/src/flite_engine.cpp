#include "mt/talker/flite_engine.h"

namespace mt::talker {

// PLACEHOLDER until the engine lands.
Expected<const SpeechEngine*> flite_engine() {
  return Error(Errc::kNotSupported, "the flite engine is not built yet");
}

}  // namespace mt::talker
