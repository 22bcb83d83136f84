// Curriculum: which dataset each pretraining batch comes from (the paper's Algorithm 1).
//
//   stages    one body family each (its modules train; every other family's are frozen), in the
//             paper's order by default: hopper, halfcheetah, walker2d, ant, ragdoll (the paper's
//             walker, docs/design/0072), unimal; a family the paper does not name goes after them,
//             in the order given;
//   pioneers  a stage's datasets, rotated: `rotate_every` batches from one, then the next, round
//             and round; expert first by default (expert, medium-expert, medium, medium-replay,
//             random, then any other level), or in the order given;
//   budget    per stage, in samples (windows) or epochs (an epoch: as many windows as the stage's
//             training steps, every step once as a window's last step in expectation), rounded up
//             to whole batches;
//   mixed     --no-curriculum: one stage of every dataset, each batch's dataset drawn with
//             probability proportional to its training steps (so every step is as likely as in
//             the stages), the whole budget the stages' sum.
//
// A plan is a value made from its specification alone, so a resumed run rebuilds the same plan;
// the only state a run carries is the batch index and, when mixed, the draw engine.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <random>
#include <string>
#include <vector>

#include "odm/core/eigen.hpp"
#include "odm/core/error.hpp"

namespace odm::pretrain {

// The paper's body order ("from the easiest to the most complex") and pioneer order.
inline const std::vector<std::string>& paper_body_order() {
  static const std::vector<std::string> order = {"hopper", "halfcheetah", "walker2d", "ant",
                                                 "ragdoll", "unimal"};
  return order;
}
inline const std::vector<std::string>& pioneer_level_order() {
  static const std::vector<std::string> order = {"expert", "medium-expert", "medium",
                                                 "medium-replay", "random"};
  return order;
}
inline std::size_t rank_in(const std::vector<std::string>& order, const std::string& name) {
  return std::size_t(std::find(order.begin(), order.end(), name) - order.begin());
}

enum class BudgetUnit { samples, epochs };

struct Budget {
  BudgetUnit unit = BudgetUnit::samples;
  double amount = 0;  // > 0
};

struct PioneerSpec {
  Index dataset = 0;   // index into the run's datasets
  std::string level;   // "expert", "medium", ...; free text
  Index steps = 0;     // the dataset's training steps (for epochs and the mixed draw)
};

struct StageSpec {
  std::string family;
  std::vector<PioneerSpec> pioneers;
  Budget budget;
};

struct CurriculumSpec {
  std::vector<StageSpec> stages;
  Index batch = 64;            // windows a batch
  long rotate_every = 50;      // batches from one pioneer before the next
  bool paper_order = true;     // stages sorted by paper_body_order()
  bool expert_first = true;    // pioneers sorted by pioneer_level_order()
  bool mixed = false;          // --no-curriculum
};

struct PlannedStage {
  std::string family;
  std::vector<PioneerSpec> pioneers;  // in rotation order
  long first_batch = 0, batches = 0;  // [first_batch, first_batch + batches)
  std::vector<double> cumulative;     // mixed: draw weights, cumulative
};

class Curriculum {
 public:
  explicit Curriculum(CurriculumSpec spec) : spec_(std::move(spec)) {
    const std::string op = "odm::pretrain::Curriculum";
    if (spec_.stages.empty()) throw ValueError(op + ": no stages");
    if (spec_.batch < 1) throw ValueError(op + ": batch " + std::to_string(spec_.batch) + ", allowed >= 1");
    if (spec_.rotate_every < 1)
      throw ValueError(op + ": rotate_every " + std::to_string(spec_.rotate_every) + ", allowed >= 1");
    std::vector<StageSpec> stages = spec_.stages;
    for (std::size_t i = 0; i < stages.size(); ++i) {
      const StageSpec& s = stages[i];
      if (s.family.empty()) throw ValueError(op + ": stage " + std::to_string(i) + " has no body family");
      for (std::size_t j = 0; j < i; ++j)
        if (stages[j].family == s.family)
          throw ValueError(op + ": body family '" + s.family + "' has two stages; list its pioneers in one");
      if (s.pioneers.empty()) throw ValueError(op + ": stage '" + s.family + "' has no datasets");
      if (!(s.budget.amount > 0) || !std::isfinite(s.budget.amount))
        throw ValueError(op + ": stage '" + s.family + "' budget " + std::to_string(s.budget.amount) +
                         (s.budget.unit == BudgetUnit::epochs ? " epochs" : " samples") +
                         ", allowed a finite number > 0");
      for (const auto& p : s.pioneers)
        if (p.steps < 1)
          throw ValueError(op + ": stage '" + s.family + "' dataset " + std::to_string(p.dataset) +
                           " has no training steps");
    }
    if (spec_.paper_order)
      std::stable_sort(stages.begin(), stages.end(), [](const StageSpec& a, const StageSpec& b) {
        return rank_in(paper_body_order(), a.family) < rank_in(paper_body_order(), b.family);
      });
    long first = 0;
    for (auto& s : stages) {
      if (spec_.expert_first)
        std::stable_sort(s.pioneers.begin(), s.pioneers.end(), [](const PioneerSpec& a, const PioneerSpec& b) {
          return rank_in(pioneer_level_order(), a.level) < rank_in(pioneer_level_order(), b.level);
        });
      double steps = 0;
      for (const auto& p : s.pioneers) steps += double(p.steps);
      const double samples = s.budget.unit == BudgetUnit::samples ? s.budget.amount : s.budget.amount * steps;
      const long batches = std::max(1L, long(std::ceil(samples / double(spec_.batch))));
      stages_.push_back({s.family, s.pioneers, first, batches, {}});
      first += batches;
    }
    if (spec_.mixed) {  // one stage of everything, the same total budget
      PlannedStage all{"all", {}, 0, first, {}};
      double total = 0;
      for (const auto& s : stages_)
        for (const auto& p : s.pioneers) {
          all.pioneers.push_back(p);
          total += double(p.steps);
          all.cumulative.push_back(total);
        }
      stages_ = {all};
    }
    total_batches_ = first;
  }

