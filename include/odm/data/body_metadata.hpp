// The body's Morphology, the pioneer's description and the statistics, stored beside the data
// (odm::hdf5): enough for a file alone to be tokenized into per-joint grids.
//
// Keys, below a prefix (D4RL layout: datasets under "metadata/odm/"; Minari layout: attributes
// of the file's root named "odm.", since Minari counts every root group as an episode):
//   body/name, body/joint_names (one string, names separated by '\n')
//   body/K, body/n, body/m, body/x            int64 scalars
//   body/obs_mask (K x n), body/act_mask (K x m)   int64 0/1
//   body/parent (K)                            int64, -1 for a root
//   body/flat_obs (n_s x 3)                    int64 rows (source: 0 joint / 1 extero, joint, feature)
//   body/flat_action (n_a x 2)                 int64 rows (joint, slot)
//   body/action_low, body/action_high (n_a)    float64
//   pioneer                                    string
//   statistics/obs_mean, statistics/obs_std (n_s) float64; statistics/episodes int64;
//   statistics/{reward,return,length}_{mean,std} float64 scalars
//   infos/nq, infos/nv                         int64: the widths of infos/qpos and infos/qvel,
//                                              present when they are
#pragma once

#include <string>
#include <tuple>

#include "odm/data/dataset.hpp"
#include "odm/data/hdf5_file.hpp"
#include "odm/env/morphology.hpp"

