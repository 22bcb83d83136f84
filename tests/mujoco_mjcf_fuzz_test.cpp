// Seeded fuzzing of the MJCF load path: thousands of mutations of a Unimal body (through the
// MetaMorph rewrite, mjcf_text.hpp) and of a Gymnasium body (straight to MuJoCo), each of which
// must either load or be refused with odm's exception (ValueError, or SimulatorError from
// MuJoCo's error handler), never crash, hang or throw anything else. A loaded model is also
// made into an environment, reset and stepped now and then. A failure names the seed, so
// `--gtest_filter` plus that seed reproduces it.
#include <gtest/gtest.h>

#include <filesystem>
#include <random>
#include <string>
#include <vector>

#include "odm_mujoco/bodies.hpp"
#include "odm_mujoco/unimal.hpp"

namespace {

using namespace odm::mujoco;
namespace fs = std::filesystem;

// A small Unimal body in the Unimal-100 files' layout (size, option/flag, default geom, contact
// exclude, sensors), written here so the test runs without the data set.
const char* kUnimal = R"(<mujoco model="unimal">
  <compiler angle="degree"/>
  <size njmax="2000" nconmax="500"/>
  <option timestep=".005"><flag filterparent="disable"/></option>
  <default>
    <motor ctrlrange="-1 1" ctrllimited="true"/>
    <default class="normal_joint">
      <joint type="hinge" damping="1" stiffness="1" armature="1" limited="true" range="-120 120"/>
    </default>
    <geom type="capsule" condim="3" friction="0.7 0.1 0.1"/>
  </default>
  <worldbody>
    <light diffuse="1 1 1" directional="true" pos="0 0 1"/>
    <body name="torso/0" pos="0 0 0.75">
      <joint name="root" type="free" limited="false" damping="0" armature="0" stiffness="0"/>
      <site name="root" type="box" size="0.05"/>
      <geom name="torso/0" type="sphere" size="0.1" density="1000"/>
      <camera name="side" pos="0 -7 2" xyaxes="1 0 0 0 1 2" mode="trackcom"/>
      <body name="limb/0" pos="0.1 0 0">
        <joint name="limby/0" class="normal_joint" range="-30 0" pos="-0.05 0 0" axis="0 1 0"/>
        <geom name="limb/0" fromto="0 0 0 0.25 0 0" size="0.05" density="900"/>
        <body name="limb/1" pos="0.25 0 0">
          <joint name="limbx/1" class="normal_joint" range="-30 60" axis="1 0 0"/>
          <joint name="limby/1" class="normal_joint" range="-60 30" axis="0 1 0"/>
          <geom name="limb/1" fromto="0 0 0 0 0 -0.45" size="0.05" density="900"/>
        </body>
      </body>
      <body name="limb/2" pos="-0.1 0 0">
        <joint name="limby/2" class="normal_joint" range="0 30" pos="0.05 0 0" axis="0 1 0"/>
        <geom name="limb/2" fromto="0 0 0 -0.25 0 -0.25" size="0.05" density="900"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor joint="limby/0" gear="300" name="limby/0"/>
    <motor joint="limbx/1" gear="150" name="limbx/1"/>
    <motor joint="limby/1" gear="200" name="limby/1"/>
    <motor joint="limby/2" gear="250" name="limby/2"/>
  </actuator>
  <sensor>
    <accelerometer name="torso_accel" site="root"/>
    <gyro name="torso_gyro" site="root"/>
  </sensor>
  <contact><exclude name="limb/0:limb/2" body1="limb/0" body2="limb/2"/></contact>
</mujoco>)";

// Fragments a hostile file might hold.
const std::vector<std::string>& hostile() {
  static const std::vector<std::string> h = {"<",
                                             ">",
                                             "/>",
                                             "\"",
                                             "'",
                                             "=",
                                             "<!--",
                                             "-->",
                                             "<![CDATA[",
                                             "<?",
                                             "</body>",
                                             "<body>",
                                             "</mujoco>",
                                             "<worldbody>",
                                             "&amp;",
                                             "&#0;",
                                             std::string(1, '\0'),
                                             "\xff\xfe",
                                             "njmax=\"99999999999999999999999\"",
                                             "nconmax=\"-5\"",
                                             "nstack=\"2000000000\"",
                                             "timestep=\"-1\"",
                                             "timestep=\"1e999\"",
                                             "timestep=\"nan\"",
                                             "pos=\"0 0\"",
                                             "pos=\"1e308 1e308 1e308\"",
                                             "size=\"-1\"",
                                             "range=\"1 -1\"",
                                             "gear=\"1e300\"",
                                             std::string(3000, '9'),
                                             std::string(200, '<'),
                                             "<size njmax=\"100000000\"/>",
                                             "<option timestep=\"0\"/>",
                                             "<flag filterparent=\"maybe\"/>",
                                             "name=\"torso/0\"",
                                             "<geom type=\"mesh\" mesh=\"none\"/>",
                                             "<include file=\"/etc/passwd\"/>",
                                             "\n",
                                             " "};
  return h;
}

