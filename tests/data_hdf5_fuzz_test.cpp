// The dataset file readers (odm::hdf5) under hostile input: thousands of seeded random mutations
// and truncations of valid D4RL-layout and Minari-layout files, ours (1.8 format, checksums) and
// one in HDF5's oldest format without checksums as h5py writes by default. Each input must end in
// an odm::ValueError or IoError, or a dataset that passes its own validation; a crash, another
// exception, a sanitizer report or (for odm's own files) an allocation over 64 MiB fails.
#include "support/allocation_counter.hpp"  // first: replaces the allocators

#include <gtest/gtest.h>

#include <unistd.h>

#include <filesystem>
#include <cstdio>
#include <fstream>
#include <random>

#include "odm/data/d4rl_file.hpp"
#include "odm/data/minari_file.hpp"
#include "support/data_fixtures.hpp"

// libhdf5 1.10.8 leaks its metadata-cache entries when it gives up on a damaged file (seen with
// LeakSanitizer: H5C_protect -> H5FL_reg_calloc, no odm frame). Those leaks are suppressed for
// this executable only; data_hdf5_test, which reads valid and refused files through the same
// code, runs under LeakSanitizer unsuppressed.
extern "C" const char* __lsan_default_suppressions() { return "leak:libhdf5_serial.so\nleak:libhdf5.so\n"; }