namespace odm::data {

// Where the metadata lives: node kind, and how a key becomes a name (prefix, '/' or '.').
struct MetadataPlace {
  h5::Node node;
  std::string prefix;  // "metadata/odm/" or "odm."
  char separator;      // '/' for datasets, '.' for attributes
  std::string name(const std::string& key) const {
    std::string k = key;
    for (char& c : k)
      if (c == '/') c = separator;
    return prefix + k;
  }
};

namespace detail {

inline void put_int(const h5::File& f, hid_t loc, const MetadataPlace& p, const std::string& key,
                    std::int64_t v) {
  h5::write_integer(f, loc, p.node, p.name(key), {}, &v);
}
inline void put_double(const h5::File& f, hid_t loc, const MetadataPlace& p, const std::string& key,
                       double v) {
  h5::write_real(f, loc, p.node, p.name(key), H5T_IEEE_F64LE, {}, &v);
}
inline std::int64_t get_int(const h5::File& f, hid_t loc, const MetadataPlace& p,
                            const std::string& key) {
  h5::Shape s;
  return h5::read_integer(f, loc, p.node, p.name(key), 0, s, p.name(key))[0];
}
inline double get_double(const h5::File& f, hid_t loc, const MetadataPlace& p,
                         const std::string& key) {
  h5::Shape s;
  return h5::read_real<double>(f, loc, p.node, p.name(key), 0, s, p.name(key))[0];
}
// An int64 array of exactly rows x cols (rank 1 when cols == 0).
inline std::vector<std::int64_t> get_ints(const h5::File& f, hid_t loc, const MetadataPlace& p,
                                          const std::string& key, Index rows, Index cols) {
  h5::Shape s;
  const std::string name = p.name(key);
  auto v = h5::read_integer(f, loc, p.node, name, cols == 0 ? 1 : 2, s, name);
  if (Index(s.rows()) != rows || (cols != 0 && Index(s.cols()) != cols))
    throw ValueError(f.path + ": '" + name + "' is " + std::to_string(s.rows()) + "x" +
                     std::to_string(s.cols()) + ", expected " + std::to_string(rows) + "x" +
                     std::to_string(cols == 0 ? 1 : cols));
  return v;
}

inline Index checked_size(const h5::File& f, const MetadataPlace& p, const std::string& key,
                          std::int64_t v, std::int64_t most) {
  if (v < 0 || v > most)
    throw ValueError(f.path + ": '" + p.name(key) + "' is " + std::to_string(v) +
                     " (allowed 0.." + std::to_string(most) + ")");
  return Index(v);
}

}  // namespace detail

inline bool has_body(hid_t loc, const MetadataPlace& p) {
  const std::string name = p.name("body/K");
  if (p.node == h5::Node::dataset) return h5::exists(loc, name);
  const htri_t r = H5Aexists(loc, name.c_str());
  if (r < 0) H5Eclear2(H5E_DEFAULT);
  return r > 0;
}

inline void write_body(const h5::File& f, hid_t loc, const MetadataPlace& p,
                       const env::Morphology& b) {
  using detail::put_int;
  h5::write_text(f, loc, p.node, p.name("body/name"), b.name);
  std::string names;
  for (const auto& n : b.joint_names)
    if (n.find('\n') != std::string::npos)
      throw ValueError(f.path + ": joint name '" + printable(n) + "' contains a newline");
  for (std::size_t k = 0; k < b.joint_names.size(); ++k) names += (k ? "\n" : "") + b.joint_names[k];
  h5::write_text(f, loc, p.node, p.name("body/joint_names"), names);
  put_int(f, loc, p, "body/K", b.joints);
  put_int(f, loc, p, "body/n", b.obs_per_joint);
  put_int(f, loc, p, "body/m", b.act_per_joint);
  put_int(f, loc, p, "body/x", b.extero);
  auto mask = [&](const char* key, const RowMatrix<bool>& m) {
    std::vector<std::int64_t> v(std::size_t(m.size()));
    for (Index i = 0; i < m.size(); ++i) v[std::size_t(i)] = m.data()[i] ? 1 : 0;
    h5::write_integer(f, loc, p.node, p.name(key), {hsize_t(m.rows()), hsize_t(m.cols())}, v.data());
  };
  mask("body/obs_mask", b.obs_mask);
  mask("body/act_mask", b.act_mask);
  std::vector<std::int64_t> parent(b.parent.begin(), b.parent.end());
  h5::write_integer(f, loc, p.node, p.name("body/parent"), {hsize_t(parent.size())}, parent.data());
  std::vector<std::int64_t> fo, fa;
  for (const auto& e : b.flat_obs)
    fo.insert(fo.end(), {e.source == env::FlatObsEntry::Source::joint ? 0 : 1, e.joint, e.feature});
  for (const auto& [j, s] : b.flat_action) fa.insert(fa.end(), {j, s});
  h5::write_integer(f, loc, p.node, p.name("body/flat_obs"), {hsize_t(b.flat_obs.size()), 3}, fo.data());
  h5::write_integer(f, loc, p.node, p.name("body/flat_action"), {hsize_t(b.flat_action.size()), 2},
                    fa.data());
  h5::write_real(f, loc, p.node, p.name("body/action_low"), H5T_IEEE_F64LE,
                 {hsize_t(b.action_low.size())}, b.action_low.data());
  h5::write_real(f, loc, p.node, p.name("body/action_high"), H5T_IEEE_F64LE,
                 {hsize_t(b.action_high.size())}, b.action_high.data());
}

// Reads and validates the body; every key is checked for kind, rank and shape.
inline env::Morphology read_body(const h5::File& f, hid_t loc, const MetadataPlace& p) {
  using namespace detail;
  env::Morphology b;
  constexpr std::int64_t most = 1 << 20;
  b.name = h5::read_text(f, loc, p.node, p.name("body/name"), p.name("body/name"));
  b.joints = checked_size(f, p, "body/K", get_int(f, loc, p, "body/K"), most);
  b.obs_per_joint = checked_size(f, p, "body/n", get_int(f, loc, p, "body/n"), most);
  b.act_per_joint = checked_size(f, p, "body/m", get_int(f, loc, p, "body/m"), most);
  b.extero = checked_size(f, p, "body/x", get_int(f, loc, p, "body/x"), most);
  const Index K = b.joints;
  auto mask = [&](const char* key, Index cols, RowMatrix<bool>& m) {
    auto v = get_ints(f, loc, p, key, K, cols);
    m.resize(K, cols);
    for (Index i = 0; i < m.size(); ++i) {
      if (v[std::size_t(i)] != 0 && v[std::size_t(i)] != 1)
        throw ValueError(f.path + ": '" + p.name(key) + "' entry " + std::to_string(i) + " is " +
                         std::to_string(v[std::size_t(i)]) + " (must be 0 or 1)");
      m.data()[i] = v[std::size_t(i)] == 1;
    }
  };
  mask("body/obs_mask", b.obs_per_joint, b.obs_mask);
  mask("body/act_mask", b.act_per_joint, b.act_mask);
  for (auto v : get_ints(f, loc, p, "body/parent", K, 0)) b.parent.push_back(Index(v));
  const std::string names =
      h5::read_text(f, loc, p.node, p.name("body/joint_names"), p.name("body/joint_names"));
  for (std::size_t start = 0;;) {
    const std::size_t end = names.find('\n', start);
    b.joint_names.push_back(names.substr(start, end - start));
    if (end == std::string::npos) break;
    start = end + 1;
  }
  h5::Shape s;
  const auto fo_name = p.name("body/flat_obs");
  auto fo = h5::read_integer(f, loc, p.node, fo_name, 2, s, fo_name);
  if (s.cols() != 3) throw ValueError(f.path + ": '" + fo_name + "' must have 3 columns");
  for (hsize_t i = 0; i < s.rows(); ++i) {
    const auto src = fo[3 * i];
    if (src != 0 && src != 1)
      throw ValueError(f.path + ": '" + fo_name + "' row " + std::to_string(i) + " has source " +
                       std::to_string(src) + " (0 joint, 1 extero)");
    b.flat_obs.push_back({src == 0 ? env::FlatObsEntry::Source::joint : env::FlatObsEntry::Source::extero,
                          Index(fo[3 * i + 1]), Index(fo[3 * i + 2])});
  }
  const auto fa_name = p.name("body/flat_action");
  auto fa = h5::read_integer(f, loc, p.node, fa_name, 2, s, fa_name);
  if (s.cols() != 2) throw ValueError(f.path + ": '" + fa_name + "' must have 2 columns");
  for (hsize_t i = 0; i < s.rows(); ++i) b.flat_action.emplace_back(Index(fa[2 * i]), Index(fa[2 * i + 1]));
  auto bound = [&](const char* key, Eigen::VectorXd& out) {
    const auto name = p.name(key);
    auto v = h5::read_real<double>(f, loc, p.node, name, 1, s, name);
    out = Eigen::Map<Eigen::VectorXd>(v.data(), Index(v.size()));
  };
  bound("body/action_low", b.action_low);
  bound("body/action_high", b.action_high);
  try {
    b.validate();
  } catch (const ValueError& e) {
    throw ValueError(f.path + ": the body in '" + p.name("body") + "' is inconsistent: " + e.what());
  }
  return b;
}

inline void write_statistics(const h5::File& f, hid_t loc, const MetadataPlace& p,
                             const Statistics& s) {
  using detail::put_double;
  h5::write_real(f, loc, p.node, p.name("statistics/obs_mean"), H5T_IEEE_F64LE,
                 {hsize_t(s.obs_mean.size())}, s.obs_mean.data());
  h5::write_real(f, loc, p.node, p.name("statistics/obs_std"), H5T_IEEE_F64LE,
                 {hsize_t(s.obs_std.size())}, s.obs_std.data());
  detail::put_int(f, loc, p, "statistics/episodes", s.episodes);
  put_double(f, loc, p, "statistics/reward_mean", s.reward_mean);
  put_double(f, loc, p, "statistics/reward_std", s.reward_std);
  put_double(f, loc, p, "statistics/return_mean", s.return_mean);
  put_double(f, loc, p, "statistics/return_std", s.return_std);
  put_double(f, loc, p, "statistics/length_mean", s.length_mean);
  put_double(f, loc, p, "statistics/length_std", s.length_std);
}

// infos/nq and infos/nv beside the physics states the data carry (none when they carry none).
inline void write_infos_sizes(const h5::File& f, hid_t loc, const MetadataPlace& p, const Dataset& d) {
  if (d.qpos.rows() > 0) detail::put_int(f, loc, p, "infos/nq", d.qpos.cols());
  if (d.qvel.rows() > 0) detail::put_int(f, loc, p, "infos/nv", d.qvel.cols());
}

// The widths of the states read against infos/nq and infos/nv, where the file has them (D4RL's
// own files do not: their widths are taken as they are).
inline void check_infos_sizes(const h5::File& f, hid_t loc, const MetadataPlace& p, const Dataset& d) {
  for (auto [size_key, key, m] : {std::tuple{"infos/nq", "infos/qpos", &d.qpos},
                                  std::tuple{"infos/nv", "infos/qvel", &d.qvel}}) {
    const std::string name = p.name(size_key);
    bool has = false;
    if (p.node == h5::Node::dataset) {
      has = h5::exists(loc, name);
    } else {
      const htri_t r = H5Aexists(loc, name.c_str());
      if (r < 0) h5::fail(f.path, "cannot look up '" + name + "'");
      has = r > 0;
    }
    if (!has) continue;
    const std::int64_t want = detail::get_int(f, loc, p, size_key);
    if (m->rows() == 0)
      throw ValueError(f.path + ": '" + name + "' is " + std::to_string(want) + " but the file has no '" + key +
                       "' (the physics states are missing)");
    if (m->cols() != want)
      throw ValueError(f.path + ": '" + key + "' has " + std::to_string(m->cols()) + " columns, '" + name +
                       "' says " + std::to_string(want));
  }
}

// The body for reading a file: the file's own, or the caller's when the file has none (a plain
// D4RL or Minari file). Both given must agree.
inline env::Morphology resolve_body(const h5::File& f, hid_t loc, const MetadataPlace& p,
                                    const env::Morphology* given) {
  if (!has_body(loc, p)) {
    if (!given)
      throw ValueError(f.path + ": the file has no body ('" + p.name("body/K") +
                       "' is missing); give the body it was recorded on");
    given->validate();
    return *given;
  }
  env::Morphology b = read_body(f, loc, p);
  if (given && !env::same_morphology(b, *given))
    throw ValueError(f.path + ": the file's body '" + b.name + "' differs from the given body '" +
                     given->name + "'");
  return b;
}

}  // namespace odm::data
