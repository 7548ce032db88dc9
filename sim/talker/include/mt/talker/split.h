// Dataset splits of the synthetic talker (DESIGN.md, "Dataset on disk": a folder per split).
#pragma once

#include <string>

#include "mt/core/error.h"

namespace mt::talker {

enum class Split { kTrain, kVal, kTest };

// "train" | "val" | "test": the dataset folder names.
const char* split_name(Split split);
Expected<Split> parse_split(const std::string& text);

}  // namespace mt::talker
