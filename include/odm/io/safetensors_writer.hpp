// Writing safetensors files (the format: safetensors.hpp): the padded header, the whole file in
// memory, and the atomic write to disk (temporary file, fsync, rename, fsync of the directory).
#pragma once

#include <cstddef>
#include <cstdint>
#include <cstring>
#include <string>
#include <string_view>
#include <vector>

#include "odm/io/durable_file.hpp"
#include "odm/io/safetensors_format.hpp"

namespace odm::io {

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

// Writes a safetensors file atomically (io::write_file_atomically: `path.tmp.<pid>`, fsync,
// rename over path, fsync of the directory), straight from the tensors' memory. On any failure
// the temporary file is removed, path is as it was, and an IoError names the reason.
inline void write_safetensors(const std::string& path, const std::vector<TensorView>& tensors,
                              const MetadataEntries& metadata = {}) {
  const std::string header = safetensors_header(tensors, metadata);
  const std::uint64_t n = header.size();
  std::vector<std::string_view> pieces = {{reinterpret_cast<const char*>(&n), 8}, header};
  for (const TensorView& t : tensors)
    pieces.emplace_back(static_cast<const char*>(t.data), std::size_t(tensor_bytes(t)));
  write_file_atomically(path, pieces);
}

}  // namespace odm::io