namespace odm::data {
namespace hdf5_fuzz {  // named: its helpers share a unity unit with data_hdf5_test (0059)

namespace fs = std::filesystem;
using Bytes = std::vector<char>;

fs::path temp_dir() { return fs::temp_directory_path() / ("odm_data_fuzz_" + std::to_string(::getpid())); }

struct RemoveTempDir : ::testing::Environment {
  void TearDown() override { fs::remove_all(temp_dir()); }
};
const auto* const remove_temp_dir = ::testing::AddGlobalTestEnvironment(new RemoveTempDir);

std::string temp(const std::string& name) {
  fs::create_directories(temp_dir());
  return (temp_dir() / name).string();
}

Bytes bytes_of(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

const Dataset& subject() {
  static const Dataset d = [] {
    Dataset s = test::make_dataset(test::reacher_body(2, true), 40, 9, 3);
    for (Index i = 0; i + 1 < s.steps(); ++i)
      if (!s.episode_ends_at(i)) s.next_observations.row(i) = s.observations.row(i + 1);
    s.finish();
    return s;
  }();
  return d;
}

// D4RL's columns in HDF5's default (earliest) format, contiguous and unchecked, as h5py writes.
Bytes plain_d4rl() {
  const Dataset& d = subject();
  const auto path = temp("plain.hdf5");
  h5::silence_errors();
  h5::File f;
  f.path = path;
  f.id = h5::Handle(H5Fcreate(path.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT), H5Fclose);
  auto put = [&](const char* name, hid_t type, hid_t mem, std::vector<hsize_t> dims, const void* data) {
    h5::Handle space(H5Screate_simple(int(dims.size()), dims.data(), nullptr), H5Sclose);
    h5::Handle set(H5Dcreate2(f.id.get(), name, type, space.get(), H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Dclose);
    EXPECT_GE(H5Dwrite(set.get(), mem, H5S_ALL, H5S_ALL, H5P_DEFAULT, data), 0) << name;
  };
  const auto N = hsize_t(d.steps());
  put("observations", H5T_IEEE_F32LE, H5T_NATIVE_FLOAT, {N, hsize_t(d.observations.cols())}, d.observations.data());
  put("actions", H5T_IEEE_F32LE, H5T_NATIVE_FLOAT, {N, hsize_t(d.actions.cols())}, d.actions.data());
  put("rewards", H5T_IEEE_F32LE, H5T_NATIVE_FLOAT, {N}, d.rewards.data());
  put("terminals", H5T_STD_U8LE, H5T_NATIVE_UINT8, {N}, d.terminals.data());
  put("timeouts", H5T_STD_U8LE, H5T_NATIVE_UINT8, {N}, d.timeouts.data());
  f = {};
  return bytes_of(path);
}

Bytes written(bool minari) {
  const auto path = temp(minari ? "seed_minari.hdf5" : "seed_d4rl.hdf5");
  minari ? write_minari(path, subject()) : write_d4rl(path, subject());
  return bytes_of(path);
}

enum class Outcome { refused, read };

// One input through one reader; the rules in the file comment.
Outcome feed(const Bytes& input, bool minari, const std::string& what, bool bound_allocations) {
  const auto path = temp("input.hdf5");
  std::ofstream(path, std::ios::binary | std::ios::trunc).write(input.data(), std::streamsize(input.size()));
  const auto body = subject().body;
  test::AllocationWindow window;
  Outcome out = Outcome::refused;
  try {
    const Dataset d = minari ? read_minari(path, &body) : read_d4rl(path, &body);
    d.validate("fuzz");
    out = Outcome::read;
  } catch (const ValueError&) {
  } catch (const IoError&) {
  } catch (const std::exception& e) {
    ADD_FAILURE() << what << ": unexpected exception " << typeid(e).name() << ": " << e.what();
  }
  if (bound_allocations) {
    EXPECT_LT(window.largest(), std::size_t(64) << 20) << what << ": a length became an allocation";
  }
  return out;
}

Bytes mutate(Bytes b, std::mt19937_64& rng) {
  auto at = [&] { return std::size_t(rng() % b.size()); };
  switch (rng() % 5) {
    case 0:  // a few flipped bits
      for (int i = 0, n = 1 + int(rng() % 4); i < n; ++i) b[at()] ^= char(1 << (rng() % 8));
      break;
    case 1: {  // a run of random bytes
      const std::size_t p = at(), n = std::min<std::size_t>(1 + rng() % 16, b.size() - p);
      for (std::size_t i = 0; i < n; ++i) b[p + i] = char(rng());
      break;
    }
    case 2: {  // a huge length or address
      const std::size_t p = at(), n = std::min<std::size_t>(8, b.size() - p);
      for (std::size_t i = 0; i < n; ++i) b[p + i] = char(0xff);
      if (rng() % 2 && n > 0) b[p + n - 1] = char(0x7f);
      break;
    }
    case 3:  // truncated
      b.resize(at());
      break;
    default: {  // a zeroed run
      const std::size_t p = at(), n = std::min<std::size_t>(1 + rng() % 64, b.size() - p);
      std::fill(b.begin() + std::ptrdiff_t(p), b.begin() + std::ptrdiff_t(p + n), char(0));
    }
  }
  return b;
}

struct Seed {
  const char* name;
  Bytes bytes;
  bool minari;
};

// Runs `count` seeded mutations over the seeds; returns {refused, read}.
std::pair<int, int> fuzz(const std::vector<Seed>& seeds, std::uint64_t seed, int count,
                         bool bound_allocations) {
  for (const auto& s : seeds) EXPECT_EQ(feed(s.bytes, s.minari, s.name, true), Outcome::read) << s.name;
  std::mt19937_64 rng{seed};
  int refused = 0, read = 0;
  for (int i = 0; i < count && !::testing::Test::HasFailure(); ++i) {
    const Seed& s = seeds[std::size_t(i) % seeds.size()];
    const Outcome o = feed(mutate(s.bytes, rng), s.minari,
                           std::string(s.name) + " mutation " + std::to_string(i), bound_allocations);
    (o == Outcome::refused ? refused : read) += 1;
  }
  return {refused, read};
}

class DatasetFileFuzz : public ::testing::TestWithParam<int> {};

// odm's own files (1.10 format: checksummed metadata, Fletcher-32 on every array).
TEST_P(DatasetFileFuzz, OurFilesMutatedAreRefusedOrReadWhole) {
  // The seeds hold every key odm writes, the physics states and their widths included.
  ASSERT_GT(subject().qpos.cols(), 0);
  {
    const Bytes b = written(false);
    const std::string text(b.begin(), b.end());
    ASSERT_NE(text.find("nq"), std::string::npos);
    ASSERT_NE(text.find("qvel"), std::string::npos);
  }
  const auto [refused, read] =
      fuzz({{"d4rl", written(false), false}, {"minari", written(true), true}}, std::uint64_t(GetParam()), 1500, true);
  std::printf("seed %d: %d mutations refused, %d read whole (bytes HDF5 does not use, or text)\n", GetParam(),
              refused, read);
  EXPECT_GT(refused, 2 * read) << "most damage must be found";
}

INSTANTIATE_TEST_SUITE_P(Seeds, DatasetFileFuzz, ::testing::Values(1, 2, 3));

// A file in HDF5's oldest format, as h5py writes by default: no checksums, so damage reaches
// libhdf5's parser. libhdf5 1.10.8 itself then asks malloc for up to 2^64 bytes (it fails and
// becomes an error); AddressSanitizer's allocation limit aborts on such a request before
// libhdf5 can see the failure, so under ASan this test only says so.
TEST(DatasetFileFuzz, LegacyFormatFileMutatedIsRefusedOrReadWhole) {
#if defined(__SANITIZE_ADDRESS__)
  GTEST_SKIP() << "libhdf5's own oversized requests on damaged legacy files abort under ASan";
#endif
  const auto [refused, read] = fuzz({{"plain d4rl", plain_d4rl(), false}}, 7, 1500, false);
  std::printf("legacy format: %d mutations refused, %d read whole\n", refused, read);
  EXPECT_GT(refused, 0);
}

TEST(DatasetFileFuzz, EveryTruncationIsRefused) {
  for (bool minari : {false, true}) {
    const Bytes whole = written(minari);
    for (std::size_t n = 0; n < whole.size(); n += 1 + n / 64) {
      const Bytes cut(whole.begin(), whole.begin() + std::ptrdiff_t(n));
      EXPECT_EQ(feed(cut, minari, "cut at " + std::to_string(n), true), Outcome::refused) << "cut at " << n;
      if (HasFailure()) return;
    }
  }
}

}  // namespace hdf5_fuzz
}  // namespace odm::data
