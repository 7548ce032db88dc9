// meshtalkd's configuration (firmware-host/daemon/src/config.cpp, toml++): any file either
// loads or is refused with a Status; what loads and validates writes back (to_toml) to a file
// that loads again to the same keys. The first byte also picks a key whose command-line form
// (set_from_text) gets the rest of the input.
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "fuzz_util.h"
#include "mt/daemon/config.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, std::size_t size) {
  using namespace mt::daemon;
  if (size > 0) {
    const auto& keys = config_keys();
    Config c;
    (void)set_from_text(keys[data[0] % keys.size()],
                        std::string(reinterpret_cast<const char*>(data) + 1, size - 1), &c);
  }
  Config config;
  {
    const mt::fuzz::InputFile file(data, size, ".toml");
    if (!load_config_file(file.path(), &config).ok()) return 0;
  }
  if (!validate(config).ok()) return 0;
  const std::string again = to_toml(config);
  const mt::fuzz::InputFile file(reinterpret_cast<const uint8_t*>(again.data()), again.size(),
                                 ".toml");
  Config reread;
  const mt::Status st = load_config_file(file.path(), &reread);
  if (!st.ok() || !changed_keys(config, reread).empty()) {
    std::fprintf(stderr, "to_toml() gave a file that does not load back: %s\n%s\n",
                 st.ok() ? "keys differ" : st.error().message().c_str(), again.c_str());
    std::abort();
  }
  return 0;
}
