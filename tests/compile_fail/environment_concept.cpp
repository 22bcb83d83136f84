// Each ODM_CASE must fail to compile with the message its CTest entry expects: a type that misses
// part of the Environment concept is told which part, in one readable line.
#include <cstdint>
#include <span>

#include "odm/env/planar_reacher.hpp"
#include "odm/env/time_limit.hpp"
#include "odm/env/vector_env.hpp"

using namespace odm::env;

struct NoStep {  // has morphology() and reset(), lacks step()
  Morphology m;
  Observation o;
  const Morphology& morphology() const { return m; }
  const Observation& reset(std::uint64_t) { return o; }
};
struct NoMorphology {
  Observation o;
  Step s;
  const Observation& reset(std::uint64_t) { return o; }
  const Step& step(std::span<const double>) { return s; }
};

int main() {
#if ODM_CASE == 1
  static_assert(check_environment<NoStep>());
#elif ODM_CASE == 2
  static_assert(check_environment<NoMorphology>());
#elif ODM_CASE == 3
  TimeLimit<NoStep> env(NoStep{}, 10);  // a wrapper over an incomplete type
  (void)env;
#elif ODM_CASE == 4
  VectorEnv<NoStep>* v = nullptr;  // the vector environment's constraint
  (void)v;
#else
  static_assert(check_environment<PlanarReacher>());  // the control case compiles
  TimeLimit<PlanarReacher> env(PlanarReacher{}, 10);
  VectorEnv<TimeLimit<PlanarReacher>>* v = nullptr;
  (void)env, (void)v;
#endif
}
