// D4RL's file layout (odm::hdf5): one HDF5 file of flat columns, as d4rl.get_dataset() reads.
//
//   observations (N x n_s), actions (N x n_a), rewards (N), next_observations (N x n_s)  float32
//   terminals (N), timeouts (N)                                            bool (h5py's int8 enum)
//   infos/qpos (N x nq), infos/qvel (N x nv)                               float32, optional
//   metadata/odm/...  the body, pioneer and statistics (body_metadata.hpp), nq and nv  the body, pioneer and statistics (body_metadata.hpp)
//
// The reader takes observations, actions, rewards, terminals and timeouts as required keys and
// next_observations and infos/* as optional; floats of any width, flags as bool or integer 0/1.
// A file without metadata/odm/body (a real D4RL file, or one written by h5py) needs the body as
// an argument. Every problem is a ValueError naming the file, the key and the row.
#pragma once

#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <string>

#include "odm/data/body_metadata.hpp"
#include "odm/data/dataset.hpp"
#include "odm/data/hdf5_file.hpp"

namespace odm::data {

inline const MetadataPlace d4rl_metadata{h5::Node::dataset, "metadata/odm/", '/'};

namespace detail {

// Writes to a temporary beside the target and renames it: a file is whole or absent.
template <class Fill>
void write_hdf5_atomically(const std::string& path, Fill&& fill) {
  const std::string tmp = path + ".tmp." + std::to_string(::getpid());
  try {
    {
      h5::File f = h5::File::create(tmp);
      fill(f);
      if (H5Fflush(f.id.get(), H5F_SCOPE_GLOBAL) < 0) h5::fail(path, "cannot flush the file");
    }
    std::error_code ec;
    std::filesystem::rename(tmp, path, ec);
    if (ec) throw IoError(path + ": cannot rename the finished file into place: " + ec.message());
  } catch (...) {
    std::error_code ec;
    std::filesystem::remove(tmp, ec);
    throw;
  }
}

inline void write_matrix(const h5::File& f, hid_t loc, const std::string& name,
                         const RowMatrix<float>& m) {
  h5::write_real(f, loc, h5::Node::dataset, name, H5T_IEEE_F32LE,
                 {hsize_t(m.rows()), hsize_t(m.cols())}, m.data());
}

inline RowMatrix<float> read_matrix(const h5::File& f, hid_t loc, const std::string& name,
                                    const std::string& key) {
  h5::Shape s;
  auto v = h5::read_real<float>(f, loc, h5::Node::dataset, name, 2, s, key);
  RowMatrix<float> m(Index(s.rows()), Index(s.cols()));
  std::copy(v.begin(), v.end(), m.data());
  return m;
}

inline void check_rows(const h5::File& f, const std::string& key, Index got, Index want,
                       const std::string& other) {
  if (got != want)
    throw ValueError(f.path + ": '" + key + "' has " + std::to_string(got) + " rows, '" + other +
                     "' has " + std::to_string(want) + " (lengths must match)");
}

}  // namespace detail

inline void write_d4rl(const std::string& path, const Dataset& d) {
  d.validate(path);
  detail::write_hdf5_atomically(path, [&](const h5::File& f) {
    const hid_t root = f.id.get();
    detail::write_matrix(f, root, "observations", d.observations);
    detail::write_matrix(f, root, "actions", d.actions);
    h5::write_real(f, root, h5::Node::dataset, "rewards", H5T_IEEE_F32LE,
                   {hsize_t(d.rewards.size())}, d.rewards.data());
    h5::write_flags(f, root, h5::Node::dataset, "terminals", d.terminals);
    h5::write_flags(f, root, h5::Node::dataset, "timeouts", d.timeouts);
    if (d.next_observations.rows() > 0)
      detail::write_matrix(f, root, "next_observations", d.next_observations);
    if (d.qpos.rows() > 0) detail::write_matrix(f, root, "infos/qpos", d.qpos);
    if (d.qvel.rows() > 0) detail::write_matrix(f, root, "infos/qvel", d.qvel);
    const MetadataPlace& p = d4rl_metadata;
    h5::write_text(f, root, p.node, p.name("format"), "odm dataset 1, D4RL layout");
    h5::write_text(f, root, p.node, p.name("pioneer"), d.pioneer);
    write_body(f, root, p, d.body);
    write_infos_sizes(f, root, p, d);
    write_statistics(f, root, p, compute_statistics(d.observations, d.rewards, d.episode_starts()));
  });
}

// body: required when the file carries none; when both exist they must agree.
inline Dataset read_d4rl(const std::string& path, const env::Morphology* body = nullptr) {
  h5::File f = h5::File::open(path);
  const hid_t root = f.id.get();
  Dataset d;
  const MetadataPlace& p = d4rl_metadata;
  d.body = resolve_body(f, root, p, body);
  if (h5::exists(root, p.name("pioneer")))
    d.pioneer = h5::read_text(f, root, p.node, p.name("pioneer"), p.name("pioneer"));
  d.observations = detail::read_matrix(f, root, "observations", "observations");
  const Index n = d.observations.rows();
  d.actions = detail::read_matrix(f, root, "actions", "actions");
  detail::check_rows(f, "actions", d.actions.rows(), n, "observations");
  h5::Shape s;
  auto r = h5::read_real<float>(f, root, h5::Node::dataset, "rewards", 1, s, "rewards");
  detail::check_rows(f, "rewards", Index(r.size()), n, "observations");
  d.rewards = Eigen::Map<Eigen::VectorXf>(r.data(), Index(r.size()));
  d.terminals = h5::read_flags(f, root, h5::Node::dataset, "terminals", s, "terminals");
  detail::check_rows(f, "terminals", Index(d.terminals.size()), n, "observations");
  d.timeouts = h5::read_flags(f, root, h5::Node::dataset, "timeouts", s, "timeouts");
  detail::check_rows(f, "timeouts", Index(d.timeouts.size()), n, "observations");
  if (h5::exists(root, "next_observations")) {
    d.next_observations = detail::read_matrix(f, root, "next_observations", "next_observations");
    detail::check_rows(f, "next_observations", d.next_observations.rows(), n, "observations");
  }
  for (const char* key : {"infos/qpos", "infos/qvel"})
    if (h5::exists(root, key)) {
      auto m = detail::read_matrix(f, root, key, key);
      detail::check_rows(f, key, m.rows(), n, "observations");
      (std::string(key) == "infos/qpos" ? d.qpos : d.qvel) = std::move(m);
    }
  check_infos_sizes(f, root, p, d);
  d.finish(path);
  if (h5::exists(root, p.name("statistics/episodes"))) {
    const auto want = detail::get_int(f, root, p, "statistics/episodes");
    if (want != d.statistics.episodes)
      throw ValueError(path + ": '" + p.name("statistics/episodes") + "' says " +
                       std::to_string(want) + " episodes, but terminals and timeouts end " +
                       std::to_string(d.statistics.episodes) +
                       " (episode boundaries do not add up)");
  }
  return d;
}

}  // namespace odm::data