std::string mutate(std::string x, std::mt19937_64& rng) {
  auto pick = [&](std::size_t n) { return n ? std::size_t(rng() % n) : 0; };
  const int edits = 1 + int(rng() % 2);
  for (int e = 0; e < edits; ++e) {
    const std::size_t at = pick(x.size() + 1);
    switch (rng() % 7) {
      case 0:  // one byte changed
        if (!x.empty()) x[pick(x.size())] = char(rng() % 256);
        break;
      case 1:  // a range deleted
        x.erase(at, 1 + pick(64));
        break;
      case 2: {  // a range duplicated
        const std::size_t from = pick(x.size() + 1);
        x.insert(at, x.substr(from, 1 + pick(128)));
        break;
      }
      case 3:  // a hostile fragment inserted
        x.insert(at, hostile()[pick(hostile().size())]);
        break;
      case 4: {  // a number replaced
        const std::size_t d = x.find_first_of("0123456789", at);
        if (d == std::string::npos) break;
        const std::size_t end = x.find_first_not_of("0123456789.e-", d);
        static const char* numbers[] = {"-1",     "0",          "1e999",
                                        "-1e999", "nan",        "inf",
                                        "1e-320", "2147483648", "99999999999999999999",
                                        "-0",     "0x10",       ""};
        x.replace(d, (end == std::string::npos ? x.size() : end) - d, numbers[pick(12)]);
        break;
      }
      case 5:  // truncated
        x.resize(at);
        break;
      default: {  // an attribute value emptied
        const std::size_t q = x.find('"', at);
        const std::size_t q2 = q == std::string::npos ? q : x.find('"', q + 1);
        if (q2 != std::string::npos) x.erase(q + 1, q2 - q - 1);
      }
    }
  }
  return x;
}

enum class Outcome { loaded, refused };

// Under the sanitizers a load runs some 10 times slower (docs/design/0047): the first quarter of
// the seeds there, every seed in the release suite.
#ifdef ODM_SANITIZED
constexpr int kMutations = 750;
#else
constexpr int kMutations = 3000;
#endif

// Loads `xml` (as a Unimal body or as a Gymnasium body for `task`); sometimes also builds the
// environment and steps it. Anything other than success or odm's exceptions fails the test.
template <class Load>
Outcome try_load(const std::string& xml, bool simulate, Load&& load, std::uint64_t seed) {
  try {
    MujocoEnv env = load(xml);
    if (simulate) {
      env.reset(seed);
      std::vector<double> a(std::size_t(env.model()->nu), 0.5);
      env.step(a);
    }
    return Outcome::loaded;
  } catch (const odm::ValueError&) {
  } catch (const SimulatorError&) {
  } catch (const std::exception& e) {
    ADD_FAILURE() << "seed " << seed << ": not odm's exception: " << typeid(e).name() << ": "
                  << e.what();
  }
  return Outcome::refused;
}

void fuzz(const std::string& base, int n, std::uint64_t first_seed,
          const std::function<MujocoEnv(const std::string&)>& load, const char* what) {
  int loaded = 0;
  ASSERT_EQ(try_load(base, true, load, 0), Outcome::loaded) << "the unmutated " << what;
  for (int i = 0; i < n; ++i) {
    const std::uint64_t seed = first_seed + std::uint64_t(i);
    std::mt19937_64 rng(seed);
    const std::string x = mutate(base, rng);
    loaded += try_load(x, i % 8 == 0, load, seed) == Outcome::loaded;
  }
  // Both outcomes happen: the mutations neither all break the file nor all miss it.
  EXPECT_GT(loaded, n / 20) << what;
  EXPECT_LT(loaded, n - n / 20) << what;
  std::printf("%s: %d of %d mutations loaded, the rest refused by name\n", what, loaded, n);
}

TEST(MjcfFuzz, UnimalMutationsLoadOrAreRefused) {
  fuzz(
      kUnimal, kMutations, 1000000,
      [](const std::string& x) {
        ModelPtr m = load_unimal_model_from_string(x, "fuzz-unimal.xml");
        return MujocoEnv(m, std::make_unique<UnimalTask>("fuzz"));
      },
      "unimal");
}

TEST(MjcfFuzz, GymBodyMutationsLoadOrAreRefused) {
  const std::string hopper = read_text_file(gym_body_file("hopper"));
  fuzz(
      hopper, kMutations, 2000000,
      [](const std::string& x) {
        return MujocoEnv(load_model_from_string(x, "fuzz-hopper.xml"), make_gym_task("hopper"));
      },
      "hopper");
}

}  // namespace
