// A thin, checked layer over the HDF5 C library for odm's dataset files (target odm::hdf5).
//
// Every call's failure becomes an odm::ValueError naming the file, the key and HDF5's own reason;
// HDF5's printing of its error stack to stderr is switched off. Reads check the type class,
// rank and size before anything is allocated, so a damaged file is refused by name, never read
// into a huge buffer. Files are written with the 1.8 format (checksummed metadata) and Fletcher-32
// checksums on every array, so damage to written bytes is found when they are read. The HDF5 C
// library is not thread-safe as Debian builds it: use these functions from one thread at a time.
#pragma once

#include <hdf5.h>

#include <algorithm>
#include <cstdint>
#include <cstring>
#include <limits>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include "odm/core/error.hpp"

namespace odm::data::h5 {

// Owns one HDF5 identifier and closes it with the matching H5?close.
class Handle {
 public:
  Handle() = default;
  Handle(hid_t id, herr_t (*close)(hid_t)) : id_(id), close_(close) {}
  Handle(Handle&& o) noexcept : id_(std::exchange(o.id_, -1)), close_(o.close_) {}
  Handle& operator=(Handle&& o) noexcept {
    if (this != &o) reset(), id_ = std::exchange(o.id_, -1), close_ = o.close_;
    return *this;
  }
  Handle(const Handle&) = delete;
  Handle& operator=(const Handle&) = delete;
  ~Handle() { reset(); }
  hid_t get() const { return id_; }
  bool valid() const { return id_ >= 0; }

 private:
  void reset() {
    if (id_ >= 0 && close_) close_(id_);
    id_ = -1;
  }
  hid_t id_ = -1;
  herr_t (*close_)(hid_t) = nullptr;
};

// Stops HDF5 printing its error stack (the default handler) for this thread.
inline void silence_errors() { H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr); }

// The descriptions on HDF5's current error stack, innermost last, then clears it.
inline std::string error_stack() {
  std::string out;
  H5Ewalk2(
      H5E_DEFAULT, H5E_WALK_DOWNWARD,
      [](unsigned, const H5E_error2_t* e, void* data) -> herr_t {
        auto& s = *static_cast<std::string*>(data);
        if (e->desc && *e->desc) s += (s.empty() ? "" : "; ") + printable(e->desc, 120);
        return 0;
      },
      &out);
  H5Eclear2(H5E_DEFAULT);
  return out.empty() ? "no reason given" : out;
}

[[noreturn]] inline void fail(const std::string& where, const std::string& what) {
  throw ValueError(where + ": " + what + " (HDF5: " + error_stack() + ")");
}

inline Handle check(hid_t id, herr_t (*close)(hid_t), const std::string& where,
                    const std::string& what) {
  if (id < 0) fail(where, what);
  return Handle(id, close);
}

inline void check(herr_t rc, const std::string& where, const std::string& what) {
  if (rc < 0) fail(where, what);
}

// An open file, with the path for messages.
struct File {
  Handle id;
  std::string path;
  hsize_t size = 0;  // bytes on disk, bounds what a read may claim

  static File open(const std::string& path) {
    silence_errors();
    File f;
    f.path = path;
    f.id = check(H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT), H5Fclose, path,
                 "not a readable HDF5 file (missing, truncated or damaged)");
    check(H5Fget_filesize(f.id.get(), &f.size), path, "cannot get the file's size");
    return f;
  }

  static File create(const std::string& path) {
    silence_errors();
    File f;
    f.path = path;
    Handle fapl = check(H5Pcreate(H5P_FILE_ACCESS), H5Pclose, path, "H5Pcreate");
    check(H5Pset_libver_bounds(fapl.get(), H5F_LIBVER_V110, H5F_LIBVER_V110), path,
          "cannot select the 1.10 file format");
    // No modification times in object headers (here the root group's; groups and datasets below
    // likewise): the same data make the same bytes, so a rerun's file compares equal to cmp.
    Handle fcpl = check(H5Pcreate(H5P_FILE_CREATE), H5Pclose, path, "H5Pcreate");
    check(H5Pset_obj_track_times(fcpl.get(), 0), path, "H5Pset_obj_track_times");
    f.id = check(H5Fcreate(path.c_str(), H5F_ACC_TRUNC, fcpl.get(), fapl.get()), H5Fclose, path,
                 "cannot create the file");
    return f;
  }
};

