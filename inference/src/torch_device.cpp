// write_device_model (mt/inference/torchscript.h): an int8 TorchScript file's native weights,
// as its own load takes them (torch_weights.cpp), written to a device model file
// (native_weights.h). See torch_module.h.
#include <fcntl.h>

#include "mt/core/posix.h"
#include "mt/core/sha256.h"
#include "mt/inference/torchscript.h"
#include "native_weights.h"
#include "torch_module.h"

namespace mt::inference {
namespace {

Expected<std::string> file_sha256(const std::string& path) {
  UniqueFd fd(::open(path.c_str(), O_RDONLY | O_CLOEXEC));
  if (!fd.valid()) return errno_error("open", path, errno);
  Sha256 h;
  std::vector<uint8_t> buf(1 << 20);
  for (;;) {
    const ssize_t n = ::read(fd.get(), buf.data(), buf.size());
    if (n < 0) return errno_error("read", path, errno);
    if (n == 0) break;
    h.update(std::span<const uint8_t>(buf.data(), static_cast<size_t>(n)));
  }
  return h.finish_hex();
}

}  // namespace

Status write_device_model(const std::string& torchscript_path, const std::string& out) {
  MT_RETURN_IF_ERROR(check_regular_file(torchscript_path, "model file"));
  LoadOptions options;
  options.threads = 0;
  auto loaded = load_torchscript(torchscript_path, options);
  if (!loaded) return loaded.error();
  const auto& t = static_cast<const TorchModule&>(*loaded->backend);
  if (loaded->meta.kind != ModelKind::kMeshTalk || !loaded->meta.quantized)
    return Error(Errc::kNotSupported, torchscript_path +
                                          ": not an int8 MeshTalk model (device model files "
                                          "hold int8 MeshTalk models: export with --int8)");
  if (!t.audio_weights || !t.context_weights || !t.context_weights->native_bases() ||
      !t.decoder_weights)
    return Error(Errc::kNotSupported, torchscript_path +
                                          ": parts of the model are float (exported with "
                                          "--float-parts?); a device model file is all int8");
  auto sha = file_sha256(torchscript_path);
  if (!sha) return sha.error();
  return write_native_model(out, loaded->meta.json,
                            {t.audio_weights, t.context_weights, t.decoder_weights}, *sha);
}

}  // namespace mt::inference
