// fit_function: the smallest real training run of odm's autodiff.
//
// An MLP with LayerNorm (2 -> 128 -> 128 -> 1, ReLU) learns f(x, y) = sin(3x) cos(2y) + x y / 2
// on [-1, 1]^2 from 8192 samples with AdamW, and is scored on 2048 held-out points. It prints
// progress while it trains and the held-out loss curve at the end, and writes the curve to
// <out>/loss.csv and <out>/loss.svg.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <random>
#include <vector>

#include "../common/cli.hpp"
#include "odm/ad.hpp"
#include "odm/io/progress.hpp"
#include "odm/io/svg_plot.hpp"
#include "odm/nn/mlp.hpp"
#include "odm/optim/adam.hpp"

namespace {

using odm::Index;
using Mat = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

float target(float x, float y) { return std::sin(3 * x) * std::cos(2 * y) + 0.5f * x * y; }

void make_data(Index n, std::mt19937_64& rng, Mat& xy, Mat& f) {
  std::uniform_real_distribution<float> u(-1, 1);
  xy.resize(n, 2);
  f.resize(n, 1);
  for (Index i = 0; i < n; ++i) {
    xy(i, 0) = u(rng);
    xy(i, 1) = u(rng);
    f(i, 0) = target(xy(i, 0), xy(i, 1));
  }
}

// One terminal line of the curve: log-scaled bars from high to low.
std::string sparkline(const std::vector<double>& v) {
  static const char* bars[] = {"\u2581", "\u2582", "\u2583", "\u2584", "\u2585", "\u2586", "\u2587", "\u2588"};
  if (v.empty()) return {};
  double lo = 1e300, hi = -1e300;
  for (double x : v) lo = std::min(lo, std::log10(x)), hi = std::max(hi, std::log10(x));
  std::string s;
  const std::size_t stride = std::max<std::size_t>(1, v.size() / 60);
  for (std::size_t i = 0; i < v.size(); i += stride) {
    const double t = hi > lo ? (std::log10(v[i]) - lo) / (hi - lo) : 0.0;
    s += bars[std::clamp(int(t * 7.999), 0, 7)];
  }
  return s;
}

int run(int argc, char** argv) {
  odm::examples::Cli cli(argc, argv, "fit_function: an MLP with LayerNorm fits sin(3x)cos(2y) + xy/2");
  const long steps = cli.integer("steps", 3000, 1, 10'000'000);
  const long batch = cli.integer("batch", 256, 1, 1 << 20);
  const long hidden = cli.integer("hidden", 128, 1, 1 << 14);
  const double lr = cli.real("lr", 3e-3, 0, 1);
  const long seed = cli.integer("seed", 1, 0, 1L << 40);
  const long eval_every = cli.integer("eval-every", 50, 1, 1 << 30);
  const std::string out_dir = cli.text("out", "out/fit_function");
  if (!cli.finish()) return 0;

  std::mt19937_64 rng(static_cast<unsigned long>(seed));
  Mat train_x, train_f, test_x, test_f;
  make_data(8192, rng, train_x, train_f);
  make_data(2048, rng, test_x, test_f);

  odm::nn::Mlp<float> model({2, hidden, hidden, 1});
  model.reset(rng);
  auto params = odm::nn::parameters<float>(model);
  odm::optim::AdamW<float> adam(params, {.lr = lr, .weight_decay = 1e-4});

  // Two graphs over the same parameters: training batches and the held-out set.
  odm::ad::Graph<float> train;
  auto x = train.input(batch, 2, odm::ad::GradMode::none, "x");
  auto y = train.input(batch, 1, odm::ad::GradMode::none, "y");
  auto loss = train.let(odm::ad::mse(model(train, x), y), "loss");
  odm::ad::Graph<float> eval;
  auto ex = eval.input(test_x.rows(), 2);
  auto ey = eval.input(test_x.rows(), 1);
  auto eval_loss = eval.let(odm::ad::mse(model(eval, ex), ey));
  ex.assign(test_x);
  ey.assign(test_f);

  const double variance = (test_f.array() - test_f.mean()).square().mean();
  std::printf("fit_function: %zu parameters, batch %ld, %ld steps, AdamW lr %g (cosine)\n",
              [&] { std::size_t n = 0; for (auto& p : params) n += p.size(); return n; }(), batch,
              steps, lr);
  std::printf("held-out variance of f (the MSE of predicting its mean): %.4f\n", variance);

  std::vector<double> curve_step, curve_test;
  eval.forward();  // the untrained network's loss starts the curve
  curve_step.push_back(0);
  curve_test.push_back(eval_loss.value()(0, 0));
  std::uniform_int_distribution<Index> pick(0, train_x.rows() - 1);
  odm::io::Progress progress(steps, "train");
  double train_avg = 0;
  for (long step = 0; step < steps; ++step) {
    auto xv = x.value();
    auto yv = y.value();
    for (Index i = 0; i < batch; ++i) {
      const Index r = pick(rng);
      xv.row(i) = train_x.row(r);
      yv(i, 0) = train_f(r, 0);
    }
    train.forward();
    train.backward(loss);
    adam.set_lr(lr * 0.5 * (1 + std::cos(M_PI * double(step) / double(steps))));
    adam.step();
    const double l = loss.value()(0, 0);
    if (!std::isfinite(l)) {
      std::fprintf(stderr, "training diverged at step %ld (loss %g)\n", step, l);
      return 1;
    }
    train_avg = step == 0 ? l : 0.98 * train_avg + 0.02 * l;
    if ((step + 1) % eval_every == 0 || step + 1 == steps) {
      eval.forward();
      curve_step.push_back(double(step + 1));
      curve_test.push_back(eval_loss.value()(0, 0));
    }
    progress.update(step + 1, {{"train_mse", train_avg}, {"test_mse", curve_test.back()}});
  }

  const double final_mse = curve_test.back();
  std::printf("\nheld-out MSE by step (log scale, %zu points): %s\n", curve_test.size(),
              sparkline(curve_test).c_str());
  for (std::size_t i = 0; i < curve_test.size(); i += std::max<std::size_t>(1, curve_test.size() / 8))
    std::printf("  step %6.0f  test MSE %.6f\n", curve_step[i], curve_test[i]);
  std::printf("  step %6.0f  test MSE %.6f\n", curve_step.back(), final_mse);
  std::printf("result: held-out MSE %.6f = %.2f%% of the variance (R^2 %.4f) after %ld steps, "
              "%.1f s\n",
              final_mse, 100 * final_mse / variance, 1 - final_mse / variance, steps,
              progress.elapsed_seconds());

  std::filesystem::create_directories(out_dir);
  std::ofstream csv(out_dir + "/loss.csv");
  csv << "step,test_mse\n";
  for (std::size_t i = 0; i < curve_test.size(); ++i) csv << curve_step[i] << "," << curve_test[i] << "\n";
  odm::io::SvgPlot plot("fit_function: held-out MSE of an MLP with LayerNorm", "step", "MSE");
  plot.log_y = true;
  plot.add("held-out MSE", curve_step, curve_test);
  plot.add("variance of f", {curve_step.front(), curve_step.back()}, {variance, variance});
  plot.save(out_dir + "/loss.svg");
  std::printf("wrote %s/loss.csv and %s/loss.svg\n", out_dir.c_str(), out_dir.c_str());
  return final_mse < variance ? 0 : 1;
}

}  // namespace

int main(int argc, char** argv) {
  try {
    return run(argc, argv);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "fit_function: %s\n", e.what());
    return 2;
  }
}
