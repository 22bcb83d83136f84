// safetensors files (the format PyTorch users open with `safetensors.torch.load_file`):
//
//   u64 little-endian N | N bytes of JSON header, space-padded | raw little-endian buffer
//
// The header maps each tensor name to {dtype, shape, data_offsets: [begin, end)} within the
// buffer, plus an optional "__metadata__" object of strings. The writer pads the header so the
// buffer starts 8-byte aligned and replaces the target atomically (temporary file, fsync,
// rename, fsync of the directory), so a crash leaves the old file or the new one, never half.
//
// The reader trusts nothing: header length capped at 100,000,000 bytes and within the file,
// strict JSON, known dtypes, integer shapes and offsets with overflow checks, numel x dtype size
// equal to the byte range, ranges contiguous from 0 with no holes or overlaps, the last one ending
// at the end of the file, no duplicate names. It allocates the file's size plus an index of the
// header (a small multiple of the header, itself within the file), never what a length field
// claims. Every problem throws CheckpointError naming the file and what is wrong.
#pragma once

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <bit>
#include <cerrno>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <span>
#include <string>
#include <string_view>
#include <unordered_set>
#include <utility>
#include <vector>

#include "odm/io/safetensors_json.hpp"

namespace odm::io {

static_assert(std::endian::native == std::endian::little,
              "odm::io::safetensors: the format is little-endian; this host is not");

enum class Dtype { BOOL, U8, I8, I16, U16, F16, BF16, I32, U32, F32, F64, I64, U64 };

inline constexpr std::pair<Dtype, std::string_view> kDtypeNames[] = {
    {Dtype::BOOL, "BOOL"}, {Dtype::U8, "U8"},   {Dtype::I8, "I8"},     {Dtype::I16, "I16"},
    {Dtype::U16, "U16"},   {Dtype::F16, "F16"}, {Dtype::BF16, "BF16"}, {Dtype::I32, "I32"},
    {Dtype::U32, "U32"},   {Dtype::F32, "F32"}, {Dtype::F64, "F64"},   {Dtype::I64, "I64"},
    {Dtype::U64, "U64"}};

inline std::string_view dtype_name(Dtype d) {
  for (const auto& [dt, name] : kDtypeNames)
    if (dt == d) return name;
  return "?";
}
inline std::size_t dtype_size(Dtype d) {
  switch (d) {
    case Dtype::BOOL: case Dtype::U8: case Dtype::I8: return 1;
    case Dtype::I16: case Dtype::U16: case Dtype::F16: case Dtype::BF16: return 2;
    case Dtype::I32: case Dtype::U32: case Dtype::F32: return 4;
    case Dtype::F64: case Dtype::I64: case Dtype::U64: return 8;
  }
  return 0;
}

// The dtype that holds C++ type T.
template <class T>
constexpr Dtype dtype_of() {
  if constexpr (std::is_same_v<T, float>) return Dtype::F32;
  else if constexpr (std::is_same_v<T, double>) return Dtype::F64;
  else if constexpr (std::is_same_v<T, std::int64_t>) return Dtype::I64;
  else if constexpr (std::is_same_v<T, std::int32_t>) return Dtype::I32;
  else if constexpr (std::is_same_v<T, std::uint8_t>) return Dtype::U8;
  else if constexpr (std::is_same_v<T, bool>) return Dtype::BOOL;
  else static_assert(sizeof(T) == 0, "odm::io::dtype_of: no safetensors dtype for this type");
}

inline std::string shape_text(std::span<const std::uint64_t> shape) {
  std::string s = "[";
  for (std::size_t i = 0; i < shape.size(); ++i) s += (i ? ", " : "") + std::to_string(shape[i]);
  return s + "]";
}

using MetadataEntries = std::vector<std::pair<std::string, std::string>>;

// ---------------------------------------------------------------------------------------------
// Writing

// A tensor to write: `data` holds numel(shape) x dtype_size(dtype) bytes, row-major.
struct TensorView {
  std::string name;
  Dtype dtype;
  std::vector<std::uint64_t> shape;
  const void* data;
};

// The header JSON for these tensors (buffer in the given order), padded with spaces so that
// 8 + header size is a multiple of 8. Checks names, metadata and sizes (ValueError).
inline std::string safetensors_header(const std::vector<TensorView>& tensors,
                                      const MetadataEntries& metadata) {
  std::unordered_set<std::string_view> seen;
  std::string h = "{";
  if (!metadata.empty()) {
    std::unordered_set<std::string_view> keys;
    h += "\"__metadata__\":{";
    for (std::size_t i = 0; i < metadata.size(); ++i) {
      const auto& [k, v] = metadata[i];
      if (!keys.insert(k).second)
        throw ValueError("odm::io::safetensors: metadata key '" + k + "' given twice");
      h += (i ? "," : "") + json_quote(k, "odm::io::safetensors: metadata key '" + k + "'") + ":" +
           json_quote(v, "odm::io::safetensors: metadata value of '" + k + "'");
    }
    h += "}";
  }
  std::uint64_t offset = 0;
  for (const TensorView& t : tensors) {
    if (t.name == "__metadata__")
      throw ValueError("odm::io::safetensors: '__metadata__' is reserved, not a tensor name");
    if (!seen.insert(t.name).second)
      throw ValueError("odm::io::safetensors: tensor name '" + t.name + "' given twice");
    std::uint64_t bytes = dtype_size(t.dtype);
    for (std::uint64_t d : t.shape)
      if (__builtin_mul_overflow(bytes, d, &bytes))
        throw ValueError("odm::io::safetensors: tensor '" + t.name + "' is too large");
    if (bytes != 0 && t.data == nullptr)
      throw ValueError("odm::io::safetensors: tensor '" + t.name + "' has no data");
    std::string shape = "[";
    for (std::size_t i = 0; i < t.shape.size(); ++i)
      shape += (i ? "," : "") + std::to_string(t.shape[i]);
    shape += "]";
    h += std::string(h.size() > 1 ? "," : "") +
         json_quote(t.name, "odm::io::safetensors: tensor name '" + t.name + "'") +
         ":{\"dtype\":\"" + std::string(dtype_name(t.dtype)) + "\",\"shape\":" + shape +
         ",\"data_offsets\":[" + std::to_string(offset) + "," + std::to_string(offset + bytes) +
         "]}";
    offset += bytes;
  }
  h += "}";
  while ((8 + h.size()) % 8 != 0) h.push_back(' ');
  return h;
}

inline std::uint64_t tensor_bytes(const TensorView& t) {
  std::uint64_t n = dtype_size(t.dtype);
  for (std::uint64_t d : t.shape) n *= d;  // checked by safetensors_header
  return n;
}

// The whole file in memory (tests, small files).
inline std::vector<std::byte> safetensors_bytes(const std::vector<TensorView>& tensors,
                                                const MetadataEntries& metadata = {}) {
  const std::string h = safetensors_header(tensors, metadata);
  std::vector<std::byte> out(8 + h.size());
  const std::uint64_t n = h.size();
  std::memcpy(out.data(), &n, 8);
  std::memcpy(out.data() + 8, h.data(), h.size());
  for (const TensorView& t : tensors) {
    const auto* p = static_cast<const std::byte*>(t.data);
    out.insert(out.end(), p, p + tensor_bytes(t));
  }
  return out;
}

namespace detail {
[[noreturn]] inline void throw_errno(const std::string& path, const std::string& what) {
  throw CheckpointError(path + ": " + what + ": " + std::strerror(errno));
}

inline void write_all(int fd, const void* data, std::size_t n, const std::string& path) {
  const auto* p = static_cast<const char*>(data);
  while (n > 0) {
    const ssize_t w = ::write(fd, p, std::min<std::size_t>(n, std::size_t(1) << 30));
    if (w < 0) {
      if (errno == EINTR) continue;
      throw_errno(path, "write failed");
    }
    p += w;
    n -= std::size_t(w);
  }
}

inline std::string parent_directory(const std::string& path) {
  const auto slash = path.rfind('/');
  if (slash == std::string::npos) return ".";
  return slash == 0 ? "/" : path.substr(0, slash);
}
}  // namespace detail

// Writes a safetensors file atomically: `path.tmp.<pid>`, fsync, rename over path, fsync of the
// directory. On any failure the temporary file is removed and path is as it was.
inline void write_safetensors(const std::string& path, const std::vector<TensorView>& tensors,
                              const MetadataEntries& metadata = {}) {
  const std::string header = safetensors_header(tensors, metadata);
  const std::string tmp = path + ".tmp." + std::to_string(::getpid());
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) detail::throw_errno(tmp, "cannot create");
  try {
    const std::uint64_t n = header.size();
    detail::write_all(fd, &n, 8, tmp);
    detail::write_all(fd, header.data(), header.size(), tmp);
    for (const TensorView& t : tensors) detail::write_all(fd, t.data, tensor_bytes(t), tmp);
    if (::fsync(fd) != 0) detail::throw_errno(tmp, "fsync failed");
    const int closed = ::close(fd);
    if (closed != 0) {
      ::unlink(tmp.c_str());
      detail::throw_errno(tmp, "close failed");
    }
  } catch (...) {
    ::close(fd);
    ::unlink(tmp.c_str());
    throw;
  }
  if (::rename(tmp.c_str(), path.c_str()) != 0) {
    const int err = errno;
    ::unlink(tmp.c_str());
    errno = err;
    detail::throw_errno(path, "cannot rename " + tmp + " to it");
  }
  const std::string dir = detail::parent_directory(path);
  const int dfd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (dfd >= 0) {  // the rename is durable once its directory is
    const int synced = ::fsync(dfd);
    ::close(dfd);
    if (synced != 0) detail::throw_errno(dir, "fsync of the directory failed");
  }
}

