#include "lab_commands.h"

#include <iostream>

#include "mt/core/json.h"

namespace mt::cli {

int fail_command(std::string_view command, const Error& error, bool json) {
  std::cerr << "meshtalk-lab " << command << ": " << error.message() << "\n";
  if (json) {
    JsonObject out;
    out.add("ok", false).add("error", error.message()).add("code", errc_name(error.code()));
    std::cout << out.str() << std::endl;
  }
  return 1;
}

}  // namespace mt::cli
