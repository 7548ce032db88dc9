#include "mt/talker/split.h"

namespace mt::talker {

const char* split_name(Split split) {
  switch (split) {
    case Split::kTrain:
      return "train";
    case Split::kVal:
      return "val";
    case Split::kTest:
      return "test";
  }
  return "?";
}

Expected<Split> parse_split(const std::string& text) {
  if (text == "train") return Split::kTrain;
  if (text == "val") return Split::kVal;
  if (text == "test") return Split::kTest;
  return Error(Errc::kInvalidArgument, "unknown split \"" + text + "\" (train, val or test)");
}

}  // namespace mt::talker
