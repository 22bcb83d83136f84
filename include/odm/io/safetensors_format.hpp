// The parts of the safetensors format (safetensors.hpp) that the reader and the writer share:
// dtypes and their names and sizes, shapes as text, metadata entries, errors from the OS.
#pragma once

#include <bit>
#include <cerrno>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <span>
#include <string>
#include <string_view>
#include <type_traits>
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

namespace detail {
[[noreturn]] inline void throw_errno(const std::string& path, const std::string& what) {
  throw CheckpointError(path + ": " + what + ": " + std::strerror(errno));
}
}  // namespace detail

}  // namespace odm::io
