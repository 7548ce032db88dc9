// Test controls of the festival engine (festival_engine.h), apart from its interface
// (STYLE.md §4): which processes serve a speaker, so that a test can kill one.
#pragma once

#include <string>
#include <vector>

namespace mt::talker {

// The process ids of the festival workers started for `speaker` that are alive or idle in
// its pool now (busy ones included); empty when none was started. Thread-safe.
std::vector<int> festival_worker_pids(const std::string& speaker);

}  // namespace mt::talker
