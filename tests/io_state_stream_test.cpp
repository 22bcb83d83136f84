// StateWriter/StateReader (odm/io/state_stream.hpp): exact round trips, and a clear ValueError for
// every way a stream can be wrong: another field, another kind, another count, truncation at any
// byte, bad hex, bytes left over.
#include <gtest/gtest.h>

#include "support/error_of.hpp"

#include <cmath>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "odm/io/state_stream.hpp"

namespace odm::io {
namespace {

StateWriter sample() {
  StateWriter w;
  std::mt19937_64 rng(7);
  rng.discard(5);
  w.u64("count", 0xfedcba9876543210ULL);
  w.f64("nan", std::numeric_limits<double>::quiet_NaN());
  w.f64("tiny", 5e-324);
  w.f64s("xs", std::vector<double>{1.0, -0.0, 1e300, -std::numeric_limits<double>::infinity()});
  w.bytes("text", std::string("a\0b", 3));
  w.engine("rng", rng);
  return w;
}

TEST(StateStream, RoundTripIsExact) {
  const StateWriter w = sample();
  for (bool via_text : {false, true}) {
    StateReader r = via_text ? StateReader::from_text(w.text(), "test") : StateReader(w.data(), "test");
    EXPECT_EQ(r.u64("count"), 0xfedcba9876543210ULL);
    EXPECT_TRUE(std::isnan(r.f64("nan")));
    EXPECT_EQ(r.f64("tiny"), 5e-324);
    std::vector<double> xs(4);
    r.f64s("xs", xs);
    EXPECT_EQ(xs[0], 1.0);
    EXPECT_TRUE(std::signbit(xs[1]));
    EXPECT_EQ(xs[2], 1e300);
    EXPECT_EQ(xs[3], -std::numeric_limits<double>::infinity());
    EXPECT_EQ(r.bytes("text"), std::string("a\0b", 3));
    std::mt19937_64 rng, want(7);
    want.discard(5);
    r.engine("rng", rng);
    EXPECT_EQ(rng, want);
    EXPECT_NO_THROW(r.finish());
  }
}

TEST(StateStream, WrongFieldKindOrCountIsNamed) {
  const StateWriter w = sample();
  EXPECT_EQ(test::error_of<ValueError>([&] { StateReader(w.data(), "ckpt").u64("steps"); }),
            "ckpt: expected field 'steps', found 'count'");
  EXPECT_EQ(test::error_of<ValueError>([&] { StateReader(w.data(), "ckpt").f64("count"); }),
            "ckpt: field 'count' has the wrong kind");
  EXPECT_EQ(test::error_of<ValueError>([&] {
              StateReader r(w.data(), "ckpt");
              r.u64("count"), r.f64("nan"), r.f64("tiny");
              std::vector<double> three(3);
              r.f64s("xs", three);
            }),
            "ckpt: field 'xs' holds 4 numbers, this run needs 3");
  const std::string rest = test::error_of<ValueError>([&] {
    StateReader r(w.data(), "ckpt");
    r.u64("count");
    r.finish();
  });
  EXPECT_EQ(rest.substr(rest.find(" bytes left")),
            " bytes left after the last field (written by a different run layout?)");
}

TEST(StateStream, CountsOutsideTheirRangeAreNamed) {
  StateWriter w;
  w.u64("steps", 1000);
  w.u64("huge", ~std::uint64_t(0));
  StateReader r(w.data(), "ckpt");
  EXPECT_EQ(test::error_of<ValueError>([&] { r.count("steps", 999); }), "ckpt: field 'steps' is 1000, outside [0, 999]");
  StateReader ok(w.data(), "ckpt");
  EXPECT_EQ(ok.count("steps", 1000), 1000);
  EXPECT_EQ(test::error_of<ValueError>([&] { ok.count("huge", std::int64_t(1) << 62); }),
            "ckpt: field 'huge' is 18446744073709551615, outside [0, 4611686018427387904]");
}

// Every prefix of a valid stream is refused with a message, never read past its end.
TEST(StateStream, EveryTruncationIsRefused) {
  const std::string full = sample().data();
  for (std::size_t n = 0; n < full.size(); ++n) {
    StateReader r(full.substr(0, n), "cut");
    const std::string e = test::error_of<ValueError>([&] {
      r.u64("count"), r.f64("nan"), r.f64("tiny");
      std::vector<double> xs(4);
      r.f64s("xs", xs);
      r.bytes("text");
      std::mt19937_64 rng;
      r.engine("rng", rng);
      r.finish();
    });
    EXPECT_NE(e, test::kNoError) << "prefix of " << n << " bytes";
    EXPECT_EQ(e.substr(0, 5), "cut: ") << e;
  }
}

TEST(StateStream, BadHexIsRefused) {
  EXPECT_EQ(test::error_of<ValueError>([] { StateReader::from_text("abc", "meta"); }), "meta: hex text of odd length 3");
  EXPECT_EQ(test::error_of<ValueError>([] { StateReader::from_text("00zz", "meta"); }), "meta: not hex at character 2");
}

TEST(StateStream, EngineFieldMustHoldAnEngine) {
  StateWriter w;
  w.engine("rng", std::mt19937_64(5));
  // Keep one word of the 313: the field says so consistently, but it is no engine state.
  std::string data = w.data();
  const std::size_t count_at = 8 + 3 + 1;  // name length, "rng", kind
  data[count_at] = 1;
  for (int i = 1; i < 8; ++i) data[count_at + std::size_t(i)] = 0;
  data.resize(count_at + 8 + 8);
  StateReader r(data, "ckpt");
  std::mt19937_64 rng(3), before(3);
  EXPECT_EQ(test::error_of<ValueError>([&] { r.engine("rng", rng); }), "ckpt: field 'rng' is not an engine state");
  EXPECT_EQ(rng, before);  // untouched
  StateWriter text;
  text.bytes("rng", "313 words");
  EXPECT_EQ(test::error_of<ValueError>([&] { StateReader(text.data(), "ckpt").engine("rng", rng); }),
            "ckpt: field 'rng' has the wrong kind");
}

TEST(StateStream, EngineIsCompact) {
  StateWriter w;
  w.engine("rng", std::mt19937_64(1));
  EXPECT_LT(w.data().size(), 313 * 8 + 32);
}

}  // namespace
}  // namespace odm::io