// True when every component of the slash-separated path exists below loc.
inline bool exists(hid_t loc, const std::string& path) {
  for (std::size_t pos = path.find('/'); ; pos = path.find('/', pos + 1)) {
    const std::string prefix = path.substr(0, pos);
    if (H5Lexists(loc, prefix.c_str(), H5P_DEFAULT) <= 0) {
      H5Eclear2(H5E_DEFAULT);
      return false;
    }
    if (pos == std::string::npos) return true;
  }
}

// A dataset at a path, or an attribute of loc with that name: the two read and write alike.
enum class Node { dataset, attribute };

// What a read expects: the element kind, and the rank (0 = scalar).
enum class Kind { real, integer, flag, text };

struct Shape {
  std::vector<hsize_t> dims;
  hsize_t rows() const { return dims.empty() ? 1 : dims[0]; }
  hsize_t cols() const { return dims.size() < 2 ? 1 : dims[1]; }
  hsize_t count() const {
    hsize_t n = 1;
    for (hsize_t d : dims) n *= d;
    return n;
  }
};

namespace detail {

inline const char* kind_name(Kind k) {
  switch (k) {
    case Kind::real: return "floating point";
    case Kind::integer: return "integer";
    case Kind::flag: return "boolean or integer";
    case Kind::text: return "string";
  }
  return "?";
}

inline const char* class_name(H5T_class_t c) {
  switch (c) {
    case H5T_INTEGER: return "integer";
    case H5T_FLOAT: return "floating point";
    case H5T_STRING: return "string";
    case H5T_ENUM: return "enum";
    case H5T_COMPOUND: return "compound";
    case H5T_ARRAY: return "array";
    case H5T_VLEN: return "variable-length";
    default: return "another class";
  }
}

// An opened node with its type and shape checked against what the caller expects.
struct Opened {
  Handle obj, type, space;
  Shape shape;
  H5T_class_t cls = H5T_NO_CLASS;
  Node node = Node::dataset;
};

// A dataset's stored bytes must exist, and a contiguous one's must be exactly its elements and
// lie inside the file: libhdf5 1.10 trusts the layout and fill-value messages of an
// unchecksummed (pre-1.8 format) file and copies past its buffers when they disagree.
inline void check_storage(const File& f, const Opened& o, hsize_t need, const std::string& key) {
  if (need == 0) return;
  const hsize_t stored = H5Dget_storage_size(o.obj.get());
  if (stored == 0)
    throw ValueError(f.path + ": '" + key + "' has no stored data (never written, or damaged)");
  Handle dcpl = check(H5Dget_create_plist(o.obj.get()), H5Pclose, f.path,
                      "cannot read the layout of '" + key + "'");
  const H5D_layout_t layout = H5Pget_layout(dcpl.get());
  if (layout < 0) fail(f.path, "cannot read the layout of '" + key + "'");
  if (layout != H5D_CONTIGUOUS) return;
  const haddr_t offset = H5Dget_offset(o.obj.get());
  if (offset == HADDR_UNDEF) fail(f.path, "'" + key + "' has stored bytes but no address");
  if (stored != need)
    throw ValueError(f.path + ": '" + key + "' stores " + std::to_string(stored) +
                     " bytes for elements that need " + std::to_string(need) + " (damaged layout)");
  if (offset > f.size || stored > f.size - offset)
    throw ValueError(f.path + ": '" + key + "' lies past the end of the file (damaged or truncated)");
}

inline Opened open_node(const File& f, hid_t loc, Node node, const std::string& name, Kind kind,
                        int rank, const std::string& key) {
  Opened o;
  o.node = node;
  if (node == Node::dataset) {
    if (!exists(loc, name)) throw ValueError(f.path + ": missing dataset '" + key + "'");
    H5O_info_t info;
    if (H5Oget_info_by_name(loc, name.c_str(), &info, H5P_DEFAULT) < 0)
      fail(f.path, "cannot inspect '" + key + "'");
    if (info.type != H5O_TYPE_DATASET)
      throw ValueError(f.path + ": '" + key + "' is not a dataset");
    o.obj = check(H5Dopen2(loc, name.c_str(), H5P_DEFAULT), H5Dclose, f.path,
                  "cannot open dataset '" + key + "'");
    o.type = check(H5Dget_type(o.obj.get()), H5Tclose, f.path, "cannot read the type of '" + key + "'");
    o.space = check(H5Dget_space(o.obj.get()), H5Sclose, f.path, "cannot read the shape of '" + key + "'");
  } else {
    const htri_t has = H5Aexists(loc, name.c_str());
    if (has < 0) fail(f.path, "cannot look up attribute '" + key + "'");
    if (has == 0) throw ValueError(f.path + ": missing attribute '" + key + "'");
    o.obj = check(H5Aopen(loc, name.c_str(), H5P_DEFAULT), H5Aclose, f.path,
                  "cannot open attribute '" + key + "'");
    o.type = check(H5Aget_type(o.obj.get()), H5Tclose, f.path, "cannot read the type of '" + key + "'");
    o.space = check(H5Aget_space(o.obj.get()), H5Sclose, f.path, "cannot read the shape of '" + key + "'");
  }
  o.cls = H5Tget_class(o.type.get());
  const bool ok = kind == Kind::real     ? o.cls == H5T_FLOAT
                  : kind == Kind::integer ? o.cls == H5T_INTEGER
                  : kind == Kind::flag    ? (o.cls == H5T_INTEGER || o.cls == H5T_ENUM)
                                          : o.cls == H5T_STRING;
  if (!ok)
    throw ValueError(f.path + ": '" + key + "' holds " + class_name(o.cls) + " values, expected " +
                     kind_name(kind));
  if (kind == Kind::flag && o.cls == H5T_ENUM && H5Tget_size(o.type.get()) != 1)
    throw ValueError(f.path + ": '" + key + "' is an enum of " +
                     std::to_string(H5Tget_size(o.type.get())) + " bytes, expected a boolean");
  const H5S_class_t sc = H5Sget_simple_extent_type(o.space.get());
  const int got_rank = sc == H5S_SCALAR ? 0 : H5Sget_simple_extent_ndims(o.space.get());
  if (sc == H5S_NULL || got_rank < 0) throw ValueError(f.path + ": '" + key + "' has no data");
  if (got_rank != rank)
    throw ValueError(f.path + ": '" + key + "' has rank " + std::to_string(got_rank) +
                     ", expected " + std::to_string(rank));
  o.shape.dims.resize(std::size_t(rank));
  if (rank > 0 && H5Sget_simple_extent_dims(o.space.get(), o.shape.dims.data(), nullptr) < 0)
    fail(f.path, "cannot read the shape of '" + key + "'");
  // A damaged header may claim any size: refuse what the file cannot hold before allocating.
  hsize_t count = 1;
  for (hsize_t d : o.shape.dims) {
    if (d != 0 && count > (hsize_t(1) << 40) / d)
      throw ValueError(f.path + ": '" + key + "' claims more elements than any file holds");
    count *= d;
  }
  const hsize_t elem = std::max<hsize_t>(1, H5Tget_size(o.type.get()));
  if (count * std::min<hsize_t>(elem, 8) > 16 * f.size + (hsize_t(1) << 20))
    throw ValueError(f.path + ": '" + key + "' claims " + std::to_string(count) +
                     " elements, more than the file's " + std::to_string(f.size) + " bytes hold");
  if (node == Node::dataset) check_storage(f, o, count * elem, key);
  return o;
}

inline herr_t read_raw(const Opened& o, hid_t memtype, void* out) {
  return o.node == Node::dataset ? H5Dread(o.obj.get(), memtype, H5S_ALL, H5S_ALL, H5P_DEFAULT, out)
                                 : H5Aread(o.obj.get(), memtype, out);
}

}  // namespace detail

