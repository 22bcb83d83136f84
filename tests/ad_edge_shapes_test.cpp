// Every op at the degenerate shapes: 1x1, and zero rows where an empty batch is legal. Each case
// is a full gradient check (so unwritten entries, lost accumulation and NaN all show).
#include "support/test_support.hpp"

namespace odm::ad {
namespace {
using test::random_matrix;
using V = std::vector<Var<double>>;

struct Case {
  const char* name;
  GraphBuilder build;
  const char* operands;  // one letter each: B batch rows x cols, R 1 x cols, W cols x cols
  bool empty_ok;         // a batch of zero rows is legal
};

std::vector<Case> cases() {
  return {
      {"add", [](Graph<double>& g, const V& v) { return g.let(v[0] + v[1]); }, "BB", true},
      {"sub", [](Graph<double>& g, const V& v) { return g.let(v[0] - v[1]); }, "BB", true},
      {"mul", [](Graph<double>& g, const V& v) { return g.let(mul(v[0], v[1])); }, "BB", true},
      {"scale_shift", [](Graph<double>& g, const V& v) { return g.let(v[0] * 3.0 - 1.0); }, "B", true},
      {"relu", [](Graph<double>& g, const V& v) { return g.let(relu(v[0] + 2.0)); }, "B", true},
      {"square", [](Graph<double>& g, const V& v) { return g.let(square(v[0])); }, "B", true},
      {"clamp", [](Graph<double>& g, const V& v) { return g.let(clamp(v[0], -5.0, 5.0)); }, "B", true},
      {"min", [](Graph<double>& g, const V& v) { return g.let(min(v[0], v[1] + 3.0)); }, "BB", true},
      {"max", [](Graph<double>& g, const V& v) { return g.let(max(v[0], v[1] + 3.0)); }, "BB", true},
      {"exp", [](Graph<double>& g, const V& v) { return g.let(exp(v[0])); }, "B", true},
      {"log", [](Graph<double>& g, const V& v) { return g.let(log(square(v[0]) + 1.0)); }, "B", true},
      {"tanh", [](Graph<double>& g, const V& v) { return g.let(tanh(v[0])); }, "B", true},
      {"sigmoid", [](Graph<double>& g, const V& v) { return g.let(sigmoid(v[0])); }, "B", true},
      {"matmul", [](Graph<double>& g, const V& v) { return g.let(matmul(v[0], transpose(v[1]))); }, "BW", true},
      {"linear", [](Graph<double>& g, const V& v) {
         return g.let(linear(v[0], v[1], v[2]));
       }, "BWR", true},
      {"broadcast_rows",
       [](Graph<double>& g, const V& v) { return g.let(v[0] + broadcast_rows(v[1], v[0].rows())); }, "BR", true},
      {"broadcast_cols",
       [](Graph<double>& g, const V& v) {
         return g.let(mul(v[0], broadcast_cols(rowwise_sum(v[1]), v[0].cols())));
       }, "BB", true},
      {"sum", [](Graph<double>& g, const V& v) { return g.let(sum(v[0])); }, "B", true},
      {"mean", [](Graph<double>& g, const V& v) { return g.let(mean(v[0])); }, "B", false},
      {"rowwise_sum", [](Graph<double>& g, const V& v) { return g.let(rowwise_sum(v[0])); }, "B", true},
      {"rowwise_mean", [](Graph<double>& g, const V& v) { return g.let(rowwise_mean(v[0])); }, "B", true},
      {"colwise_sum", [](Graph<double>& g, const V& v) { return g.let(colwise_sum(v[0])); }, "B", true},
      {"colwise_mean", [](Graph<double>& g, const V& v) { return g.let(colwise_mean(v[0])); }, "B", false},
      {"softmax", [](Graph<double>& g, const V& v) { return g.let(softmax(v[0])); }, "B", true},
      {"log_softmax", [](Graph<double>& g, const V& v) { return g.let(log_softmax(v[0])); }, "B", true},
      {"layer_norm", [](Graph<double>& g, const V& v) { return g.let(layer_norm(v[0], v[1], v[2])); }, "BRR", true},
      {"concat_rows", [](Graph<double>& g, const V& v) { return g.let(concat_rows(v[0], v[1])); }, "BB", true},
      {"concat_cols", [](Graph<double>& g, const V& v) { return g.let(concat_cols(v[0], v[1])); }, "BB", true},
      {"slice_rows",
       [](Graph<double>& g, const V& v) { return g.let(slice_rows(v[0], 0, v[0].rows())); }, "B", true},
      {"slice_cols", [](Graph<double>& g, const V& v) { return g.let(slice_cols(v[0], 0, 1)); }, "B", true},
      {"merge_split",
       [](Graph<double>& g, const V& v) { return g.let(split_rows(merge_rows(v[0], 1), 1)); }, "B", true},
      {"gather_rows",
       [](Graph<double>& g, const V& v) {
         Indices idx = g.indices(v[0].rows());
         for (Index i = 0; i < idx.size(); ++i) idx.values()(i) = i;
         return g.let(gather_rows(v[0], idx));
       }, "B", true},
      {"mse", [](Graph<double>& g, const V& v) { return g.let(mse(v[0], v[1])); }, "BB", true},
      {"masked_mse",
       [](Graph<double>& g, const V& v) {
         return g.let(masked_mse(v[0], v[1], g.mask(v[0].rows(), v[0].cols())));
       }, "BB", true},
      {"gaussian_log_prob",
       [](Graph<double>& g, const V& v) { return g.let(gaussian_log_prob(v[0], v[2], v[1])); }, "BBR", true},
      {"gaussian_entropy", [](Graph<double>& g, const V& v) { return g.let(gaussian_entropy(v[0])); }, "B", true},
      {"gaussian_kl",
       [](Graph<double>& g, const V& v) { return g.let(gaussian_kl(v[0], v[2], v[1], v[3])); }, "BBRR", true},
      {"attention",
       [](Graph<double>& g, const V& v) {
         return g.let(attention(v[0], v[1], v[1], AttentionShape{1, 1, true}));
       }, "BB", true},
  };
}

Index rows_of(char kind, Index batch, Index cols) {
  return kind == 'B' ? batch : kind == 'R' ? 1 : cols;
}

void check_case(const Case& c, Index rows, Index cols) {
  std::vector<LeafSpec> leaves;
  for (int k = 0; c.operands[k] != '\0'; ++k)
    leaves.push_back(param(std::string(c.name) + "#" + std::to_string(k),
                           random_matrix(rows_of(c.operands[k], rows, cols), cols, 100 + k, 0.2, 1.0)));
  const auto report = check_gradients(c.build, leaves);
  EXPECT_TRUE(report.ok) << c.name << " at " << rows << "x" << cols << ":\n" << report.message;
}

TEST(EdgeShapes, OneByOne) {
  for (const Case& c : cases()) check_case(c, 1, 1);
}

TEST(EdgeShapes, ZeroRowsWhereLegal) {
  for (const Case& c : cases()) {
    if (c.empty_ok) {
      check_case(c, 0, 3);
    } else {
      Graph<double> g;
      V v;
      for (int k = 0; c.operands[k] != '\0'; ++k) v.push_back(g.input(rows_of(c.operands[k], 0, 3), 3));
      EXPECT_THROW((void)c.build(g, v), ShapeError) << c.name << " accepted an empty operand";
    }
  }
}

}  // namespace
}  // namespace odm::ad
