// Reading safetensors files (the format and the reader's checks: safetensors.hpp).
#pragma once

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <span>
#include <string>
#include <string_view>
#include <unordered_set>
#include <utility>
#include <vector>

#include "odm/io/safetensors_format.hpp"

namespace odm::io {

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
// More dimensions than any real tensor has; a cap keeps a shape's index to its header text.
inline constexpr std::size_t kMaxRank = 64;

class SafetensorsFile {
 public:
  // Reads and validates the whole file.
  // Reads and validates the file: the header first, then (only if the header and the layout it
  // declares fit the file) the tensor bytes, so a huge or hostile file is refused before its size
  // is allocated.
  static SafetensorsFile read(const std::string& path) {
    const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC | O_NONBLOCK);
    if (fd < 0) detail::throw_errno(path, "cannot open");
    try {
      struct stat st {};
      if (::fstat(fd, &st) != 0) detail::throw_errno(path, "cannot stat");
      if (!S_ISREG(st.st_mode)) throw CheckpointError(path + ": not a regular file");
      const std::uint64_t size = std::uint64_t(st.st_size);
      std::vector<std::byte> bytes;
      read_into(fd, bytes, std::min<std::uint64_t>(size, 8), path);
      std::uint64_t n = 0;
      if (bytes.size() == 8) std::memcpy(&n, bytes.data(), 8);
      if (bytes.size() == 8 && n <= kMaxHeaderBytes && n <= size - 8)
        read_into(fd, bytes, 8 + n, path);
      SafetensorsFile file(std::move(bytes), path, size);  // validates the header against `size`
      read_into(fd, file.bytes_, size, path);
      ::close(fd);
      return file;
    } catch (...) {
      ::close(fd);
      throw;
    }
  }

  // Validates a file already in memory; `source` names it in errors.
  SafetensorsFile(std::vector<std::byte> bytes, std::string source)
      : bytes_(std::move(bytes)), source_(std::move(source)), file_size_(bytes_.size()) {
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

  // The first bytes of a file of file_size bytes (at least its header, when it has one in range).
  SafetensorsFile(std::vector<std::byte> prefix, std::string source, std::uint64_t file_size)
      : bytes_(std::move(prefix)), source_(std::move(source)), file_size_(file_size) {
    parse();
  }

  // Grows `bytes` to `size` bytes from fd's current position.
  static void read_into(int fd, std::vector<std::byte>& bytes, std::uint64_t size, const std::string& path) {
    std::size_t got = bytes.size();
    bytes.resize(std::size_t(size));
    while (got < bytes.size()) {
      const ssize_t r = ::read(fd, bytes.data() + got, bytes.size() - got);
      if (r < 0 && errno == EINTR) continue;
      if (r < 0) detail::throw_errno(path, "read failed");
      if (r == 0) throw CheckpointError(path + ": file shrank while it was read");
      got += std::size_t(r);
    }
  }

  void parse() {
    if (file_size_ < 8)
      fail("file is " + std::to_string(file_size_) + " bytes, too short for the 8-byte header length");
    std::uint64_t n = 0;
    std::memcpy(&n, bytes_.data(), 8);
    if (n > kMaxHeaderBytes)
      fail("header length " + std::to_string(n) + " exceeds the limit of " +
           std::to_string(kMaxHeaderBytes) + " bytes");
    if (n > file_size_ - 8)
      fail("header length " + std::to_string(n) + " runs past the end of the file (" +
           std::to_string(file_size_) + " bytes)");
    buffer_start_ = 8 + std::size_t(n);
    const std::string_view header(reinterpret_cast<const char*>(bytes_.data()) + 8, std::size_t(n));
    if (header.empty() || header[0] != '{') fail("header does not start with '{'");
    parse_header(header);
    check_layout();
  }

  void parse_header(std::string_view header) {
    JsonCursor j(header, source_);
    bool seen_metadata = false;
    // every entry spells "data_offsets": reserving for them avoids the vector's doubling
    std::size_t entries = 0;
    for (std::size_t at = header.find("\"data_offsets\""); at != std::string_view::npos;
         at = header.find("\"data_offsets\"", at + 1))
      ++entries;
    tensors_.reserve(entries);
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
    TensorInfo t{std::move(name), Dtype::U8, {}, 0, 0};
    j.set_subject(t.name);  // errors below start with "tensor '<name>': " (built only on failure)
    bool has_dtype = false, has_shape = false, has_offsets = false;
    if (j.open_empty('{', '}', "for its entry")) j.fail("has no dtype");
    do {
      const std::string field = j.read_string("as a field name");
      j.expect(':', "after a field name");
      if (field == "dtype") {
        if (has_dtype) j.fail("'dtype' appears twice");
        has_dtype = true;
        const std::string d = j.read_string("as the dtype");
        bool known = false;
        for (const auto& [dt, dn] : kDtypeNames)
          if (dn == d) t.dtype = dt, known = true;
        if (!known) j.fail("unknown dtype '" + d + "'");
      } else if (field == "shape") {
        if (has_shape) j.fail("'shape' appears twice");
        has_shape = true;
        if (!j.open_empty('[', ']', "for the shape")) {
          do {
            if (t.shape.size() == kMaxRank)
              j.fail("shape has more than " + std::to_string(kMaxRank) + " dimensions");
            t.shape.push_back(j.read_uint64("in the shape"));
          } while (j.next_element(']', "in the shape"));
        }
      } else if (field == "data_offsets") {
        if (has_offsets) j.fail("'data_offsets' appears twice");
        has_offsets = true;
        j.expect('[', "for data_offsets");
        t.begin = j.read_uint64("in data_offsets");
        j.expect(',', "in data_offsets (it needs two numbers)");
        t.end = j.read_uint64("in data_offsets");
        j.expect(']', "in data_offsets (it needs two numbers)");
      } else {
        j.fail("unknown field '" + field + "'");
      }
    } while (j.next_element('}', "in its entry"));
    if (!has_dtype) j.fail("has no dtype");
    if (!has_shape) j.fail("has no shape");
    if (!has_offsets) j.fail("has no data_offsets");
    j.set_subject({});
    return t;
  }

  void check_layout() {
    std::vector<std::size_t> by_name(tensors_.size());  // duplicates first: they explain overlaps
    for (std::size_t i = 0; i < by_name.size(); ++i) by_name[i] = i;
    std::sort(by_name.begin(), by_name.end(),
              [&](std::size_t a, std::size_t b) { return tensors_[a].name < tensors_[b].name; });
    for (std::size_t i = 1; i < by_name.size(); ++i)
      if (tensors_[by_name[i]].name == tensors_[by_name[i - 1]].name)
        fail("tensor '" + tensors_[by_name[i]].name + "' appears twice");
    const std::uint64_t buffer = file_size_ - buffer_start_;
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
    by_name_ = std::move(by_name);
  }

  std::vector<std::byte> bytes_;  // the whole file once read() returns
  std::string source_;
  std::uint64_t file_size_ = 0;  // what the header is checked against; bytes_ may hold only the header yet
  std::size_t buffer_start_ = 0;
  std::vector<TensorInfo> tensors_;
  std::vector<std::size_t> by_name_;
  MetadataEntries metadata_;
};

}  // namespace odm::io
