// The safetensors reader and checkpoint loader under hostile input: thousands of seeded random
// mutations of a valid checkpoint, every truncation, header-length lies up to 2^64 - 1 and deep
// nesting. Each input must end in a clean CheckpointError (model untouched) or a valid load;
// anything else (another exception, a crash, a sanitizer report, a large allocation) fails.
// scripts/fuzz_sanitized.sh runs this under AddressSanitizer and UndefinedBehaviorSanitizer.
#include "support/allocation_counter.hpp"  // first: replaces the allocators

#include <filesystem>
#include <fstream>

#include "odm/io/checkpoint.hpp"
#include "odm/nn/mlp.hpp"
#include "odm/optim/adam.hpp"
#include "support/test_support.hpp"

// The largest single allocation while a window is open: a lying length must not become a request.

namespace odm::io {
namespace {

using Bytes = std::vector<std::byte>;

struct Subject {
  nn::Mlp<float> model{{3, 4, 2}};
  optim::AdamW<float> adam{nn::parameters<float>(model), {.lr = 0.01}};
  std::vector<float> snapshot() {
    std::vector<float> v;
    for (auto& p : nn::parameters<float>(model)) v.insert(v.end(), p.slot->value, p.slot->value + p.size());
    for (std::size_t i = 0; i < adam.params().size(); ++i) {
      const auto& st = adam.state(i);
      v.insert(v.end(), st.exp_avg.data(), st.exp_avg.data() + st.exp_avg.size());
      v.push_back(float(st.step));
    }
    return v;
  }
};

Bytes valid_checkpoint() {
  Subject s;
  std::mt19937_64 rng(1);
  s.model.reset(rng);
  for (auto& p : nn::parameters<float>(s.model)) {
    for (Index i = 0; i < p.size(); ++i) p.slot->grad[i] = float(i % 5) - 2;
    p.slot->touched = true;  // a gradient written by hand: the step moves it
  }
  s.adam.step();
  const auto path = std::filesystem::temp_directory_path() /
                    ("odm_fuzz_seed_" + std::to_string(::getpid()) + ".safetensors");
  save_checkpoint<float>(path.string(), s.model, s.adam, {{"config", "{\"widths\": [3, 4, 2]}"}, {"obs\\n", "\xC3\xA9"}});
  std::ifstream in(path, std::ios::binary);
  std::vector<char> c((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  std::filesystem::remove(path);
  Bytes b(c.size());
  std::memcpy(b.data(), c.data(), c.size());
  return b;
}

enum class Outcome { refused, loaded };

// Feeds one input to the reader and then to a model + optimizer; checks the rules above.
Outcome feed(Subject& s, Bytes bytes, const std::string& what) {
  const auto before = s.snapshot();
  const std::size_t size = bytes.size();
  test::largest_allocation = 0;
  test::counting_allocations = true;
  Outcome out = Outcome::loaded;
  try {
    const SafetensorsFile f(std::move(bytes), "fuzz");
    (void)load_checkpoint<float>(f, s.model, s.adam);
  } catch (const CheckpointError& e) {
    out = Outcome::refused;
    if (std::string(e.what()).rfind("fuzz: ", 0) != 0) ADD_FAILURE() << what << ": message " << e.what();
  } catch (const std::exception& e) {
    ADD_FAILURE() << what << ": not a CheckpointError: " << e.what();
  }
  test::counting_allocations = false;
  EXPECT_LE(test::largest_allocation.load(), 2 * size + 4096) << what << ": allocated " << test::largest_allocation.load();
  if (out == Outcome::refused) {
    EXPECT_EQ(s.snapshot(), before) << what << ": a refused load changed the model or optimizer";
  }
  return out;
}

TEST(SafetensorsFuzz, TheSeedFileLoads) {
  Subject s;
  EXPECT_EQ(feed(s, valid_checkpoint(), "seed"), Outcome::loaded);
  EXPECT_EQ(s.adam.state(0).step, 1);
}

TEST(SafetensorsFuzz, EveryTruncationIsRefused) {
  const Bytes seed = valid_checkpoint();
  Subject s;
  for (std::size_t n = 0; n < seed.size(); ++n)
    EXPECT_EQ(feed(s, Bytes(seed.begin(), seed.begin() + std::ptrdiff_t(n)), "truncated to " + std::to_string(n)),
              Outcome::refused);
  Bytes longer = seed;
  longer.push_back(std::byte{0});
  EXPECT_EQ(feed(s, longer, "one byte appended"), Outcome::refused);
}

TEST(SafetensorsFuzz, HeaderLengthLies) {
  const Bytes seed = valid_checkpoint();
  std::uint64_t n;
  std::memcpy(&n, seed.data(), 8);
  Subject s;
  std::vector<std::uint64_t> lies = {0, 1, 2, n - 1, n + 1, n + 8, seed.size() - 8, seed.size() - 7,
                                     seed.size(), 99'999'999, 100'000'000, 100'000'001, 1ULL << 31,
                                     1ULL << 32, (1ULL << 32) + n, 1ULL << 63, UINT64_MAX - 7, UINT64_MAX};
  std::mt19937_64 rng(5);
  for (int i = 0; i < 200; ++i) lies.push_back(rng() >> (rng() % 64));
  for (std::uint64_t lie : lies) {
    if (lie == n) continue;
    Bytes b = seed;
    std::memcpy(b.data(), &lie, 8);
    EXPECT_EQ(feed(s, b, "header length " + std::to_string(lie)), Outcome::refused);
  }
}

TEST(SafetensorsFuzz, DeepNestingAnywhere) {
  Subject s;
  for (const char* open : {"[", "{", "[{", "{\"a\":"}) {
    std::string deep;
    for (int i = 0; i < 20000; ++i) deep += open;
    for (const std::string& header :
         {deep, "{\"a\":" + deep, "{\"__metadata__\":" + deep, "{\"__metadata__\":{\"k\":" + deep,
          "{\"a\":{\"dtype\":" + deep, "{\"a\":{\"dtype\":\"F32\",\"shape\":" + deep,
          "{\"a\":{\"dtype\":\"F32\",\"shape\":[],\"data_offsets\":" + deep}) {
      const std::uint64_t n = header.size();
      std::string file(reinterpret_cast<const char*>(&n), 8);
      file += header;
      const auto* p = reinterpret_cast<const std::byte*>(file.data());
      const Bytes b(p, p + file.size());
      EXPECT_EQ(feed(s, b, "nesting " + header.substr(0, 40)), Outcome::refused);
    }
  }
}

// The index grows with the header, never past a small multiple of it: the worst case is many
// minimal entries (about 50 header bytes each, an 80-byte TensorInfo, vector doubling).
TEST(SafetensorsFuzz, ManyTinyEntriesStayWithinAMultipleOfTheFile) {
  std::string header = "{";
  for (int i = 0; i < 20000; ++i)
    header += (i ? ",\"" : "\"") + std::to_string(i) + "\":{\"dtype\":\"U8\",\"shape\":[0],\"data_offsets\":[0,0]}";
  header += "}";
  const std::uint64_t n = header.size();
  std::string file(reinterpret_cast<const char*>(&n), 8);
  file += header;
  const auto* p = reinterpret_cast<const std::byte*>(file.data());
  test::largest_allocation = 0;
  test::counting_allocations = true;
  const SafetensorsFile f(Bytes(p, p + file.size()), "tiny");
  test::counting_allocations = false;
  EXPECT_EQ(f.tensors().size(), 20000u);
  EXPECT_LE(test::largest_allocation.load(), 2 * file.size());
  std::printf("%zu-byte file of 20000 empty tensors: largest allocation %zu bytes (%.2fx the file)\n",
              file.size(), test::largest_allocation.load(), double(test::largest_allocation.load()) / double(file.size()));
}

// A megabyte-long name or shape costs its own size, not its size times the fields it has.
TEST(SafetensorsFuzz, HugeNamesAndShapes) {
  Subject s;
  const std::string name(1 << 20, 'n');
  std::string zeros = "[";
  for (int i = 0; i < 500000; ++i) zeros += i ? ",0" : "0";
  zeros += "]";
  for (const std::string& header :
       {"{\"" + name + "\":{\"dtype\":\"F32\",\"shape\":[0],\"data_offsets\":[0,0]}}",
        "{\"" + name + "\":{\"dtype\":\"F32\",\"shape\":" + zeros + ",\"data_offsets\":[0,0]}}",
        "{\"" + name + "\":{\"dtype\":\"F32\",\"shape\":[0],\"data_offsets\":[0,0],\"x\":1}}"}) {
    const std::uint64_t n = header.size();
    std::string file(reinterpret_cast<const char*>(&n), 8);
    file += header;
    const auto* p = reinterpret_cast<const std::byte*>(file.data());
    test::largest_allocation = 0;
    test::counting_allocations = true;
    bool refused = false;
    try {
      const SafetensorsFile f(Bytes(p, p + file.size()), "huge");
    } catch (const CheckpointError& e) {
      refused = true;
      const std::string m = e.what();
      EXPECT_TRUE(m.find("shape has more than 64 dimensions") != std::string::npos ||
                  m.find("unknown field 'x'") != std::string::npos)
          << m.substr(m.size() - 80);
    }
    test::counting_allocations = false;
    EXPECT_LE(test::largest_allocation.load(), 2 * file.size());
    EXPECT_EQ(refused, header != "{\"" + name + "\":{\"dtype\":\"F32\",\"shape\":[0],\"data_offsets\":[0,0]}}");
  }
}

// Random edits, most of them in the header, where the interesting failures are.
TEST(SafetensorsFuzz, ThousandsOfSeededMutations) {
  const Bytes seed = valid_checkpoint();
  std::uint64_t header_len;
  std::memcpy(&header_len, seed.data(), 8);
  const std::size_t header_end = 8 + std::size_t(header_len);
  static const char* tokens[] = {"{", "}", "[", "]", ",", ":", "\"", "\\", "\\u", "\\ud800", "0", "9",
                                 "-1", "1e5", "18446744073709551615", "18446744073709551616",
                                 "\"__metadata__\"", "\"dtype\"", "\"F64\"", "\"shape\"",
                                 "\"data_offsets\"", " ", "\xFF", "\xC3", "\x01", "null", "true"};
  std::mt19937_64 rng(20261212);
  Subject s;
  int loaded = 0, refused = 0;
  const int kMutations = 20000;
  for (int it = 0; it < kMutations; ++it) {
    Bytes b = seed;
    const int edits = 1 + int(rng() % 4);
    for (int e = 0; e < edits && !b.empty(); ++e) {
      const bool in_header = rng() % 4 != 0;
      const std::size_t limit = in_header ? std::min(header_end, b.size()) : b.size();
      const std::size_t at = std::size_t(rng() % limit);
      switch (rng() % 6) {
        case 0: b[at] = std::byte(rng()); break;                             // random byte
        case 1: b[at] ^= std::byte(1u << (rng() % 8)); break;                // bit flip
        case 2: b.erase(b.begin() + std::ptrdiff_t(at),                      // delete a run
                        b.begin() + std::ptrdiff_t(std::min(b.size(), at + 1 + rng() % 16))); break;
        case 3: {                                                            // insert a token
          const std::string_view t = tokens[rng() % std::size(tokens)];
          const auto* p = reinterpret_cast<const std::byte*>(t.data());
          b.insert(b.begin() + std::ptrdiff_t(at), p, p + t.size());
          break;
        }
        case 4:                                                              // digit change
          for (std::size_t k = at; k < limit; ++k)
            if (char(b[k]) >= '0' && char(b[k]) <= '9') {
              b[k] = std::byte('0' + rng() % 10);
              break;
            }
          break;
        case 5: {                                                            // length field edit
          std::uint64_t n;
          std::memcpy(&n, b.data(), std::min<std::size_t>(8, b.size()));
          n += std::uint64_t(int64_t(rng() % 33) - 16);
          if (b.size() >= 8) std::memcpy(b.data(), &n, 8);
          break;
        }
      }
    }
    (feed(s, std::move(b), "mutation " + std::to_string(it)) == Outcome::loaded ? loaded : refused)++;
  }
  // both outcomes occur (a mutation of a float value loads), and refusals dominate
  EXPECT_GT(loaded, 100);
  EXPECT_GT(refused, kMutations / 2);
  std::printf("%d mutations: %d loaded, %d refused cleanly\n", kMutations, loaded, refused);
}

}  // namespace
}  // namespace odm::io
