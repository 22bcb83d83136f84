// split_episodes: a dataset cut into training and held-out episodes, whole episodes only, so no
// validation window shares a step with a training window.
//
//   auto [train, held_out] = data::split_episodes(dataset, 0.05);   // the last 5% of episodes
//
// The held-out part is the dataset's last episodes (at least one, and at least one is left for
// training): collection order, so a pioneer whose skill drifted over its run is judged on its
// latest episodes rather than on a random sample of the ones it trained on. Both parts carry the
// body and the pioneer and get their own statistics; a caller that normalises the held-out part
// must give it the training part's statistics (what the model saw), as the pretrainer does.
#pragma once

#include <algorithm>
#include <cmath>
#include <string>
#include <utility>

#include "odm/data/dataset.hpp"

namespace odm::data {

namespace detail {
inline Dataset episode_rows(const Dataset& d, Index first, Index last, const std::string& where) {
  Dataset out;
  out.body = d.body;
  out.pioneer = d.pioneer;
  const Index n = last - first;
  out.observations = d.observations.middleRows(first, n);
  out.actions = d.actions.middleRows(first, n);
  if (d.next_observations.rows() != 0) out.next_observations = d.next_observations.middleRows(first, n);
  out.rewards = d.rewards.segment(first, n);
  out.terminals.assign(d.terminals.begin() + first, d.terminals.begin() + last);
  out.timeouts.assign(d.timeouts.begin() + first, d.timeouts.begin() + last);
  if (d.qpos.rows() != 0) out.qpos = d.qpos.middleRows(first, n);
  if (d.qvel.rows() != 0) out.qvel = d.qvel.middleRows(first, n);
  out.finish(where);
  return out;
}
}  // namespace detail

// fraction in (0, 1): the share of episodes held out, rounded up, at least 1. Needs >= 2 episodes.
inline std::pair<Dataset, Dataset> split_episodes(const Dataset& d, double fraction,
                                                  const std::string& where = "odm::data::split_episodes") {
  if (!(fraction > 0 && fraction < 1))
    throw ValueError(where + ": held-out fraction " + std::to_string(fraction) + ", allowed (0, 1)");
  const std::vector<Index> starts = d.episode_starts();
  const Index episodes = Index(starts.size()) - 1;
  if (episodes < 2)
    throw ValueError(where + ": " + std::to_string(episodes) + " episode" + (episodes == 1 ? "" : "s") +
                     " (" + std::to_string(d.steps()) + " steps); holding episodes out needs at least 2");
  Index held = Index(std::ceil(fraction * double(episodes)));
  held = std::clamp<Index>(held, 1, episodes - 1);
  const Index cut = starts[std::size_t(episodes - held)];
  return {detail::episode_rows(d, 0, cut, where + " (training part)"),
          detail::episode_rows(d, cut, d.steps(), where + " (held-out part)")};
}

}  // namespace odm::data
