// Linked into the test binaries whose LIBS hold mt::torchscript (tests/CMakeLists.txt): they
// load TorchScript files, which a binary enables in its main (mt/inference/torchscript.h); the
// tests' main is gtest's, so this does it before main.
#include "mt/inference/torchscript.h"

namespace {
const bool kEnabled = (mt::inference::enable_torchscript(), true);
}  // namespace
