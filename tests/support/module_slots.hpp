// The parameter slots of a module, each named after its parameter, for the gradient checker
// (a failure then names the parameter). Shared by the nn test files.
#pragma once

#include <vector>

#include "odm/ad/slot.hpp"
#include "odm/nn/module.hpp"

namespace odm::test {
template <class Module>
std::vector<ad::Slot<double>*> module_slots(Module& m) {
  std::vector<ad::Slot<double>*> out;
  for (auto& p : nn::parameters<double>(m)) {
    p.slot->name = p.name;
    out.push_back(p.slot);
  }
  return out;
}
}  // namespace odm::test
