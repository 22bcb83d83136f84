// Each ODM_CASE must fail to compile with the message its CTest entry expects: shapes fixed at
// compile time are checked at compile time.
#include "odm/ad.hpp"

using namespace odm::ad;

int main() {
  Graph<float> g;
  auto a = g.input<Dynamic, 8>(4, 8);
  auto b = g.input<Dynamic, 7>(4, 7);
  Param<float, 8, 8> w(8, 8);
  (void)a, (void)b, (void)w;
#if ODM_CASE == 1
  auto c = g.let(a + b);  // elementwise operands of 8 and 7 columns
#elif ODM_CASE == 2
  auto c = g.let(matmul(b, w));  // inner dimensions 7 and 8
#elif ODM_CASE == 3
  auto c = g.let(matmul(a, Param<float>(8, 8)));  // a temporary parameter
#elif ODM_CASE == 4
  Param<float, 1, 7> gain(1, 7), bias(1, 7);
  auto c = g.let(layer_norm(a, gain, bias));  // gain narrower than the rows
#else
  auto c = g.let(a + a);  // the control case compiles
#endif
  (void)c;
}
