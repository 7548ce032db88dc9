// The client's segment validation (firmware-host/src/client/client.c): a forged segment image
// in memory through mt_client_check_image(), which runs the same checks as mt_client_open()
// after mapping (header, sizes, offsets, topology). Every input is refused with a known code
// and a message, or accepted; the buffer is exactly the input's size, so ASan catches any read
// past the forged file's end.
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <vector>

#include "meshtalk/client.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, std::size_t size) {
  // 8-byte aligned, as a mapping is; exactly `size` bytes long (malloc(0) may return NULL).
  void* image = std::malloc(size > 0 ? size : 1);
  if (image == nullptr) return 0;
  if (size > 0) std::memcpy(image, data, size);
  char err[256];
  const int rc = mt_client_check_image(image, size, err, sizeof err);
  if (rc != MT_CLIENT_OK && (err[0] == '\0' || std::strlen(err) >= sizeof err)) std::abort();
  if (mt_client_strerror(rc) == nullptr) std::abort();
  std::free(image);
  return 0;
}
