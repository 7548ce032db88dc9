#include "native_file.h"

#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>

#include <bit>
#include <cstring>

#include "mt/core/posix.h"
#include "mt/core/sha256.h"

namespace mt::inference {
namespace {

static_assert(std::endian::native == std::endian::little, "the file is little-endian");

constexpr char kMagic[8] = {'M', 'T', 'D', 'E', 'V', 'I', 'C', 'E'};
constexpr size_t kAlign = 64;
constexpr size_t kDigest = 32;

size_t elem_size(ArrayType t) { return t == ArrayType::kF32 || t == ArrayType::kI32 ? 4 : 1; }

const char* type_name(ArrayType t) {
  switch (t) {
    case ArrayType::kF32:
      return "f32";
    case ArrayType::kI8:
      return "i8";
    case ArrayType::kI32:
      return "i32";
  }
  return "?";
}

std::string dims_text(const std::vector<uint32_t>& dims) {
  std::string s = "[";
  for (size_t i = 0; i < dims.size(); ++i) s += (i ? ", " : "") + std::to_string(dims[i]);
  return s + "]";
}

std::array<uint8_t, 32> digest_of(std::span<const uint8_t> bytes) {
  Sha256 h;
  h.update(bytes);
  return h.finish();
}

template <typename T>
void put(std::string& out, T v) {
  out.append(reinterpret_cast<const char*>(&v), sizeof v);
}

// Reads little-endian values from [p, end); false once past the end.
struct Cursor {
  const uint8_t* p;
  const uint8_t* end;
  template <typename T>
  bool get(T* v) {
    if (static_cast<size_t>(end - p) < sizeof(T)) return false;
    std::memcpy(v, p, sizeof(T));
    p += sizeof(T);
    return true;
  }
  bool bytes(size_t n, std::string* s) {
    if (static_cast<size_t>(end - p) < n) return false;
    s->assign(reinterpret_cast<const char*>(p), n);
    p += n;
    return true;
  }
};

}  // namespace

bool is_native_file(const std::string& path) {
  UniqueFd fd(::open(path.c_str(), O_RDONLY | O_CLOEXEC));
  if (!fd.valid()) return false;
  char head[sizeof kMagic];
  return ::read(fd.get(), head, sizeof head) == static_cast<ssize_t>(sizeof head) &&
         std::memcmp(head, kMagic, sizeof kMagic) == 0;
}

void NativeFileWriter::add_bytes(std::string name, ArrayType type, std::vector<uint32_t> dims,
                                 const void* data, size_t count, size_t elem) {
  size_t n = 1;
  for (uint32_t d : dims) n *= d;
  if (n != count && error_.empty())
    error_ = "array " + name + ": shape " + dims_text(dims) + " does not hold the " +
             std::to_string(count) + " values given";
  Entry e{std::move(name), type, std::move(dims), {}};
  e.bytes.resize(count * elem);
  if (count > 0) std::memcpy(e.bytes.data(), data, count * elem);
  entries_.push_back(std::move(e));
}

void NativeFileWriter::add(std::string name, std::vector<uint32_t> dims, std::span<const float> v) {
  add_bytes(std::move(name), ArrayType::kF32, std::move(dims), v.data(), v.size(), 4);
}
void NativeFileWriter::add(std::string name, std::vector<uint32_t> dims,
                           std::span<const int8_t> v) {
  add_bytes(std::move(name), ArrayType::kI8, std::move(dims), v.data(), v.size(), 1);
}
void NativeFileWriter::add(std::string name, std::vector<uint32_t> dims,
                           std::span<const int32_t> v) {
  add_bytes(std::move(name), ArrayType::kI32, std::move(dims), v.data(), v.size(), 4);
}

Status NativeFileWriter::write(const std::string& path, std::string_view meta_json) const {
  if (!error_.empty()) return Error(Errc::kInternal, path + ": " + error_);
  std::string out(kMagic, sizeof kMagic);
  put<uint32_t>(out, kNativeFileVersion);
  put<uint32_t>(out, static_cast<uint32_t>(entries_.size()));
  put<uint64_t>(out, meta_json.size());
  out += meta_json;
  // The entries' size first, so that the offsets can be written with them.
  size_t header = out.size();
  for (const Entry& e : entries_) header += 2 + e.name.size() + 2 + 4 * e.dims.size() + 8;
  size_t offset = (header + kAlign - 1) / kAlign * kAlign;
  std::vector<size_t> offsets;
  for (const Entry& e : entries_) {
    offsets.push_back(offset);
    offset = (offset + e.bytes.size() + kAlign - 1) / kAlign * kAlign;
  }
  for (size_t i = 0; i < entries_.size(); ++i) {
    const Entry& e = entries_[i];
    put<uint16_t>(out, static_cast<uint16_t>(e.name.size()));
    out += e.name;
    put<uint8_t>(out, static_cast<uint8_t>(e.type));
    put<uint8_t>(out, static_cast<uint8_t>(e.dims.size()));
    for (uint32_t d : e.dims) put<uint32_t>(out, d);
    put<uint64_t>(out, offsets[i]);
  }
  for (size_t i = 0; i < entries_.size(); ++i) {
    out.resize(offsets[i], '\0');
    out.append(reinterpret_cast<const char*>(entries_[i].bytes.data()), entries_[i].bytes.size());
  }
  out.resize(offset, '\0');
  const auto digest =
      digest_of(std::span(reinterpret_cast<const uint8_t*>(out.data()), out.size()));
  out.append(reinterpret_cast<const char*>(digest.data()), digest.size());
  return write_file_atomically(path, out);
}

NativeFile::~NativeFile() {
  if (map_ != nullptr) ::munmap(map_, capacity_);
}

Expected<std::shared_ptr<const NativeFile>> NativeFile::open(const std::string& path) {
  MT_RETURN_IF_ERROR(check_regular_file(path, "model file"));
  UniqueFd fd(::open(path.c_str(), O_RDONLY | O_CLOEXEC));
  if (!fd.valid()) return errno_error("open", path, errno);
  struct stat st {};
  if (::fstat(fd.get(), &st) != 0) return errno_error("fstat", path, errno);
  std::shared_ptr<NativeFile> f(new NativeFile());
  f->path_ = path;
  f->size_ = static_cast<size_t>(st.st_size);
  if (f->size_ < sizeof kMagic + 16 + kDigest)
    return Error(Errc::kBadFormat,
                 path + ": not a device model file (" + std::to_string(f->size_) + " bytes)");
  // Read into anonymous memory, not mapped: a mapped file that is replaced or truncated while
  // the daemon runs (a model update) would kill it with SIGBUS, and the inference thread,
  // which streams ~20 MB of these weights per frame, spent ~10 % more CPU on the mapping
  // (docs/runtime.md). 2 MB pages where the kernel gives them.
  constexpr size_t kHuge = size_t{2} << 20;
  f->capacity_ = (f->size_ + kHuge - 1) / kHuge * kHuge;
  void* map =
      ::mmap(nullptr, f->capacity_, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
  if (map == MAP_FAILED)
    return errno_error("mmap", path + " (" + std::to_string(f->capacity_) + " bytes)", errno);
  f->map_ = map;
  (void)::madvise(map, f->capacity_, MADV_HUGEPAGE);  // a hint: 4 KB pages work too
  for (size_t done = 0; done < f->size_;) {
    const ssize_t n = ::read(fd.get(), static_cast<char*>(map) + done, f->size_ - done);
    if (n < 0 && errno == EINTR) continue;
    if (n < 0) return errno_error("read", path, errno);
    if (n == 0)
      return Error(Errc::kCorrupt,
                   path + ": the file ended at byte " + std::to_string(done) + " while being read");
    done += static_cast<size_t>(n);
  }
  const auto* base = static_cast<const uint8_t*>(map);
  if (std::memcmp(base, kMagic, sizeof kMagic) != 0)
    return Error(Errc::kBadFormat, path + ": not a device model file (no MTDEVICE magic)");
  Cursor c{base + sizeof kMagic, base + f->size_ - kDigest};
  uint32_t version = 0, count = 0;
  uint64_t meta_size = 0;
  c.get(&version);
  if (version != kNativeFileVersion)
    return Error(Errc::kBadFormat, path + ": device model file version " + std::to_string(version) +
                                       ", this runtime reads " +
                                       std::to_string(kNativeFileVersion));
  const size_t body = f->size_ - kDigest;
  const auto digest = digest_of(std::span(base, body));
  if (std::memcmp(digest.data(), base + body, kDigest) != 0)
    return Error(Errc::kCorrupt, path +
                                     ": the file's checksum does not match its contents "
                                     "(truncated or altered)");
  const auto bad = [&](const std::string& what) {
    return Error(Errc::kCorrupt, path + ": " + what);
  };
  if (!c.get(&count) || !c.get(&meta_size) || !c.bytes(meta_size, &f->meta_))
    return bad("the header is cut short");
  for (uint32_t i = 0; i < count; ++i) {
    Entry e;
    uint16_t name_size = 0;
    uint8_t type = 0, rank = 0;
    if (!c.get(&name_size) || !c.bytes(name_size, &e.name) || !c.get(&type) || !c.get(&rank) ||
        type > 2 || rank > 4)
      return bad("array entry " + std::to_string(i) + " is malformed");
    e.type = static_cast<ArrayType>(type);
    e.count = 1;
    for (uint8_t r = 0; r < rank; ++r) {
      uint32_t d = 0;
      if (!c.get(&d)) return bad("array " + e.name + ": its shape is cut short");
      e.dims.push_back(d);
      e.count *= d;
    }
    uint64_t offset = 0;
    if (!c.get(&offset)) return bad("array " + e.name + ": no offset");
    const size_t bytes = e.count * elem_size(e.type);
    if (offset % kAlign != 0 || offset > body || bytes > body - offset)
      return bad("array " + e.name + " lies outside the file");
    e.data = base + offset;
    f->entries_.push_back(std::move(e));
  }
  return std::shared_ptr<const NativeFile>(std::move(f));
}

bool NativeFile::has(const std::string& name) const {
  for (const Entry& e : entries_)
    if (e.name == name) return true;
  return false;
}

Expected<const NativeFile::Entry*> NativeFile::find(const std::string& name, ArrayType type,
                                                    const std::vector<uint32_t>& dims) const {
  for (const Entry& e : entries_) {
    if (e.name != name) continue;
    if (e.type != type)
      return Error(Errc::kCorrupt, path_ + ": array " + name + " is " + type_name(e.type) +
                                       ", expected " + type_name(type));
    if (!dims.empty() && e.dims != dims)
      return Error(Errc::kCorrupt, path_ + ": array " + name + " is " + dims_text(e.dims) +
                                       ", expected " + dims_text(dims));
    return &e;
  }
  return Error(Errc::kCorrupt, path_ + ": no array " + name + " in the device model file");
}

Expected<std::span<const float>> NativeFile::f32(const std::string& name,
                                                 const std::vector<uint32_t>& dims) const {
  auto e = find(name, ArrayType::kF32, dims);
  if (!e) return e.error();
  return std::span(reinterpret_cast<const float*>((*e)->data), (*e)->count);
}

Expected<std::span<const int8_t>> NativeFile::i8(const std::string& name,
                                                 const std::vector<uint32_t>& dims) const {
  auto e = find(name, ArrayType::kI8, dims);
  if (!e) return e.error();
  return std::span(reinterpret_cast<const int8_t*>((*e)->data), (*e)->count);
}

Expected<std::span<const int32_t>> NativeFile::i32(const std::string& name,
                                                   const std::vector<uint32_t>& dims) const {
  auto e = find(name, ArrayType::kI32, dims);
  if (!e) return e.error();
  return std::span(reinterpret_cast<const int32_t*>((*e)->data), (*e)->count);
}

Expected<std::vector<uint32_t>> NativeFile::dims_of(const std::string& name) const {
  for (const Entry& e : entries_)
    if (e.name == name) return e.dims;
  return Error(Errc::kCorrupt, path_ + ": no array " + name + " in the device model file");
}

}  // namespace mt::inference