// ---------------------------------------------------------------------------------------------
// Reading

struct TensorInfo {
  std::string name;
  Dtype dtype;
  std::vector<std::uint64_t> shape;
  std::uint64_t begin, end;  // within the buffer
  std::uint64_t numel() const {
    std::uint64_t n = 1;
    for (auto d : shape) n *= d;  // checked when the header was read
    return n;
  }
};

inline constexpr std::uint64_t kMaxHeaderBytes = 100'000'000;  // the reference reader's cap

class SafetensorsFile {
 public:
  // Reads and validates the whole file.
  static SafetensorsFile read(const std::string& path) {
    const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC | O_NONBLOCK);
    if (fd < 0) detail::throw_errno(path, "cannot open");
    std::vector<std::byte> bytes;
    try {
      struct stat st {};
      if (::fstat(fd, &st) != 0) detail::throw_errno(path, "cannot stat");
      if (!S_ISREG(st.st_mode)) throw CheckpointError(path + ": not a regular file");
      bytes.resize(std::size_t(st.st_size));
      std::size_t got = 0;
      while (got < bytes.size()) {
        const ssize_t r = ::read(fd, bytes.data() + got, bytes.size() - got);
        if (r < 0 && errno == EINTR) continue;
        if (r < 0) detail::throw_errno(path, "read failed");
        if (r == 0) throw CheckpointError(path + ": file shrank while it was read");
        got += std::size_t(r);
      }
    } catch (...) {
      ::close(fd);
      throw;
    }
    ::close(fd);
    return SafetensorsFile(std::move(bytes), path);
  }

  // Validates a file already in memory; `source` names it in errors.
  SafetensorsFile(std::vector<std::byte> bytes, std::string source)
      : bytes_(std::move(bytes)), source_(std::move(source)) {
    parse();
  }

  const std::string& source() const { return source_; }
  // Tensors in header order.
  const std::vector<TensorInfo>& tensors() const { return tensors_; }
  const MetadataEntries& metadata() const { return metadata_; }

  const TensorInfo* find(std::string_view name) const {
    const auto it = std::lower_bound(by_name_.begin(), by_name_.end(), name,
                                     [&](std::size_t i, std::string_view n) { return tensors_[i].name < n; });
    return it != by_name_.end() && tensors_[*it].name == name ? &tensors_[*it] : nullptr;
  }
  const std::string* find_metadata(std::string_view key) const {
    for (const auto& [k, v] : metadata_)
      if (k == key) return &v;
    return nullptr;
  }

  std::span<const std::byte> data(const TensorInfo& t) const {
    return {bytes_.data() + buffer_start_ + t.begin, std::size_t(t.end - t.begin)};
  }

  // Copies tensor t into out (numel values of type T); its dtype must be T's.
  template <class T>
  void copy_to(const TensorInfo& t, T* out) const {
    if (t.dtype != dtype_of<T>())
      throw CheckpointError(source_ + ": tensor '" + t.name + "' is " +
                            std::string(dtype_name(t.dtype)) + ", not " +
                            std::string(dtype_name(dtype_of<T>())));
    const auto d = data(t);
    if (!d.empty()) std::memcpy(out, d.data(), d.size());
  }

 private:
  [[noreturn]] void fail(const std::string& what) const { throw CheckpointError(source_ + ": " + what); }

  void parse() {
    if (bytes_.size() < 8)
      fail("file is " + std::to_string(bytes_.size()) + " bytes, too short for the 8-byte header length");
    std::uint64_t n = 0;
    std::memcpy(&n, bytes_.data(), 8);
    if (n > kMaxHeaderBytes)
      fail("header length " + std::to_string(n) + " exceeds the limit of " +
           std::to_string(kMaxHeaderBytes) + " bytes");
    if (n > bytes_.size() - 8)
      fail("header length " + std::to_string(n) + " runs past the end of the file (" +
           std::to_string(bytes_.size()) + " bytes)");
    buffer_start_ = 8 + std::size_t(n);
    const std::string_view header(reinterpret_cast<const char*>(bytes_.data()) + 8, std::size_t(n));
    if (header.empty() || header[0] != '{') fail("header does not start with '{'");
    parse_header(header);
    check_layout();
  }

  void parse_header(std::string_view header) {
    JsonCursor j(header, source_);
    bool seen_metadata = false;
    std::unordered_set<std::string> names;
    if (!j.open_empty('{', '}', "at the start of the header")) {
      do {
        std::string name = j.read_string("as a tensor name");
        j.expect(':', "after a tensor name");
        if (name == "__metadata__") {
          if (seen_metadata) j.fail("'__metadata__' appears twice");
          seen_metadata = true;
          parse_metadata(j);
          continue;
        }
        if (!names.insert(name).second) j.fail("tensor '" + name + "' appears twice");
        tensors_.push_back(parse_entry(j, std::move(name)));
      } while (j.next_element('}', "in the header object"));
    }
    if (!j.at_end()) j.fail("unexpected bytes after the header object (only spaces may pad it)");
  }

  void parse_metadata(JsonCursor& j) {
    std::unordered_set<std::string> keys;
    if (j.open_empty('{', '}', "for __metadata__ (an object of strings)")) return;
    do {
      std::string key = j.read_string("as a __metadata__ key");
      j.expect(':', "after a __metadata__ key");
      if (!keys.insert(key).second) j.fail("__metadata__ key '" + key + "' appears twice");
      std::string value = j.read_string(("as the value of __metadata__ '" + key + "'").c_str());
      metadata_.emplace_back(std::move(key), std::move(value));
    } while (j.next_element('}', "in __metadata__"));
  }

  TensorInfo parse_entry(JsonCursor& j, std::string name) {
    const std::string ctx = "in tensor '" + name + "'";
    TensorInfo t{std::move(name), Dtype::U8, {}, 0, 0};
    bool has_dtype = false, has_shape = false, has_offsets = false;
    if (j.open_empty('{', '}', ctx.c_str())) j.fail("tensor '" + t.name + "' has no dtype");
    do {
      const std::string field = j.read_string(("as a field name " + ctx).c_str());
      j.expect(':', ("after a field name " + ctx).c_str());
      if (field == "dtype") {
        if (has_dtype) j.fail("'dtype' appears twice " + ctx);
        has_dtype = true;
        const std::string d = j.read_string(("as the dtype " + ctx).c_str());
        bool known = false;
        for (const auto& [dt, dn] : kDtypeNames)
          if (dn == d) t.dtype = dt, known = true;
        if (!known) j.fail("unknown dtype '" + d + "' " + ctx);
      } else if (field == "shape") {
        if (has_shape) j.fail("'shape' appears twice " + ctx);
        has_shape = true;
        if (!j.open_empty('[', ']', ("for the shape " + ctx).c_str())) {
          do {
            t.shape.push_back(j.read_uint64(("in the shape " + ctx).c_str()));
          } while (j.next_element(']', ("in the shape " + ctx).c_str()));
        }
      } else if (field == "data_offsets") {
        if (has_offsets) j.fail("'data_offsets' appears twice " + ctx);
        has_offsets = true;
        const std::string c = "in data_offsets " + ctx;
        j.expect('[', c.c_str());
        t.begin = j.read_uint64(c.c_str());
        j.expect(',', (c + " (it needs two numbers)").c_str());
        t.end = j.read_uint64(c.c_str());
        j.expect(']', (c + " (it needs two numbers)").c_str());
      } else {
        j.fail("unknown field '" + field + "' " + ctx);
      }
    } while (j.next_element('}', ctx.c_str()));
    if (!has_dtype) j.fail("tensor '" + t.name + "' has no dtype");
    if (!has_shape) j.fail("tensor '" + t.name + "' has no shape");
    if (!has_offsets) j.fail("tensor '" + t.name + "' has no data_offsets");
    return t;
  }

  void check_layout() {
    const std::uint64_t buffer = bytes_.size() - buffer_start_;
    for (const TensorInfo& t : tensors_) {
      if (t.begin > t.end)
        fail("tensor '" + t.name + "': data_offsets [" + std::to_string(t.begin) + ", " +
             std::to_string(t.end) + ") end before they begin");
      std::uint64_t bytes = dtype_size(t.dtype);
      bool overflow = false;
      for (auto d : t.shape) overflow |= __builtin_mul_overflow(bytes, d, &bytes);
      if (overflow || bytes != t.end - t.begin)
        fail("tensor '" + t.name + "': " + std::string(dtype_name(t.dtype)) + " " +
             shape_text(t.shape) + " needs " + (overflow ? "more than 2^64" : std::to_string(bytes)) +
             " bytes, data_offsets give " + std::to_string(t.end - t.begin));
    }
    std::vector<std::size_t> order(tensors_.size());
    for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
    std::sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) {
      return std::pair(tensors_[a].begin, tensors_[a].end) < std::pair(tensors_[b].begin, tensors_[b].end);
    });
    std::uint64_t at = 0;
    for (std::size_t i : order) {
      const TensorInfo& t = tensors_[i];
      if (t.begin != at)
        fail("tensor '" + t.name + "' starts at buffer byte " + std::to_string(t.begin) +
             (t.begin > at ? ", leaving a hole after byte " : ", overlapping data before byte ") +
             std::to_string(at));
      at = t.end;
    }
    if (at != buffer)
      fail(at > buffer ? "tensors need " + std::to_string(at) + " buffer bytes, the file holds " +
                             std::to_string(buffer) + " (truncated?)"
                       : std::to_string(buffer - at) + " trailing bytes after the last tensor");
    by_name_ = order;
    std::sort(by_name_.begin(), by_name_.end(),
              [&](std::size_t a, std::size_t b) { return tensors_[a].name < tensors_[b].name; });
  }

  std::vector<std::byte> bytes_;
  std::string source_;
  std::size_t buffer_start_ = 0;
  std::vector<TensorInfo> tensors_;
  std::vector<std::size_t> by_name_;
  MetadataEntries metadata_;
};

}  // namespace odm::io
