// `odm generate`: new Unimal-like bodies on demand (issue 18 point 5, docs/design/0073).
//
//   odm generate --count 20 --seed 7 --out runs/bodies    (writes xml/*.xml and metadata/*.json)
//   odm train --unimal runs/bodies/xml/gen-7-0000.xml     (one of them, as any Unimal file)
//   odm train --algo metamorph --unimal runs/bodies       (all of them at once)
//
// It lives in generate_command.cpp, a translation unit of its own that includes the MuJoCo
// adapter and the generator only (no PPO or model headers), so it costs the build little.
#pragma once

#include <stdexcept>

namespace odm::examples {

#ifdef ODM_EXAMPLES_MUJOCO
int generate(int argc, char** argv);  // argv[0] is "generate"
#else
inline int generate(int, char**) {
  throw std::invalid_argument("this odm was built without MuJoCo (libmujoco-dev), which odm "
                              "generate checks its bodies with");
}
#endif

}  // namespace odm::examples
