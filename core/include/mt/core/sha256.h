// SHA-256 (FIPS 180-4), for fingerprints (a model's topology, dataset files). Not for
// secrets: no constant-time guarantees.
#pragma once

#include <array>
#include <cstdint>
#include <span>
#include <string>

namespace mt {

class Sha256 {
 public:
  Sha256();
  void update(std::span<const uint8_t> bytes);
  // The digest; the object must not be updated afterwards.
  std::array<uint8_t, 32> finish();
  // Lower-case hex of finish().
  std::string finish_hex();

 private:
  void block(const uint8_t* p);
  std::array<uint32_t, 8> h_;
  std::array<uint8_t, 64> buf_{};
  size_t used_ = 0;
  uint64_t bits_ = 0;
};

std::string sha256_hex(std::span<const uint8_t> bytes);

}  // namespace mt
