// What the PyTorch golden tests' dump programs share (tests/*_golden_dump.cpp): normal random
// matrices in float64, and Dump, which owns the tensors it names and writes them as one
// safetensors file for the Python side to compare against.
#pragma once

#include <cstdint>
#include <deque>
#include <random>
#include <string>
#include <vector>

#include "odm/io/safetensors.hpp"
#include "odm/nn/parameters.hpp"

namespace odm::test {

using DumpMatrix = RowMatrix<double>;
using DumpMask = Eigen::Array<std::uint8_t, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

inline DumpMatrix random_normal(Index r, Index c, std::mt19937_64& rng) {
  std::normal_distribution<double> n;
  DumpMatrix m(r, c);
  for (Index i = 0; i < m.size(); ++i) m.data()[i] = n(rng);
  return m;
}

// Named float64 matrices and uint8 masks; a deque, so the views' pointers stay valid as it grows.
struct Dump {
  std::deque<DumpMatrix> mats;
  std::deque<DumpMask> masks;
  std::vector<io::TensorView> views;

  const DumpMatrix& add(const std::string& name, DumpMatrix m) {
    mats.push_back(std::move(m));
    const DumpMatrix& x = mats.back();
    views.push_back({name, io::Dtype::F64, {std::uint64_t(x.rows()), std::uint64_t(x.cols())}, x.data()});
    return x;
  }
  template <class B>  // any Eigen matrix or array of bool or integers
  void add_mask(const std::string& name, const B& m) {
    masks.push_back(m.template cast<std::uint8_t>());
    const DumpMask& x = masks.back();
    views.push_back({name, io::Dtype::U8, {std::uint64_t(x.rows()), std::uint64_t(x.cols())}, x.data()});
  }
  // "grad.<name>" for every parameter of m, or of the list given.
  template <class Params>
  void add_grads(const Params& params) {
    for (auto& p : params) add("grad." + p.name, Eigen::Map<DumpMatrix>(p.slot->grad, p.slot->rows, p.slot->cols));
  }
};

}  // namespace odm::test