// Reads a floating-point array (converted to T) of the given rank; shape receives its dims.
template <class T>
std::vector<T> read_real(const File& f, hid_t loc, Node node, const std::string& name, int rank,
                         Shape& shape, const std::string& key) {
  static_assert(std::is_same_v<T, float> || std::is_same_v<T, double>);
  auto o = detail::open_node(f, loc, node, name, Kind::real, rank, key);
  shape = o.shape;
  std::vector<T> out(std::size_t(shape.count()));
  if (!out.empty() &&
      detail::read_raw(o, std::is_same_v<T, float> ? H5T_NATIVE_FLOAT : H5T_NATIVE_DOUBLE,
                       out.data()) < 0)
    fail(f.path, "cannot read '" + key + "' (damaged data or checksum mismatch)");
  return out;
}

inline std::vector<std::int64_t> read_integer(const File& f, hid_t loc, Node node,
                                              const std::string& name, int rank, Shape& shape,
                                              const std::string& key) {
  auto o = detail::open_node(f, loc, node, name, Kind::integer, rank, key);
  shape = o.shape;
  std::vector<std::int64_t> out(std::size_t(shape.count()));
  if (!out.empty() && detail::read_raw(o, H5T_NATIVE_INT64, out.data()) < 0)
    fail(f.path, "cannot read '" + key + "' (damaged data or checksum mismatch)");
  return out;
}