  const CurriculumSpec& spec() const { return spec_; }
  const std::vector<PlannedStage>& stages() const { return stages_; }
  long total_batches() const { return total_batches_; }
  bool mixed() const { return spec_.mixed; }

  // The stage batch `b` belongs to (b < total_batches()).
  Index stage_of(long b) const {
    for (std::size_t i = 0; i < stages_.size(); ++i)
      if (b < stages_[i].first_batch + stages_[i].batches) return Index(i);
    return Index(stages_.size()) - 1;
  }
  // Whether batch b is its stage's last.
  bool ends_stage(long b) const {
    const PlannedStage& s = stages_[std::size_t(stage_of(b))];
    return b == s.first_batch + s.batches - 1;
  }

  // The dataset batch b comes from. Rotation needs nothing but b; the mixed draw takes one
  // number from `rng` (the run's engine, saved with it).
  Index dataset_for(long b, std::mt19937_64& rng) const {
    const PlannedStage& s = stages_[std::size_t(stage_of(b))];
    if (spec_.mixed) {
      const double u = double(rng() >> 11) * 0x1.0p-53 * s.cumulative.back();
      const auto it = std::upper_bound(s.cumulative.begin(), s.cumulative.end(), u);
      const std::size_t i = std::min(std::size_t(it - s.cumulative.begin()), s.pioneers.size() - 1);
      return s.pioneers[i].dataset;
    }
    const long k = (b - s.first_batch) / spec_.rotate_every;
    return s.pioneers[std::size_t(k % long(s.pioneers.size()))].dataset;
  }

 private:
  CurriculumSpec spec_;
  std::vector<PlannedStage> stages_;
  long total_batches_ = 0;
};

}  // namespace odm::pretrain
