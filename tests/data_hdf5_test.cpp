// Dataset files (odm::hdf5): D4RL's and Minari's layouts written and read back, h5py reading our
// files and writing a D4RL one we read, and each kind of bad file refused by name.
#include <gtest/gtest.h>

#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>

#include "odm/data/d4rl_file.hpp"
#include "odm/data/minari_file.hpp"
#include "support/data_fixtures.hpp"
#include "support/error_of.hpp"

namespace odm::data {
namespace {

namespace fs = std::filesystem;
using test::make_dataset;
using test::reacher_body;

fs::path temp_dir() { return fs::temp_directory_path() / ("odm_data_test_" + std::to_string(::getpid())); }

// Removes the test's files when the suite ends.
struct RemoveTempDir : ::testing::Environment {
  void TearDown() override { fs::remove_all(temp_dir()); }
};
const auto* const remove_temp_dir = ::testing::AddGlobalTestEnvironment(new RemoveTempDir);

std::string temp(const std::string& name) {
  const auto dir = temp_dir();
  fs::create_directories(dir);
  return (dir / name).string();
}

// next_observations[i] = observations[i + 1] inside episodes, as an environment gives them (and
// as Minari's layout, one observation list per episode, can hold them).
Dataset consistent(Dataset d) {
  for (Index i = 0; i + 1 < d.steps(); ++i)
    if (!d.episode_ends_at(i)) d.next_observations.row(i) = d.observations.row(i + 1);
  d.finish();
  return d;
}

void expect_same(const Dataset& a, const Dataset& b) {
  EXPECT_TRUE(env::same_morphology(a.body, b.body));
  EXPECT_EQ(a.body.name, b.body.name);
  EXPECT_EQ(a.pioneer, b.pioneer);
  EXPECT_EQ(a.observations, b.observations);
  EXPECT_EQ(a.next_observations, b.next_observations);
  EXPECT_EQ(a.actions, b.actions);
  EXPECT_EQ(a.rewards, b.rewards);
  EXPECT_EQ(a.terminals, b.terminals);
  EXPECT_EQ(a.timeouts, b.timeouts);
  EXPECT_EQ(a.qpos, b.qpos);
  EXPECT_EQ(a.qvel, b.qvel);
  EXPECT_EQ(a.statistics.episodes, b.statistics.episodes);
  EXPECT_EQ(a.statistics.obs_mean, b.statistics.obs_mean);
}

// The message of the ValueError f throws (tests/support/error_of.hpp).
template <class F>
std::string error_of(F&& f) {
  return test::error_of<ValueError>(std::forward<F>(f));
}

#define EXPECT_ERROR(call, text)                                                     \
  do {                                                                               \
    const std::string message_ = error_of([&] { (void)(call); });                    \
    EXPECT_NE(message_.find(text), std::string::npos) << "message: " << message_;    \
  } while (0)

TEST(D4rlFile, RoundTrip) {
  const Dataset d = make_dataset(reacher_body(3, true), 120, 17, 4);
  const auto path = temp("round.hdf5");
  write_d4rl(path, d);
  expect_same(d, read_d4rl(path));
  const auto body = d.body;
  expect_same(d, read_d4rl(path, &body));
  const auto other = reacher_body(2, false);
  EXPECT_ERROR(read_d4rl(path, &other), "the file's body 'planar_reacher3_passive_wrist' differs from the given body 'planar_reacher2'");
}

TEST(MinariFile, RoundTrip) {
  const Dataset d = consistent(make_dataset(reacher_body(3, true), 120, 17, 4));
  const auto path = temp("round_minari.hdf5");
  write_minari(path, d);
  expect_same(d, read_minari(path));
  // Each Minari episode keeps its final observation: without next_observations there is none.
  Dataset no_next = d;
  no_next.next_observations.resize(0, 0);
  EXPECT_ERROR(write_minari(path, no_next), "has no next_observations");
}

int run_python(const std::string& args) {
  const std::string cmd = "/usr/bin/python3 " ODM_H5PY_SCRIPT " " + args;
  const int rc = std::system(cmd.c_str());
  return WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
}

TEST(H5py, ReadsOurFilesAndTheirNumbers) {
  const Dataset d = consistent(make_dataset(reacher_body(3, true), 150, 20, 8));
  const auto d4rl = temp("ours_d4rl.hdf5"), minari = temp("ours_minari.hdf5");
  write_d4rl(d4rl, d);
  write_minari(minari, d);
  const int rc = run_python("check-d4rl " + d4rl + " 150");
  if (rc == 77) GTEST_SKIP() << "/usr/bin/python3 has no h5py (Debian: python3-h5py)";
  EXPECT_EQ(rc, 0);
  EXPECT_EQ(run_python("check-minari " + minari + " 150"), 0);
}

TEST(H5py, TheirD4rlFileReadsWithTheBodyGiven) {
  const auto path = temp("theirs.hdf5");
  const int rc = run_python("write-d4rl " + path + " 57");
  if (rc == 77) GTEST_SKIP() << "/usr/bin/python3 has no h5py (Debian: python3-h5py)";
  ASSERT_EQ(rc, 0);
  EXPECT_ERROR(read_d4rl(path), "the file has no body ('metadata/odm/body/K' is missing); give the body");
  const auto body = reacher_body(2, false);
  const Dataset d = read_d4rl(path, &body);
  ASSERT_EQ(d.steps(), 57);
  for (Index i = 0; i < 57; ++i) {
    for (Index j = 0; j < 11; ++j) {
      ASSERT_EQ(d.observations(i, j), test::cell(i, j, 1));
      ASSERT_EQ(d.next_observations(i, j), test::cell(i, j, 2));
    }
    for (Index j = 0; j < 2; ++j) ASSERT_EQ(d.actions(i, j), test::cell(i, j, 3) / 8.0f);
    ASSERT_EQ(d.rewards[i], test::cell(i, 0, 4));
    ASSERT_EQ(d.qpos(i, 3), test::cell(i, 3, 5));
    ASSERT_EQ(d.terminals[std::size_t(i)], i == 24 ? 1 : 0);
    ASSERT_EQ(d.timeouts[std::size_t(i)], i % 10 == 9 ? 1 : 0);
  }
  // Ends at 9, 19, 24 (terminal), 29, 39, 49, and rows 50..56 open: 7 episodes.
  EXPECT_EQ(d.statistics.episodes, 7);
  EXPECT_EQ(d.body.name, "planar_reacher2");
}

// Opens a valid file for writing and lets the test damage it with HDF5 calls.
template <class F>
std::string damaged(const std::string& name, bool minari, F&& change) {
  const Dataset d = consistent(make_dataset(reacher_body(3, true), 120, 17, 4));
  const auto path = temp(name);
  minari ? write_minari(path, d) : write_d4rl(path, d);
  h5::File f;
  f.path = path;
  f.id = h5::Handle(H5Fopen(path.c_str(), H5F_ACC_RDWR, H5P_DEFAULT), H5Fclose);
  EXPECT_TRUE(f.id.valid());
  change(f, f.id.get(), d);
  return path;
}

void replace_real(const h5::File& f, hid_t loc, const std::string& name, const std::vector<hsize_t>& dims,
                  const std::vector<double>& values) {
  ASSERT_GE(H5Ldelete(loc, name.c_str(), H5P_DEFAULT), 0);
  h5::write_real(f, loc, h5::Node::dataset, name, H5T_IEEE_F32LE, dims, values.data());
}

std::vector<double> as_double(const RowMatrix<float>& m) { return {m.data(), m.data() + m.size()}; }

TEST(D4rlFile, RefusesBadFilesByKeyAndRow) {
  using V = std::vector<double>;
  auto missing = damaged("missing.hdf5", false, [](auto&, hid_t root, auto&) {
    ASSERT_GE(H5Ldelete(root, "rewards", H5P_DEFAULT), 0);
  });
  EXPECT_ERROR(read_d4rl(missing), "missing.hdf5: missing dataset 'rewards'");

  auto short_rewards = damaged("short.hdf5", false, [](auto& f, hid_t root, const Dataset& d) {
    replace_real(f, root, "rewards", {119}, V(d.rewards.data(), d.rewards.data() + 119));
  });
  EXPECT_ERROR(read_d4rl(short_rewards), "'rewards' has 119 rows, 'observations' has 120 (lengths must match)");

  auto int_obs = damaged("int_obs.hdf5", false, [](auto& f, hid_t root, const Dataset& d) {
    ASSERT_GE(H5Ldelete(root, "observations", H5P_DEFAULT), 0);
    std::vector<std::int64_t> v(std::size_t(d.observations.size()), 1);
    h5::write_integer(f, root, h5::Node::dataset, "observations",
                      {hsize_t(d.steps()), hsize_t(d.observations.cols())}, v.data());
  });
  EXPECT_ERROR(read_d4rl(int_obs), "'observations' holds integer values, expected floating point");

  auto rank = damaged("rank.hdf5", false, [](auto& f, hid_t root, const Dataset& d) {
    replace_real(f, root, "rewards", {120, 1}, V(d.rewards.data(), d.rewards.data() + 120));
  });
  EXPECT_ERROR(read_d4rl(rank), "'rewards' has rank 2, expected 1");

  auto nan = damaged("nan.hdf5", false, [](auto& f, hid_t root, const Dataset& d) {
    auto v = as_double(d.observations);
    v[std::size_t(7 * d.observations.cols() + 2)] = NAN;
    replace_real(f, root, "observations", {120, hsize_t(d.observations.cols())}, v);
  });
  EXPECT_ERROR(read_d4rl(nan), "nan.hdf5: 'observations' row 7 column 2 is nan");

  auto inf = damaged("inf.hdf5", false, [](auto& f, hid_t root, const Dataset& d) {
    auto v = as_double(d.actions);
    v[std::size_t(30 * d.actions.cols())] = -INFINITY;
    replace_real(f, root, "actions", {120, hsize_t(d.actions.cols())}, v);
  });
  EXPECT_ERROR(read_d4rl(inf), "'actions' row 30 column 0 is -inf");

  auto flag = damaged("flag.hdf5", false, [](auto& f, hid_t root, auto&) {
    ASSERT_GE(H5Ldelete(root, "terminals", H5P_DEFAULT), 0);
    std::vector<std::int64_t> v(120, 0);
    v[5] = 3;
    h5::write_integer(f, root, h5::Node::dataset, "terminals", {120}, v.data());
  });
  EXPECT_ERROR(read_d4rl(flag), "'terminals' row 5 is 3 (must be 0 or 1)");

  auto float_flag = damaged("float_flag.hdf5", false, [](auto& f, hid_t root, auto&) {
    replace_real(f, root, "timeouts", {120}, V(120, 0.0));
  });
  EXPECT_ERROR(read_d4rl(float_flag), "'timeouts' holds floating point values, expected boolean or integer");

  auto bounds = damaged("bounds.hdf5", false, [](auto& f, hid_t root, const Dataset& d) {
    auto t = d.terminals;
    t[2] = 1;  // one more end than the file's statistics count
    ASSERT_GE(H5Ldelete(root, "terminals", H5P_DEFAULT), 0);
    h5::write_flags(f, root, h5::Node::dataset, "terminals", t);
  });
  EXPECT_ERROR(read_d4rl(bounds), "episode boundaries do not add up");

  // A shape no file of this size can hold is refused before anything is allocated.
  auto huge = damaged("huge.hdf5", false, [](auto& f, hid_t root, auto&) {
    ASSERT_GE(H5Ldelete(root, "actions", H5P_DEFAULT), 0);
    const hsize_t dims[2] = {hsize_t(1) << 30, 3};
    h5::Handle space(H5Screate_simple(2, dims, nullptr), H5Sclose);
    h5::Handle set(H5Dcreate2(root, "actions", H5T_IEEE_F32LE, space.get(), H5P_DEFAULT, H5P_DEFAULT,
                              H5P_DEFAULT), H5Dclose);
    ASSERT_TRUE(set.valid()) << f.path;
  });
  EXPECT_ERROR(read_d4rl(huge), "'actions' claims 3221225472 elements, more than the file's");

  auto bad_body = damaged("bad_body.hdf5", false, [](auto& f, hid_t root, auto&) {
    ASSERT_GE(H5Ldelete(root, "metadata/odm/body/parent", H5P_DEFAULT), 0);
    std::vector<std::int64_t> p{-1, 2, 1};
    h5::write_integer(f, root, h5::Node::dataset, "metadata/odm/body/parent", {3}, p.data());
  });
  EXPECT_ERROR(read_d4rl(bad_body), "the body in 'metadata/odm/body' is inconsistent");
}

// The physics states' widths are stored (infos/nq, infos/nv) and checked against the columns, in
// both layouts; a file saying it has states but holding none is refused too.
TEST(D4rlFile, RefusesPhysicsStatesOfTheWrongWidth) {
  const Dataset d = make_dataset(reacher_body(3, true), 120, 17, 4);
  const auto path = temp("infos.hdf5");
  write_d4rl(path, d);
  {
    h5::File f = h5::File::open(path);
    EXPECT_EQ(detail::get_int(f, f.id.get(), d4rl_metadata, "infos/nq"), 4);
    EXPECT_EQ(detail::get_int(f, f.id.get(), d4rl_metadata, "infos/nv"), 3);
  }
  auto narrow = damaged("narrow_qpos.hdf5", false, [](auto& f, hid_t root, const Dataset& x) {
    RowMatrix<float> q = x.qpos.leftCols(3);
    replace_real(f, root, "infos/qpos", {120, 3}, as_double(q));
  });
  EXPECT_ERROR(read_d4rl(narrow), "narrow_qpos.hdf5: 'infos/qpos' has 3 columns, 'metadata/odm/infos/nq' says 4");
  auto no_qvel = damaged("no_qvel.hdf5", false, [](auto&, hid_t root, auto&) {
    ASSERT_GE(H5Ldelete(root, "infos/qvel", H5P_DEFAULT), 0);
  });
  EXPECT_ERROR(read_d4rl(no_qvel), "'metadata/odm/infos/nv' is 3 but the file has no 'infos/qvel'");
  // Without the sizes (D4RL's own files), the widths are taken as they are.
  auto plain = damaged("no_sizes.hdf5", false, [](auto&, hid_t root, auto&) {
    ASSERT_GE(H5Ldelete(root, "metadata/odm/infos/nq", H5P_DEFAULT), 0);
    ASSERT_GE(H5Ldelete(root, "metadata/odm/infos/nv", H5P_DEFAULT), 0);
  });
  EXPECT_EQ(read_d4rl(plain).qpos.cols(), 4);
  // Without states, no sizes are written.
  Dataset bare = make_dataset(reacher_body(3, true), 120, 17, 4, /*with_infos=*/false);
  write_d4rl(path, bare);
  {
    h5::File f = h5::File::open(path);
    EXPECT_FALSE(h5::exists(f.id.get(), "metadata/odm/infos"));
  }
  EXPECT_EQ(read_d4rl(path).qpos.rows(), 0);
  auto minari = damaged("narrow_minari.hdf5", true, [](auto& f, hid_t root, auto&) {
    ASSERT_GE(H5Adelete(root, "odm.infos.nv"), 0);
    const std::int64_t wrong = 5;
    h5::write_integer(f, root, h5::Node::attribute, "odm.infos.nv", {}, &wrong);
  });
  EXPECT_ERROR(read_minari(minari), "'infos/qvel' has 3 columns, 'odm.infos.nv' says 5");
}

TEST(MinariFile, RefusesBadEpisodesByName) {
  auto early = damaged("early.hdf5", true, [](auto& f, hid_t root, auto&) {
    h5::Handle g(H5Gopen2(root, "episode_1", H5P_DEFAULT), H5Gclose);
    h5::Shape s;
    auto t = h5::read_flags(f, g.get(), h5::Node::dataset, "terminations", s, "t");
    t[0] = 1;
    ASSERT_GE(H5Ldelete(g.get(), "terminations", H5P_DEFAULT), 0);
    h5::write_flags(f, g.get(), h5::Node::dataset, "terminations", t);
  });
  EXPECT_ERROR(read_minari(early), "'episode_1/terminations' row 0 is true before the episode's last step");

  auto obs_rows = damaged("obs_rows.hdf5", true, [](auto& f, hid_t root, auto&) {
    h5::Handle g(H5Gopen2(root, "episode_0", H5P_DEFAULT), H5Gclose);
    h5::Shape s;
    auto o = h5::read_real<double>(f, g.get(), h5::Node::dataset, "observations", 2, s, "o");
    ASSERT_GE(H5Ldelete(g.get(), "observations", H5P_DEFAULT), 0);
    h5::write_real(f, g.get(), h5::Node::dataset, "observations", H5T_IEEE_F64LE,
                   {s.rows() - 1, s.cols()}, o.data());
  });
  EXPECT_ERROR(read_minari(obs_rows), "'episode_0/observations' has");
  EXPECT_ERROR(read_minari(obs_rows), "expected total steps + 1");

  auto total = damaged("total.hdf5", true, [](auto& f, hid_t root, auto&) {
    h5::Handle g(H5Gopen2(root, "episode_2", H5P_DEFAULT), H5Gclose);
    ASSERT_GE(H5Adelete(g.get(), "total_steps"), 0);
    const std::int64_t wrong = 1000;
    h5::write_integer(f, g.get(), h5::Node::attribute, "total_steps", {}, &wrong);
  });
  EXPECT_ERROR(read_minari(total), "'episode_2' attribute total_steps is 1000");

  auto gap = damaged("gap.hdf5", true, [](auto&, hid_t root, auto&) {
    ASSERT_GE(H5Lmove(root, "episode_2", root, "episode_x", H5P_DEFAULT, H5P_DEFAULT), 0);
  });
  EXPECT_ERROR(read_minari(gap), "missing group 'episode_2");
}

std::vector<char> bytes_of(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}
void put_bytes(const std::string& path, const std::vector<char>& b, std::size_t n) {
  std::ofstream(path, std::ios::binary).write(b.data(), std::streamsize(n));
}

TEST(D4rlFile, RefusesTruncatedAndDamagedFiles) {
  const Dataset d = make_dataset(reacher_body(3, true), 120, 17, 4);
  const auto path = temp("whole.hdf5"), cut = temp("cut.hdf5");
  write_d4rl(path, d);
  const auto b = bytes_of(path);
  put_bytes(cut, b, b.size() / 2);
  EXPECT_ERROR(read_d4rl(cut), "cut.hdf5: not a readable HDF5 file (missing, truncated or damaged)");
  put_bytes(cut, b, 0);
  EXPECT_ERROR(read_d4rl(cut), "not a readable HDF5 file");
  EXPECT_ERROR(read_d4rl(temp("nowhere.hdf5")), "nowhere.hdf5: not a readable HDF5 file");
  // One byte of the observations' stored values changed: Fletcher-32 finds it.
  const float* first = d.observations.data();
  const auto at = std::search(b.begin(), b.end(), reinterpret_cast<const char*>(first),
                              reinterpret_cast<const char*>(first + 4));
  ASSERT_NE(at, b.end());
  auto bad = b;
  bad[std::size_t(at - b.begin()) + 5] ^= 0x10;
  put_bytes(cut, bad, bad.size());
  EXPECT_ERROR(read_d4rl(cut), "cannot read 'observations' (damaged data or checksum mismatch)");
}

}  // namespace
}  // namespace odm::data