// A boolean column: h5py's bool (an int8 enum FALSE/TRUE) or any integer; every value 0 or 1.
inline std::vector<std::uint8_t> read_flags(const File& f, hid_t loc, Node node,
                                            const std::string& name, Shape& shape,
                                            const std::string& key) {
  auto o = detail::open_node(f, loc, node, name, Kind::flag, 1, key);
  shape = o.shape;
  std::vector<std::uint8_t> out(std::size_t(shape.count()));
  if (out.empty()) return out;
  if (o.cls == H5T_ENUM) {
    // The enum's stored integers, read as they are (HDF5 converts enums only to enums).
    Handle mem = check(H5Tget_native_type(o.type.get(), H5T_DIR_ASCEND), H5Tclose, f.path,
                       "cannot map the type of '" + key + "'");
    if (detail::read_raw(o, mem.get(), out.data()) < 0)
      fail(f.path, "cannot read '" + key + "' (damaged data or checksum mismatch)");
  } else {
    std::vector<std::int64_t> v(out.size());
    if (detail::read_raw(o, H5T_NATIVE_INT64, v.data()) < 0)
      fail(f.path, "cannot read '" + key + "' (damaged data or checksum mismatch)");
    for (std::size_t i = 0; i < v.size(); ++i) {
      if (v[i] != 0 && v[i] != 1)
        throw ValueError(f.path + ": '" + key + "' row " + std::to_string(i) + " is " +
                         std::to_string(v[i]) + " (must be 0 or 1)");
      out[i] = std::uint8_t(v[i]);
    }
  }
  for (std::size_t i = 0; i < out.size(); ++i)
    if (out[i] > 1)
      throw ValueError(f.path + ": '" + key + "' row " + std::to_string(i) + " is " +
                       std::to_string(int(out[i])) + " (must be 0 or 1)");
  return out;
}

