// `odm collect` and `odm dataset`: a body's pioneer and its D4RL-style datasets (issue 14).
//
//   odm collect --body hopper [--out runs/pioneers/hopper] [--level-steps 1000000] [--minari]
//   odm collect --body hopper --resume runs/pioneers/hopper      (after a kill or Ctrl-C)
//   odm dataset info runs/pioneers/hopper/medium.hdf5 [--body hopper]
//
// collect trains a PPO pioneer with the body's settings (every `odm train` setting applies),
// keeping policy snapshots, then writes D4RL's five levels as HDF5 (docs/datasets.md, design
// 0057). Both live in collect_command.cpp, a translation unit of their own, so the trainer's
// main.cpp stays as heavy as it was; without HDF5 (odm::hdf5 not built) they say so.
#pragma once

#include <stdexcept>

namespace odm::examples {

#ifdef ODM_EXAMPLES_HDF5
int collect(int argc, char** argv);          // argv[0] is "collect"
int dataset_command(int argc, char** argv);  // argv[0] is "dataset"
#else
inline int collect(int, char**) {
  throw std::invalid_argument("this odm was built without HDF5 (odm::hdf5; Debian: libhdf5-dev), "
                              "which odm collect writes its datasets with");
}
inline int dataset_command(int, char**) {
  throw std::invalid_argument("this odm was built without HDF5 (odm::hdf5; Debian: libhdf5-dev), "
                              "which odm dataset reads files with");
}
#endif

}  // namespace odm::examples
