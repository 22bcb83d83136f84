// Minari's file layout (odm::hdf5): main_data.hdf5 with one group per episode, as Minari's
// HDF5 storage writes it.
//
//   episode_<i>/  attributes id, total_steps (int64)
//     observations (T + 1) x n_s  float64: the reset observation, then one after each step
//     actions T x n_a float32, rewards T float64, terminations T and truncations T bool
//     infos/qpos, infos/qvel  optional, T rows
//   root attributes "odm.*": the body, pioneer and statistics (body_metadata.hpp)
//
// Minari counts every root group as an episode, so odm's metadata are attributes. In a Dataset,
// episode i's rows are its T steps; next_observations comes from observations[1..T]. An episode
// that ends with neither flag set becomes a timeout on its last row, except the last episode,
// which stays open (as a D4RL file's last one). Reading checks that the groups are episode_0 ..
// episode_{E-1}, that the lengths agree with each other and total_steps, and that no episode
// ends (terminates or truncates) before its last step.
#pragma once

#include <string>
#include <tuple>

#include "odm/data/body_metadata.hpp"
#include "odm/data/d4rl_file.hpp"
#include "odm/data/dataset.hpp"
#include "odm/data/hdf5_file.hpp"

namespace odm::data {

inline const MetadataPlace minari_metadata{h5::Node::attribute, "odm.", '.'};

inline void write_minari(const std::string& path, const Dataset& d) {
  d.validate(path);
  if (d.steps() > 0 && d.next_observations.rows() == 0)
    throw ValueError(path + ": Minari's layout needs each episode's final observation: the "
                     "dataset has no next_observations");
  const auto starts = d.episode_starts();
  detail::write_hdf5_atomically(path, [&](const h5::File& f) {
    const hid_t root = f.id.get();
    for (std::size_t e = 0; e + 1 < starts.size(); ++e) {
      const Index a = starts[e], T = starts[e + 1] - a;
      const std::string name = "episode_" + std::to_string(e);
      h5::Handle g = h5::create_group(f, root, name);
      const std::int64_t id = std::int64_t(e), total = T;
      h5::write_integer(f, g.get(), h5::Node::attribute, "id", {}, &id);
      h5::write_integer(f, g.get(), h5::Node::attribute, "total_steps", {}, &total);
      RowMatrix<double> obs(T + 1, d.observations.cols());
      obs.topRows(T) = d.observations.middleRows(a, T).cast<double>();
      obs.row(T) = d.next_observations.row(a + T - 1).cast<double>();
      h5::write_real(f, g.get(), h5::Node::dataset, "observations", H5T_IEEE_F64LE,
                     {hsize_t(T + 1), hsize_t(obs.cols())}, obs.data());
      RowMatrix<float> act = d.actions.middleRows(a, T);
      detail::write_matrix(f, g.get(), "actions", act);
      Eigen::VectorXd rew = d.rewards.segment(a, T).cast<double>();
      h5::write_real(f, g.get(), h5::Node::dataset, "rewards", H5T_IEEE_F64LE, {hsize_t(T)},
                     rew.data());
      std::vector<std::uint8_t> term(d.terminals.begin() + a, d.terminals.begin() + a + T);
      std::vector<std::uint8_t> trunc(d.timeouts.begin() + a, d.timeouts.begin() + a + T);
      h5::write_flags(f, g.get(), h5::Node::dataset, "terminations", term);
      h5::write_flags(f, g.get(), h5::Node::dataset, "truncations", trunc);
      if (d.qpos.rows() > 0)
        detail::write_matrix(f, g.get(), "infos/qpos", RowMatrix<float>(d.qpos.middleRows(a, T)));
      if (d.qvel.rows() > 0)
        detail::write_matrix(f, g.get(), "infos/qvel", RowMatrix<float>(d.qvel.middleRows(a, T)));
    }
    const MetadataPlace& p = minari_metadata;
    h5::write_text(f, root, p.node, p.name("format"), "odm dataset 1, Minari layout");
    h5::write_text(f, root, p.node, p.name("pioneer"), d.pioneer);
    write_body(f, root, p, d.body);
    write_infos_sizes(f, root, p, d);
    write_statistics(f, root, p, compute_statistics(d.observations, d.rewards, starts));
  });
}

inline Dataset read_minari(const std::string& path, const env::Morphology* body = nullptr) {
  h5::File f = h5::File::open(path);
  const hid_t root = f.id.get();
  const MetadataPlace& p = minari_metadata;
  Dataset d;
  d.body = resolve_body(f, root, p, body);
  const htri_t has_pioneer = H5Aexists(root, p.name("pioneer").c_str());
  if (has_pioneer < 0) h5::fail(path, "cannot look up '" + p.name("pioneer") + "'");
  if (has_pioneer > 0) d.pioneer = h5::read_text(f, root, p.node, p.name("pioneer"), p.name("pioneer"));
  H5G_info_t info;
  if (H5Gget_info(root, &info) < 0) h5::fail(path, "cannot list the root group");
  const auto episodes = Index(info.nlinks);
  if (hsize_t(episodes) > f.size) h5::fail(path, "the root group claims more entries than fit");
  // First pass: the lengths, so the columns are sized once.
  std::vector<Index> lengths;
  bool has_qpos = false, has_qvel = false;
  for (Index e = 0; e < episodes; ++e) {
    const std::string name = "episode_" + std::to_string(e);
    h5::Handle g = h5::open_group(f, root, name, name + " (the file has " +
                                                     std::to_string(episodes) + " root entries)");
    h5::Shape s;
    const std::string key = name + "/rewards";
    const auto T = Index(h5::read_real<double>(f, g.get(), h5::Node::dataset, "rewards", 1, s, key).size());
    const htri_t has_total = H5Aexists(g.get(), "total_steps");
    if (has_total < 0) h5::fail(path, "cannot look up '" + name + "/total_steps'");
    if (has_total > 0) {
      const auto total = h5::read_integer(f, g.get(), h5::Node::attribute, "total_steps", 0, s,
                                          name + " attribute total_steps")[0];
      if (total != T)
        throw ValueError(path + ": '" + name + "' attribute total_steps is " +
                         std::to_string(total) + " but '" + key + "' has " + std::to_string(T) +
                         " rows (episode boundaries do not add up)");
    }
    if (e == 0) has_qpos = h5::exists(g.get(), "infos/qpos"), has_qvel = h5::exists(g.get(), "infos/qvel");
    if (T == 0)
      throw ValueError(path + ": '" + key + "' is empty (an episode needs at least one step)");
    lengths.push_back(T);
  }
  Index n = 0;
  for (Index T : lengths) n += T;
  const Index ns = d.body.flat_obs_size(), na = d.body.flat_action_size();
  d.resize(n);
  Index row = 0;
  for (Index e = 0; e < episodes; ++e) {
    const std::string name = "episode_" + std::to_string(e);
    h5::Handle g = h5::open_group(f, root, name, name);
    const hid_t gl = g.get();
    const Index T = lengths[std::size_t(e)];
    h5::Shape s;
    auto width = [&](const std::string& key, hsize_t got, Index want, const char* what) {
      if (Index(got) != want)
        throw ValueError(path + ": '" + key + "' has " + std::to_string(got) + " columns, body '" +
                         d.body.name + "' has " + what + " = " + std::to_string(want));
    };
    const std::string okey = name + "/observations";
    auto obs = h5::read_real<float>(f, gl, h5::Node::dataset, "observations", 2, s, okey);
    if (Index(s.rows()) != T + 1)
      throw ValueError(path + ": '" + okey + "' has " + std::to_string(s.rows()) +
                       " rows, expected total steps + 1 = " + std::to_string(T + 1) +
                       " (the reset observation and one per step)");
    width(okey, s.cols(), ns, "n_s");
    for (Index t = 0; t < T; ++t)
      for (Index j = 0; j < ns; ++j) {
        d.observations(row + t, j) = obs[std::size_t(t * ns + j)];
        d.next_observations(row + t, j) = obs[std::size_t((t + 1) * ns + j)];
      }
    const std::string akey = name + "/actions";
    auto act = h5::read_real<float>(f, gl, h5::Node::dataset, "actions", 2, s, akey);
    detail::check_rows(f, akey, Index(s.rows()), T, name + "/rewards");
    width(akey, s.cols(), na, "n_a");
    std::copy(act.begin(), act.end(), d.actions.row(row).data());
    auto rew = h5::read_real<float>(f, gl, h5::Node::dataset, "rewards", 1, s, name + "/rewards");
    std::copy(rew.begin(), rew.end(), d.rewards.data() + row);
    for (const char* flag : {"terminations", "truncations"}) {
      const std::string key = name + "/" + flag;
      auto v = h5::read_flags(f, gl, h5::Node::dataset, flag, s, key);
      detail::check_rows(f, key, Index(v.size()), T, name + "/rewards");
      for (Index t = 0; t + 1 < T; ++t)
        if (v[std::size_t(t)])
          throw ValueError(path + ": '" + key + "' row " + std::to_string(t) +
                           " is true before the episode's last step " + std::to_string(T - 1) +
                           " (episode boundaries do not add up)");
      auto& out = std::string(flag) == "terminations" ? d.terminals : d.timeouts;
      std::copy(v.begin(), v.end(), out.begin() + row);
    }
    // An episode cut off without a flag still ends here (only the last one stays open).
    if (T > 0 && e + 1 < episodes && !d.episode_ends_at(row + T - 1))
      d.timeouts[std::size_t(row + T - 1)] = 1;
    for (auto [key, has, out] : {std::tuple{"infos/qpos", has_qpos, &d.qpos},
                                 std::tuple{"infos/qvel", has_qvel, &d.qvel}}) {
      if (!has) continue;
      auto m = detail::read_matrix(f, gl, key, name + "/" + key);
      detail::check_rows(f, name + "/" + key, m.rows(), T, name + "/rewards");
      if (e == 0) out->resize(n, m.cols());
      if (m.cols() != out->cols())
        throw ValueError(path + ": '" + name + "/" + key + "' has " + std::to_string(m.cols()) +
                         " columns, episode_0's has " + std::to_string(out->cols()));
      out->middleRows(row, T) = m;
    }
    row += T;
  }
  check_infos_sizes(f, root, p, d);
  d.finish(path);
  return d;
}

}  // namespace odm::data
