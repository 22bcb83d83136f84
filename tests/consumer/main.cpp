// The smallest real use of odm from another project: one gradient, printed and checked.
#include <cstdio>

#include <odm/ad.hpp>

int main() {
  odm::ad::Graph<double> g;
  odm::ad::Param<double> w(1, 2);
  w.value() << 2.0, -1.0;
  auto x = g.input(1, 2);
  x.value() << 3.0, 4.0;
  auto loss = g.let(odm::ad::sum(odm::ad::square(odm::ad::mul(w, x))));
  g.forward();
  g.backward(loss);
  // d/dw sum((w x)^2) = 2 w x^2 = (36, -32)
  std::printf("loss %.1f grad %.1f %.1f\n", loss.value()(0, 0), w.grad()(0, 0), w.grad()(0, 1));
  return loss.value()(0, 0) == 52.0 && w.grad()(0, 0) == 36.0 && w.grad()(0, 1) == -32.0 ? 0 : 1;
}