// A scalar string, fixed or variable length (h5py writes str as variable-length UTF-8).
inline std::string read_text(const File& f, hid_t loc, Node node, const std::string& name,
                             const std::string& key) {
  auto o = detail::open_node(f, loc, node, name, Kind::text, 0, key);
  const htri_t var = H5Tis_variable_str(o.type.get());
  if (var < 0) fail(f.path, "cannot inspect the string '" + key + "'");
  const H5T_cset_t cset = H5Tget_cset(o.type.get());
  if (cset != H5T_CSET_ASCII && cset != H5T_CSET_UTF8)
    throw ValueError(f.path + ": '" + key + "' has an unknown character set");
  if (var > 0) {
    Handle mem = check(H5Tcopy(H5T_C_S1), H5Tclose, f.path, "H5Tcopy");
    check(H5Tset_size(mem.get(), H5T_VARIABLE), f.path, "H5Tset_size");
    check(H5Tset_cset(mem.get(), cset), f.path, "H5Tset_cset");  // HDF5 converts no charsets
    char* p = nullptr;
    if (detail::read_raw(o, mem.get(), &p) < 0)
      fail(f.path, "cannot read '" + key + "' (damaged data or checksum mismatch)");
    std::string s = p ? std::string(p) : std::string();
    if (p) H5free_memory(p);
    return s;
  }
  const std::size_t n = H5Tget_size(o.type.get());
  if (n == 0 || n > (std::size_t(1) << 24) || n > 16 * f.size + (1u << 20))
    throw ValueError(f.path + ": '" + key + "' claims a string of " + std::to_string(n) + " bytes");
  Handle mem = check(H5Tcopy(H5T_C_S1), H5Tclose, f.path, "H5Tcopy");
  check(H5Tset_size(mem.get(), n), f.path, "H5Tset_size");
  check(H5Tset_strpad(mem.get(), H5T_STR_NULLPAD), f.path, "H5Tset_strpad");  // keeps all n bytes
  check(H5Tset_cset(mem.get(), cset), f.path, "H5Tset_cset");
  std::string s(n, '\0');
  if (detail::read_raw(o, mem.get(), s.data()) < 0)
    fail(f.path, "cannot read '" + key + "' (damaged data or checksum mismatch)");
  s.resize(std::strlen(s.c_str()));
  return s;
}

// Writing. Datasets get intermediate groups as needed; arrays are chunked with Fletcher-32.
inline Handle create_group(const File& f, hid_t loc, const std::string& name) {
  Handle gcpl = check(H5Pcreate(H5P_GROUP_CREATE), H5Pclose, f.path, "H5Pcreate");
  check(H5Pset_obj_track_times(gcpl.get(), 0), f.path, "H5Pset_obj_track_times");
  return check(H5Gcreate2(loc, name.c_str(), H5P_DEFAULT, gcpl.get(), H5P_DEFAULT), H5Gclose,
               f.path, "cannot create group '" + name + "'");
}

namespace detail {

inline Handle create_node(const File& f, hid_t loc, Node node, const std::string& name,
                          hid_t type, const std::vector<hsize_t>& dims) {
  Handle space = dims.empty()
                     ? check(H5Screate(H5S_SCALAR), H5Sclose, f.path, "H5Screate")
                     : check(H5Screate_simple(int(dims.size()), dims.data(), nullptr), H5Sclose,
                             f.path, "H5Screate_simple");
  if (node == Node::attribute)
    return check(H5Acreate2(loc, name.c_str(), type, space.get(), H5P_DEFAULT, H5P_DEFAULT),
                 H5Aclose, f.path, "cannot create attribute '" + name + "'");
  // Intermediate groups made here rather than by HDF5, which would give them timestamps.
  for (std::size_t pos = name.find('/'); pos != std::string::npos; pos = name.find('/', pos + 1))
    if (!exists(loc, name.substr(0, pos))) create_group(f, loc, name.substr(0, pos));
  Handle lcpl = check(H5Pcreate(H5P_LINK_CREATE), H5Pclose, f.path, "H5Pcreate");
  Handle dcpl = check(H5Pcreate(H5P_DATASET_CREATE), H5Pclose, f.path, "H5Pcreate");
  check(H5Pset_obj_track_times(dcpl.get(), 0), f.path, "H5Pset_obj_track_times");
  hsize_t count = 1;
  for (hsize_t d : dims) count *= d;
  if (!dims.empty() && count > 0) {
    // Chunks of about 256 KiB along the rows; Fletcher-32 catches damaged bytes on read.
    std::vector<hsize_t> chunk = dims;
    const hsize_t row_bytes = std::max<hsize_t>(1, count / dims[0] * H5Tget_size(type));
    chunk[0] = std::max<hsize_t>(1, std::min<hsize_t>(dims[0], (hsize_t(1) << 18) / row_bytes));
    check(H5Pset_chunk(dcpl.get(), int(chunk.size()), chunk.data()), f.path, "H5Pset_chunk");
    check(H5Pset_fletcher32(dcpl.get()), f.path, "H5Pset_fletcher32");
  }
  return check(H5Dcreate2(loc, name.c_str(), type, space.get(), lcpl.get(), dcpl.get(), H5P_DEFAULT),
               H5Dclose, f.path, "cannot create dataset '" + name + "'");
}

inline void write_raw(const File& f, hid_t loc, Node node, const std::string& name, hid_t file_type,
                      hid_t mem_type, const std::vector<hsize_t>& dims, const void* data) {
  Handle h = create_node(f, loc, node, name, file_type, dims);
  hsize_t count = 1;
  for (hsize_t d : dims) count *= d;
  if (count == 0) return;
  const herr_t rc = node == Node::dataset
                        ? H5Dwrite(h.get(), mem_type, H5S_ALL, H5S_ALL, H5P_DEFAULT, data)
                        : H5Awrite(h.get(), mem_type, data);
  if (rc < 0) fail(f.path, "cannot write '" + name + "'");
}

// h5py's bool: an int8 enum with FALSE = 0 and TRUE = 1.
inline Handle bool_type(const File& f) {
  Handle t = check(H5Tenum_create(H5T_NATIVE_INT8), H5Tclose, f.path, "H5Tenum_create");
  const std::int8_t no = 0, yes = 1;
  check(H5Tenum_insert(t.get(), "FALSE", &no), f.path, "H5Tenum_insert");
  check(H5Tenum_insert(t.get(), "TRUE", &yes), f.path, "H5Tenum_insert");
  return t;
}

}  // namespace detail

