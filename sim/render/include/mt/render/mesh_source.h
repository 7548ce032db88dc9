// Where the renderer's frames come from. A FrameSource is a finite, randomly accessible
// sequence of meshes; MeshDirectorySource reads a folder of mesh files. (A source that
// computes a dataset sequence's meshes from the face model belongs beside it later; it
// implements the same interface and can name its audio.)
#pragma once

#include <cstddef>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "mt/core/error.h"
#include "mt/render/renderer.h"

namespace mt::render {

// A mesh that owns its arrays.
struct MeshData {
  std::vector<float> positions;     // V×3
  std::vector<uint32_t> triangles;  // T×3
  MeshView view() const { return {positions, triangles}; }
  std::size_t vertex_count() const { return positions.size() / 3; }
};

// Reads a mesh file with mt::mesh::read_mesh (PLY or OBJ, by the file name's extension, read
// as untrusted input). The file's vertex order is kept; polygons are split into triangle fans.
// Errors name the file: read_mesh's (kNotFound, kNotSupported, kCorrupt), kBadFormat when it
// has no triangles.
Expected<MeshData> read_mesh_file(const std::string& path);

class FrameSource {
 public:
  virtual ~FrameSource() = default;
  virtual std::size_t frame_count() const = 0;
  // Fills *frame with frame `index` (< frame_count()). kInvalidArgument for an index out of
  // range; otherwise the reader's errors, naming the file or sequence.
  virtual Status read(std::size_t index, MeshData* frame) = 0;
  // Frame rate the source was made at; 0 when it does not know.
  virtual double frame_rate() const { return 0.0; }
  // Sound that belongs to the frames (a WAV path), empty when none.
  virtual std::string audio_path() const { return {}; }
  // For messages: "mesh folder DIR".
  virtual std::string describe() const = 0;
};

// Every *.ply and *.obj file directly in a folder (not its subfolders), in byte-wise sorted
// file-name order (frame_000000.ply, frame_000001.ply, ...).
class MeshDirectorySource final : public FrameSource {
 public:
  // Errors: kNotFound (no such folder, or no mesh file in it), kIo.
  static Expected<std::unique_ptr<MeshDirectorySource>> open(const std::string& dir);

  std::size_t frame_count() const override { return files_.size(); }
  Status read(std::size_t index, MeshData* frame) override;
  std::string describe() const override { return "mesh folder " + dir_; }
  const std::vector<std::string>& files() const { return files_; }

 private:
  MeshDirectorySource(std::string dir, std::vector<std::string> files)
      : dir_(std::move(dir)), files_(std::move(files)) {}
  std::string dir_;
  std::vector<std::string> files_;
};

}  // namespace mt::render
