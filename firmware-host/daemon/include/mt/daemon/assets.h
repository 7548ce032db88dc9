// What meshtalkd animates with: the model and the face template, loaded and checked together
// from a Config, at start-up, by --check-config and on every SIGHUP.
//
// Model. Config::model_path is loaded (meshtalkd reads device model files only, see
// inference/model.h). When it cannot be loaded (missing, corrupt, unsupported) and a
// Config::fallback is configured, the fallback is loaded instead and Assets::fell_back says so
// (the daemon then flags its frames DEGRADED). A model is never loaded twice: when `previous`
// holds the same file (same path, size, modification time and inode), its Model is shared.
//
// Template. Config::template_path (OBJ or PLY), else default_template_path() of the model file
// loaded (the fallback when it stood in): the file template.ply in the model's folder, which the
// lab writes from the face model
// (`meshtalk-lab facekit template`) and ships beside the model. Checked against the model's
// topology fingerprint with Model::check_template.
//
// Expression shapes (the blendshape weights of every frame, docs/avatars.md).
// Config::expressions, else default_expressions_path() of the model file loaded, when that file
// exists (a model folder without one gives frames without weights); "none": none. Their vertex
// count must be the template's. Read once, like the model, while the file is unchanged.
//
// Errors name the file and what is wrong; nothing throws. Threads: any thread.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "mt/core/error.h"
#include "mt/daemon/config.h"
#include "mt/inference/blendshapes.h"
#include "mt/inference/model.h"

namespace mt::daemon {

// Identifies one version of a file on disk.
struct FileStamp {
  std::string path;
  uint64_t size = 0;
  int64_t mtime_ns = 0;
  uint64_t inode = 0;
  bool operator==(const FileStamp&) const = default;
};
// kNotFound naming the path when it cannot be stat()ed.
Expected<FileStamp> stamp_file(const std::string& path);

struct Assets {
  std::shared_ptr<const inference::Model> model;
  FileStamp model_stamp;  // of the file actually loaded (the fallback, if it fell back)
  std::string configured_model;           // Config::model_path
  bool fell_back = false;                 // running Config::fallback instead of model_path
  std::string fallback_reason;            // why, when fell_back
  std::vector<float> template_positions;  // V×3 mm
  std::vector<uint32_t> triangles;        // T×3
  std::string template_origin;            // the file, or "neutral face of DIR"
  std::shared_ptr<const inference::ExpressionBasis> expressions;  // null: no weights
  std::string expressions_origin;                                 // its file
  FileStamp expressions_stamp;

  uint32_t vertex_count() const { return static_cast<uint32_t>(template_positions.size() / 3); }
  // "/usr/share/meshtalk/model_int8.mtd (int8, native), template /usr/share/meshtalk/template.ply"
  std::string describe() const;
};

// template.ply / expressions.bin in the folder of `model_path`.
std::string default_template_path(const std::string& model_path);
std::string default_expressions_path(const std::string& model_path);

Expected<Assets> load_assets(const Config& config, const Assets* previous = nullptr);

}  // namespace mt::daemon