// file_type: H5T_IEEE_F32LE or H5T_IEEE_F64LE; data row-major with the given dims.
template <class T>
void write_real(const File& f, hid_t loc, Node node, const std::string& name, hid_t file_type,
                const std::vector<hsize_t>& dims, const T* data) {
  detail::write_raw(f, loc, node, name, file_type,
                    std::is_same_v<T, float> ? H5T_NATIVE_FLOAT : H5T_NATIVE_DOUBLE, dims, data);
}

inline void write_integer(const File& f, hid_t loc, Node node, const std::string& name,
                          const std::vector<hsize_t>& dims, const std::int64_t* data) {
  detail::write_raw(f, loc, node, name, H5T_STD_I64LE, H5T_NATIVE_INT64, dims, data);
}

inline void write_flags(const File& f, hid_t loc, Node node, const std::string& name,
                        const std::vector<std::uint8_t>& flags) {
  Handle t = detail::bool_type(f);
  std::vector<std::int8_t> v(flags.begin(), flags.end());
  detail::write_raw(f, loc, node, name, t.get(), t.get(), {hsize_t(v.size())}, v.data());
}

// Fixed-length, not variable-length: a variable-length string lives in HDF5's global heap,
// which has no checksum, and a damaged heap reference crashes libhdf5 1.10 on read.
inline void write_text(const File& f, hid_t loc, Node node, const std::string& name,
                       const std::string& text) {
  Handle t = check(H5Tcopy(H5T_C_S1), H5Tclose, f.path, "H5Tcopy");
  check(H5Tset_size(t.get(), std::max<std::size_t>(1, text.size())), f.path, "H5Tset_size");
  check(H5Tset_strpad(t.get(), H5T_STR_NULLPAD), f.path, "H5Tset_strpad");
  check(H5Tset_cset(t.get(), H5T_CSET_UTF8), f.path, "H5Tset_cset");
  const std::string padded = text.empty() ? std::string(1, '\0') : text;
  detail::write_raw(f, loc, node, name, t.get(), t.get(), {}, padded.data());
}


inline Handle open_group(const File& f, hid_t loc, const std::string& name, const std::string& key) {
  if (!exists(loc, name)) throw ValueError(f.path + ": missing group '" + key + "'");
  H5O_info_t info;
  if (H5Oget_info_by_name(loc, name.c_str(), &info, H5P_DEFAULT) < 0)
    fail(f.path, "cannot inspect '" + key + "'");
  if (info.type != H5O_TYPE_GROUP) throw ValueError(f.path + ": '" + key + "' is not a group");
  return check(H5Gopen2(loc, name.c_str(), H5P_DEFAULT), H5Gclose, f.path,
               "cannot open group '" + key + "'");
}

}  // namespace odm::data::h5
