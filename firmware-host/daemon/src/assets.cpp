#include "mt/daemon/assets.h"

#include <sys/stat.h>

#include "mt/core/clock.h"
#include "mt/core/log.h"
#include "mt/core/posix.h"
#include "mt/inference/int8_kernel.h"
#include "mt/mesh/mesh_io.h"

namespace mt::daemon {
namespace {

struct Template {
  std::vector<float> positions;
  std::vector<uint32_t> triangles;
  std::string origin;
};

// model_path: the model file that was loaded (the fallback when it stood in).
Expected<Template> load_template(const Config& c, const std::string& model_path) {
  const bool configured = !c.template_path.empty();
  const std::string path = configured ? c.template_path : default_template_path(model_path);
  auto mesh = mesh::read_mesh(path);
  if (!mesh.ok()) {
    if (!configured && mesh.error().code() == Errc::kNotFound)
      return Error(Errc::kNotFound,
                   "default template: " + mesh.error().message() +
                       " (the model's folder ships none: write it from the face model with "
                       "`meshtalk-lab facekit template --out " +
                       path + "`, or give one with model.template / --template)");
    return mesh.error().context(configured ? "template (model.template)"
                                           : "default template (beside the model)");
  }
  Template t;
  t.positions = std::move(mesh->positions);
  t.triangles = std::move(mesh->triangles);
  t.origin = path;
  return t;
}

}  // namespace

namespace {
std::string beside(const std::string& model_path, const char* file) {
  const std::size_t slash = model_path.rfind('/');
  return (slash == std::string::npos ? std::string() : model_path.substr(0, slash + 1)) + file;
}
}  // namespace

std::string default_template_path(const std::string& model_path) {
  return beside(model_path, "template.ply");
}

std::string default_expressions_path(const std::string& model_path) {
  return beside(model_path, "expressions.bin");
}

Expected<FileStamp> stamp_file(const std::string& path) {
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0) return errno_error("stat", path, errno);
  FileStamp s;
  s.path = path;
  s.size = static_cast<uint64_t>(st.st_size);
  s.mtime_ns = static_cast<int64_t>(st.st_mtim.tv_sec) * kNsPerSec + st.st_mtim.tv_nsec;
  s.inode = static_cast<uint64_t>(st.st_ino);
  return s;
}

std::string Assets::describe() const {
  std::string d = model_stamp.path;
  if (model) {
    std::string engine = model->engine();
    if (engine == "native")  // which of its integer kernels this CPU runs
      engine +=
          std::string(", ") + inference::int8_kernel_name(inference::int8_kernel()) + " kernel";
    d += model->meta().quantized ? " (int8, " + engine + ")" : " (float)";
    if (fell_back) d += " [fallback for " + configured_model + "]";
  }
  d += ", template " + template_origin;
  return expressions ? d + ", blendshapes " + expressions_origin : d;
}

Expected<Assets> load_assets(const Config& c, const Assets* previous) {
  Assets a;
  a.configured_model = c.model_path;

  // Reuse the previous model when the same file is configured, unchanged.
  auto stamp = stamp_file(c.model_path);
  if (previous != nullptr && previous->model && stamp.ok() && !previous->fell_back &&
      previous->configured_model == c.model_path && previous->model_stamp == *stamp) {
    a.model = previous->model;
    a.model_stamp = *stamp;
  } else {
    auto model = inference::Model::load(c.model_path);
    if (model.ok()) {
      a.model = *model;
      if (stamp.ok()) a.model_stamp = *stamp;
    } else if (!c.fallback.empty()) {
      const Error why = model.error();
      auto fallback = inference::Model::load(c.fallback);
      if (!fallback.ok())
        return fallback.error().context("model " + c.model_path + " failed (" + why.message() +
                                        ") and so did the fallback (model.fallback)");
      MT_LOG(kWarn) << "model " << c.model_path << " cannot be used (" << why.message()
                    << "); running the fallback " << c.fallback;
      a.model = *fallback;
      a.fell_back = true;
      a.fallback_reason = why.message();
      auto s = stamp_file(c.fallback);
      if (s.ok()) a.model_stamp = *s;
    } else {
      return model.error().context("model (model.path)");
    }
  }

  auto t = load_template(c, a.fell_back ? c.fallback : c.model_path);
  if (!t.ok()) return t.error();
  MT_RETURN_IF_ERROR(a.model->check_template(t->positions, t->triangles, t->origin));
  a.template_positions = std::move(t->positions);
  a.triangles = std::move(t->triangles);
  a.template_origin = std::move(t->origin);

  if (c.expressions != "none") {
    const bool configured = !c.expressions.empty();
    const std::string path =
        configured ? c.expressions
                   : default_expressions_path(a.fell_back ? c.fallback : c.model_path);
    auto shapes_stamp = stamp_file(path);
    if (previous != nullptr && previous->expressions && shapes_stamp.ok() &&
        previous->expressions_stamp == *shapes_stamp) {
      a.expressions = previous->expressions;  // the same file, unchanged: not read twice
      a.expressions_stamp = *shapes_stamp;
    } else if (configured || shapes_stamp.ok()) {
      auto basis = inference::read_expression_basis(path);
      if (!basis.ok())
        return basis.error().context(configured ? "expression shapes (model.expressions)"
                                                : "expression shapes (beside the model)");
      a.expressions = std::make_shared<const inference::ExpressionBasis>(std::move(*basis));
      if (shapes_stamp.ok()) a.expressions_stamp = *shapes_stamp;
    }
    if (a.expressions) {
      a.expressions_origin = path;
      if (a.expressions->vertex_count != a.vertex_count())
        return Error(Errc::kInvalidArgument, path + ": expression shapes of " +
                                                 std::to_string(a.expressions->vertex_count) +
                                                 " vertices, the template " + a.template_origin +
                                                 " has " + std::to_string(a.vertex_count()));
    }
  }
  return a;
}

}  // namespace mt::daemon
