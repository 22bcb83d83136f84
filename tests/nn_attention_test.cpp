// Attention, embeddings and transformer blocks: gradient checks in double (causal and padding
// masks included), a naive reference, and the two invariances masks promise: padded keys do not
// touch valid outputs or their gradients, and a causal layer's earlier outputs ignore later tokens.
#include <cmath>

#include "odm/nn/attention.hpp"
#include "odm/nn/embedding.hpp"
#include "odm/nn/transformer.hpp"
#include "support/module_slots.hpp"
#include "support/test_support.hpp"

namespace odm::nn {
namespace {
using ad::Graph;
using ad::Var;
using Eigen::MatrixXd;
using V = std::vector<Var<double>>;
using BoolRows = Eigen::Array<bool, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;


// Attention written the obvious way, one (sequence, head, query) at a time.
MatrixXd naive_attention(const MatrixXd& q, const MatrixXd& k, const MatrixXd& v, Index batch,
                         Index heads, bool causal, const BoolRows* keep) {
  const Index tq = q.rows() / batch, tk = k.rows() / batch, d = q.cols() / heads;
  MatrixXd out = MatrixXd::Zero(q.rows(), q.cols());
  for (Index b = 0; b < batch; ++b)
    for (Index h = 0; h < heads; ++h)
      for (Index i = 0; i < tq; ++i) {
        std::vector<double> w(std::size_t(tk), 0.0);
        double mx = -INFINITY;
        for (Index j = 0; j < tk; ++j) {
          const bool visible = (!causal || j <= i + tk - tq) && (!keep || (*keep)(b, j));
          if (!visible) continue;
          w[std::size_t(j)] = q.row(b * tq + i).segment(h * d, d).dot(k.row(b * tk + j).segment(h * d, d)) /
                              std::sqrt(double(d));
          mx = std::max(mx, w[std::size_t(j)]);
        }
        if (mx == -INFINITY) continue;
        double z = 0;
        for (Index j = 0; j < tk; ++j) {
          const bool visible = (!causal || j <= i + tk - tq) && (!keep || (*keep)(b, j));
          w[std::size_t(j)] = visible ? std::exp(w[std::size_t(j)] - mx) : 0.0;
          z += w[std::size_t(j)];
        }
        for (Index j = 0; j < tk; ++j)
          out.row(b * tq + i).segment(h * d, d) += w[std::size_t(j)] / z * v.row(b * tk + j).segment(h * d, d);
      }
  return out;
}

BoolRows padding(Index batch, Index len, std::vector<Index> valid) {
  BoolRows m(batch, len);
  for (Index b = 0; b < batch; ++b)
    for (Index j = 0; j < len; ++j) m(b, j) = j < valid[std::size_t(b)];
  return m;
}

TEST(AttentionOp, MatchesNaiveReference) {
  const Index batch = 3, heads = 2, tq = 4, tk = 5, width = 6;
  const MatrixXd q = test::random_matrix(batch * tq, width, 1);
  const MatrixXd k = test::random_matrix(batch * tk, width, 2);
  const MatrixXd v = test::random_matrix(batch * tk, width, 3);
  const BoolRows keep = padding(batch, tk, {5, 2, 0});  // the last sequence has no valid key
  for (bool causal : {false, true})
    for (bool masked : {false, true}) {
      Graph<double> g;
      auto Q = g.input(q.rows(), q.cols()), K = g.input(k.rows(), k.cols()),
           Vv = g.input(v.rows(), v.cols());
      auto m = g.mask(batch, tk);
      m.assign(keep);
      const ad::AttentionShape shape{batch, heads, causal};
      auto out = masked ? g.let(ad::attention(Q, K, Vv, shape, m)) : g.let(ad::attention(Q, K, Vv, shape));
      Q.assign(q), K.assign(k), Vv.assign(v);
      g.forward();
      const MatrixXd expect = naive_attention(q, k, v, batch, heads, causal, masked ? &keep : nullptr);
      EXPECT_LT((out.value() - expect).cwiseAbs().maxCoeff(), 1e-12) << causal << masked;
    }
}

TEST(AttentionOp, GradientsWithCausalAndPaddingMasks) {
  const Index batch = 2, heads = 2, t = 4, width = 4;
  const BoolRows keep = padding(batch, t, {4, 3});
  for (bool causal : {false, true})
    for (bool masked : {false, true}) {
      const auto build = [&](Graph<double>& g, const V& x) {
        const ad::AttentionShape shape{batch, heads, causal};
        if (!masked) return g.let(ad::attention(x[0], x[1], x[2], shape));
        auto m = g.mask(batch, t);
        m.assign(keep);
        return g.let(ad::attention(x[0], x[1], x[2], shape, m));
      };
      ODM_EXPECT_GRADIENTS(build, (std::vector{ad::input("q", test::random_matrix(batch * t, width, 4)),
                                               ad::input("k", test::random_matrix(batch * t, width, 5)),
                                               ad::input("v", test::random_matrix(batch * t, width, 6))}));
    }
}

TEST(AttentionOp, GradientsOfCrossAttentionAndSharedOperands) {
  // Cross attention: 3 queries over 5 keys per sequence, causal with the offset.
  ODM_EXPECT_GRADIENTS(
      ([](Graph<double>& g, const V& x) {
        return g.let(ad::attention(x[0], x[1], x[2], ad::AttentionShape{2, 3, true}));
      }),
      (std::vector{ad::input("q", test::random_matrix(6, 6, 7)), ad::input("k", test::random_matrix(10, 6, 8)),
                   ad::input("v", test::random_matrix(10, 6, 9))}));
  // q = k = v = x: the three adjoints land in one slot.
  ODM_EXPECT_GRADIENTS(([](Graph<double>& g, const V& x) {
                         return g.let(ad::attention(x[0], x[0], x[0], ad::AttentionShape{2, 2, false}));
                       }),
                       (std::vector{ad::input("x", test::random_matrix(6, 4, 10))}));
  // Lazy operands are materialised first.
  ODM_EXPECT_GRADIENTS(([](Graph<double>& g, const V& x) {
                         return g.let(ad::attention(x[0] * 2.0, x[1] + x[1], ad::relu(x[1]),
                                                    ad::AttentionShape{1, 1, true}));
                       }),
                       (std::vector{ad::input("a", test::random_matrix(3, 2, 11)),
                                    ad::input("b", test::away_from(test::random_matrix(3, 2, 12), {0.0}))}));
}

TEST(AttentionOp, AllMaskedQueryGivesZeroOutputAndNoGradient) {
  Graph<double> g;
  auto x = g.input(3, 2, ad::GradMode::accumulate);
  auto m = g.mask(1, 3);
  m.assign(BoolRows::Constant(1, 3, false));
  auto y = g.let(ad::attention(x, x, x, ad::AttentionShape{1, 1, false}, m));
  auto loss = g.let(ad::sum(y));
  x.assign(test::random_matrix(3, 2, 13));
  g.forward();
  g.backward(loss);
  EXPECT_EQ(y.value(), MatrixXd::Zero(3, 2));
  EXPECT_EQ(x.grad(), MatrixXd::Zero(3, 2));
  EXPECT_TRUE(y.value().allFinite());
}

TEST(AttentionOp, BadShapesAreNamed) {
  Graph<double> g;
  auto q = g.input(6, 4), k = g.input(6, 4), v6 = g.input(6, 6), odd = g.input(5, 4);
  auto m = g.mask(2, 4);
  const auto message = [](auto&& f) {
    try {
      f();
    } catch (const ShapeError& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_NE(message([&] { (void)g.let(ad::attention(q, k, v6, ad::AttentionShape{2, 2})); })
                .find("same width"), std::string::npos);
  EXPECT_NE(message([&] { (void)g.let(ad::attention(q, k, k, ad::AttentionShape{2, 3})); })
                .find("not divisible by 3 heads"), std::string::npos);
  EXPECT_NE(message([&] { (void)g.let(ad::attention(q, odd, odd, ad::AttentionShape{2, 2})); })
                .find("multiples of the batch"), std::string::npos);
  EXPECT_NE(message([&] { (void)g.let(ad::attention(q, k, k, ad::AttentionShape{2, 2}, m)); })
                .find("batch x k_len"), std::string::npos);
}

// With kernel threads, sequences are split across threads (and the products inside them run
// serially on each): output and gradients must equal the one-thread ones bit for bit.
TEST(AttentionOp, ThreadedSequencesEqualOneThread) {
  const Index batch = 64, t = 20, width = 128;
  const BoolRows keep = BoolRows::Constant(batch, t, true);
  auto run = [&](int threads) {
    kernels::set_num_threads(threads);
    Graph<double> g;
    auto q = g.input(batch * t, width, ad::GradMode::accumulate);
    auto k = g.input(batch * t, width, ad::GradMode::accumulate);
    auto m = g.mask(batch, t);
    m.assign(keep);
    auto y = g.let(ad::attention(q, k, k, ad::AttentionShape{batch, 2, true}, m));
    q.assign(test::random_matrix(batch * t, width, 40));
    k.assign(test::random_matrix(batch * t, width, 41));
    q.grad().setZero(), k.grad().setZero();
    g.forward();
    g.backward(y, test::random_matrix(batch * t, width, 42));
    return std::vector<MatrixXd>{y.value(), q.grad(), k.grad()};
  };
  const auto one = run(1), two = run(2);
  kernels::set_num_threads(1);
  for (std::size_t i = 0; i < one.size(); ++i) EXPECT_TRUE(one[i] == two[i]) << i;
}

TEST(MultiHeadAttentionLayer, GradientsSelfAndCross) {
  std::mt19937_64 rng(14);
  MultiHeadAttention<double, 2> mha(4);
  mha.reset(rng);
  const BoolRows keep = padding(2, 3, {3, 2});
  ODM_EXPECT_GRADIENTS(
      ([&](Graph<double>& g, const V& x) {
        AttentionContext ctx{2, false, g.mask(2, 3)};
        ctx.key_mask->assign(keep);
        return g.let(mha(x[0], ctx));
      }),
      (std::vector{ad::input("x", test::random_matrix(6, 4, 15))}));
  const auto r = ad::check_gradients(
      [&](Graph<double>& g, const V& x) { return g.let(mha(x[0], x[1], AttentionContext{2, false, {}})); },
      {ad::input("x", test::random_matrix(4, 4, 16)), ad::input("memory", test::random_matrix(6, 4, 17))},
      test::module_slots(mha));
  EXPECT_TRUE(r.ok) << r.message;
  std::vector<std::string> names;
  for (auto& p : parameters<double>(mha)) names.push_back(p.name);
  EXPECT_EQ(names, (std::vector<std::string>{"q.weight", "q.bias", "k.weight", "k.bias", "v.weight",
                                             "v.bias", "o.weight", "o.bias"}));
  EXPECT_THROW((MultiHeadAttention<double, 3>(4)), ShapeError);
}

TEST(TransformerBlockLayer, GradientsOfEveryParameter) {
  for (Activation act : {Activation::relu, Activation::tanh}) {
    std::mt19937_64 rng(18);
    TransformerBlock<double, 2> block(4, BlockOptions{6, false, act});
    block.reset(rng);
    for (auto& p : parameters<double>(block))  // non-trivial LayerNorm gains and biases
      if (p.name.find("ln") == 0)
        p.slot->value[0] += 0.3, p.slot->value[p.size() - 1] -= 0.2;
    const BoolRows keep = padding(2, 3, {3, 2});
    const auto r = ad::check_gradients(
        [&](Graph<double>& g, const V& x) {
          AttentionContext ctx{2, true, g.mask(2, 3)};
          ctx.key_mask->assign(keep);
          return block(g, x[0], ctx);
        },
        {ad::input("x", test::random_matrix(6, 4, 19))}, test::module_slots(block));
    EXPECT_TRUE(r.ok) << r.message;
  }
}

TEST(TransformerBlockLayer, CrossAttentionBlockGradients) {
  std::mt19937_64 rng(20);
  TransformerBlock<double, 2> block(4, BlockOptions{8, true});
  block.reset(rng);
  const auto r = ad::check_gradients(
      [&](Graph<double>& g, const V& x) {
        const AttentionContext cross{2, false, {}};
        return block(g, x[0], AttentionContext{2, true, {}}, x[1], &cross);
      },
      {ad::input("x", test::random_matrix(6, 4, 21)), ad::input("memory", test::random_matrix(4, 4, 22))},
      test::module_slots(block));
  EXPECT_TRUE(r.ok) << r.message;
  Graph<double> g;
  EXPECT_THROW((void)block(g, g.input(6, 4), AttentionContext{2}), UsageError);  // memory missing
}

TEST(TransformerStackLayer, NamesAndGradients) {
  std::mt19937_64 rng(23);
  TransformerStack<double, 2> stack(2, 4, BlockOptions{8});
  stack.reset(rng);
  std::vector<std::string> names;
  for (auto& p : parameters<double>(stack)) names.push_back(p.name);
  ASSERT_EQ(names.size(), 2u * 16u + 2u);
  EXPECT_EQ(names[2], "blocks.0.attn.q.weight");
  EXPECT_EQ(names[16], "blocks.1.ln1.weight");
  EXPECT_EQ(names.back(), "ln_f.bias");
  const auto r = ad::check_gradients(
      [&](Graph<double>& g, const V& x) { return stack(g, x[0], AttentionContext{3, true, {}}); },
      {ad::input("x", test::random_matrix(6, 4, 24))}, test::module_slots(stack));
  EXPECT_TRUE(r.ok) << r.message;
}

// Runs a masked encoder stack; returns output and input gradient for the seed.
struct RunResult {
  MatrixXd out, dx;
  std::vector<MatrixXd> dparams;
};
template <class Stack>
RunResult run_stack(Stack& stack, const MatrixXd& x, const BoolRows& keep, bool causal, const MatrixXd& seed) {
  Graph<double> g;
  auto in = g.input(x.rows(), x.cols(), ad::GradMode::accumulate);
  AttentionContext ctx{keep.rows(), causal, g.mask(keep.rows(), keep.cols())};
  ctx.key_mask->assign(keep);
  auto out = stack(g, in, ctx);
  in.assign(x);
  g.forward();
  in.grad().setZero();
  g.backward(out, seed);
  RunResult r{out.value(), in.grad(), {}};
  for (auto& p : parameters<double>(stack))
    r.dparams.push_back(Eigen::Map<MatrixXd>(p.slot->grad, p.slot->rows, p.slot->cols));
  return r;
}

TEST(TransformerStackLayer, PaddedKeysDoNotAffectValidOutputsOrGradients) {
  std::mt19937_64 rng(25);
  TransformerStack<double, 2> stack(2, 4, BlockOptions{8});
  stack.reset(rng);
  const Index batch = 2, t = 4;
  const BoolRows keep = padding(batch, t, {4, 2});
  MatrixXd x = test::random_matrix(batch * t, 4, 26);
  MatrixXd seed = test::random_matrix(batch * t, 4, 27);
  seed.middleRows(6, 2).setZero();  // the loss ignores padded rows, as a masked loss does
  const RunResult a = run_stack(stack, x, keep, false, seed);
  x.middleRows(6, 2) = test::random_matrix(2, 4, 28, -50, 50);  // garbage in the padding
  const RunResult b = run_stack(stack, x, keep, false, seed);
  EXPECT_LT((a.out.topRows(6) - b.out.topRows(6)).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_LT((a.dx.topRows(6) - b.dx.topRows(6)).cwiseAbs().maxCoeff(), 1e-12);
  for (std::size_t i = 0; i < a.dparams.size(); ++i)
    EXPECT_LT((a.dparams[i] - b.dparams[i]).cwiseAbs().maxCoeff(), 1e-10) << i;
  EXPECT_GT((a.out.bottomRows(2) - b.out.bottomRows(2)).cwiseAbs().maxCoeff(), 1e-3);  // it did change
}

TEST(TransformerStackLayer, CausalOutputsIgnoreLaterTokens) {
  std::mt19937_64 rng(29);
  TransformerStack<double, 2> stack(2, 4, BlockOptions{8});
  stack.reset(rng);
  const BoolRows keep = BoolRows::Constant(1, 5, true);
  MatrixXd x = test::random_matrix(5, 4, 30);
  const MatrixXd seed = test::random_matrix(5, 4, 31);
  const RunResult a = run_stack(stack, x, keep, true, seed);
  x.row(3) += test::random_matrix(1, 4, 32);
  const RunResult b = run_stack(stack, x, keep, true, seed);
  EXPECT_LT((a.out.topRows(3) - b.out.topRows(3)).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_GT((a.out.bottomRows(2) - b.out.bottomRows(2)).cwiseAbs().maxCoeff(), 1e-6);
}

// Acting reads only each sequence's last output: last_positions must give the full stack's rows
// there, causal with leading padded keys (an episode younger than the window) as the time model
// runs it, and its own gradients must check.
TEST(TransformerStackLayer, LastPositionsEqualTheFullOutputsLastRows) {
  std::mt19937_64 rng(33);
  TransformerStack<double, 2> stack(3, 4, BlockOptions{8});
  stack.reset(rng);
  const Index batch = 3, t = 5;
  BoolRows keep = BoolRows::Constant(batch, t, true);
  keep(1, 0) = keep(1, 1) = false;  // sequence 1 starts two positions late
  const MatrixXd x = test::random_matrix(batch * t, 4, 34);
  Graph<double> g;
  auto in = g.input(x.rows(), x.cols());
  AttentionContext ctx{batch, true, g.mask(batch, t)};
  ctx.key_mask->assign(keep);
  auto full = stack(g, in, ctx);
  auto last = stack.last_positions(g, in, ctx);
  in.assign(x);
  g.forward();
  ASSERT_EQ(last.rows(), batch);
  for (Index b = 0; b < batch; ++b)
    EXPECT_LT((last.value().row(b) - full.value().row(b * t + t - 1)).cwiseAbs().maxCoeff(), 1e-12) << b;
  const auto r = ad::check_gradients(
      [&](Graph<double>& h, const V& v) {
        AttentionContext c{batch, true, h.mask(batch, t)};
        c.key_mask->assign(keep);
        return stack.last_positions(h, v[0], c);
      },
      {ad::input("x", x)}, test::module_slots(stack));
  EXPECT_TRUE(r.ok) << r.message;
  EXPECT_THROW(stack.last_positions(g, in, AttentionContext{4, true, {}}), ShapeError);  // 15 rows, 4 sequences
}

TEST(EmbeddingLayer, LookupGradientAndBadIndex) {
  std::mt19937_64 rng(33);
  Embedding<double> emb(5, 3);
  emb.reset(rng);
  const auto r = ad::check_gradients(
      [&](Graph<double>& g, const V&) {
        auto idx = g.indices(4);
        idx.assign(Eigen::Vector4d(4, 0, 4, 2));
        return g.let(emb(idx) * 1.0);
      },
      {}, test::module_slots(emb));
  EXPECT_TRUE(r.ok) << r.message;
  Graph<double> g;
  auto idx = g.indices(2);
  (void)g.let(emb(idx));
  idx.assign(Eigen::Vector2d(1, 5));
  EXPECT_THROW(g.forward(), ValueError);
  EXPECT_THROW((Embedding<double>(0, 3)), ShapeError);
}

}  // namespace
}  // namespace odm::nn
