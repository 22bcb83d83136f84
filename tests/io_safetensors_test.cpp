// safetensors writer and reader: round trips, the atomic write, and one crafted file per rule
// the reader enforces (each must be refused with a message that says what is wrong).
#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>
#include <fstream>

#include "odm/io/safetensors.hpp"

namespace odm::io {
namespace {

std::vector<std::byte> raw(std::string_view header, std::size_t buffer_bytes = 0,
                           std::uint64_t claimed = UINT64_MAX) {
  const std::uint64_t n = claimed == UINT64_MAX ? header.size() : claimed;
  std::vector<std::byte> out(8 + header.size() + buffer_bytes, std::byte{0});
  std::memcpy(out.data(), &n, 8);
  std::memcpy(out.data() + 8, header.data(), header.size());
  return out;
}

// The reader's message for these bytes ("" if they were accepted).
std::string refusal(std::vector<std::byte> bytes) {
  try {
    SafetensorsFile f(std::move(bytes), "bad.safetensors");
  } catch (const CheckpointError& e) {
    const std::string m = e.what();
    EXPECT_EQ(m.rfind("bad.safetensors: ", 0), 0u) << m;  // names the file first
    return m;
  }
  return "";
}

#define EXPECT_REFUSED(bytes, text)                                             \
  do {                                                                          \
    const std::string odm_msg_ = refusal(bytes);                                \
    EXPECT_NE(odm_msg_.find(text), std::string::npos) << "message: " << odm_msg_; \
  } while (0)

// A directory of this process's own, removed when the tests end.
struct ScratchDir {
  std::filesystem::path path = std::filesystem::temp_directory_path() /
                               ("odm_safetensors_test_" + std::to_string(::getpid()));
  ScratchDir() { std::filesystem::create_directories(path); }
  ~ScratchDir() {
    std::error_code ec;
    std::filesystem::remove_all(path, ec);
  }
};

std::filesystem::path scratch(const std::string& name) {
  static ScratchDir dir;
  return dir.path / name;
}

TEST(Safetensors, RoundTripOfEveryKindAndMetadata) {
  const float f[6] = {1.5f, -2, 3, 4, 5, 6.25f};
  const double d[2] = {1e-300, -7.5};
  const std::int64_t i[3] = {-1, 0, 1LL << 62};
  const std::uint8_t u[1] = {255};
  const std::vector<TensorView> ts = {{"w.f", Dtype::F32, {2, 3}, f},
                                      {"scalar", Dtype::F64, {}, d},
                                      {"d.vec", Dtype::F64, {2}, d},
                                      {"ints", Dtype::I64, {3}, i},
                                      {"empty", Dtype::F32, {0, 4}, nullptr},
                                      {"byte", Dtype::U8, {1, 1, 1}, u}};
  const MetadataEntries meta = {{"config", "{\"e\": 128}"}, {"quote\"back\\slash", "tab\tnew\nline"},
                                {"unicode", "\xC3\xA9t\xC3\xA9 \xF0\x9F\x98\x80"}, {"empty", ""}};
  const auto path = scratch("round.safetensors");
  write_safetensors(path, ts, meta);
  const SafetensorsFile r = SafetensorsFile::read(path);
  ASSERT_EQ(r.tensors().size(), ts.size());
  EXPECT_EQ(r.metadata(), meta);
  EXPECT_EQ(r.find("w.f")->shape, (std::vector<std::uint64_t>{2, 3}));
  float fo[6];
  r.copy_to(*r.find("w.f"), fo);
  EXPECT_EQ(std::memcmp(fo, f, sizeof f), 0);
  double so;
  r.copy_to(*r.find("scalar"), &so);
  EXPECT_EQ(so, 1e-300);
  std::int64_t io[3];
  r.copy_to(*r.find("ints"), io);
  EXPECT_EQ(io[2], 1LL << 62);
  EXPECT_EQ(r.find("empty")->numel(), 0u);
  EXPECT_EQ(r.find("missing"), nullptr);
  EXPECT_THROW(r.copy_to(*r.find("w.f"), &so), CheckpointError);  // F32 is not double
  // the buffer starts 8-byte aligned, and bytes in memory equal the file
  const auto bytes = safetensors_bytes(ts, meta);
  std::uint64_t n;
  std::memcpy(&n, bytes.data(), 8);
  EXPECT_EQ((8 + n) % 8, 0u);
  EXPECT_EQ(std::filesystem::file_size(path), bytes.size());
}

TEST(Safetensors, ReadsAHandWrittenReferenceFile) {
  // as the reference writer lays one out: keys in any order, spaces, escapes
  const std::string h =
      R"({ "b" : {"shape":[1],"dtype":"F32","data_offsets":[4,8]}, "__metadata__":{"k":"v\u00e9\ud83d\ude00"},)"
      R"("a":{"dtype":"F32","shape":[1],"data_offsets":[0,4]}}   )";
  auto bytes = raw(h, 8);
  const float a = 2.5f, b = -1;
  std::memcpy(bytes.data() + 8 + h.size(), &a, 4);
  std::memcpy(bytes.data() + 12 + h.size(), &b, 4);
  const SafetensorsFile f(bytes, "ref");
  float x;
  f.copy_to(*f.find("a"), &x);
  EXPECT_EQ(x, 2.5f);
  f.copy_to(*f.find("b"), &x);
  EXPECT_EQ(x, -1.0f);
  EXPECT_EQ(*f.find_metadata("k"), "v\xC3\xA9\xF0\x9F\x98\x80");
  EXPECT_EQ(f.tensors()[0].name, "b");  // header order kept
}

TEST(Safetensors, AtomicWriteReplacesAndLeavesNoTemporary) {
  const auto path = scratch("atomic.safetensors");
  const float one = 1, two = 2;
  write_safetensors(path, {{"x", Dtype::F32, {1}, &one}});
  write_safetensors(path, {{"x", Dtype::F32, {1}, &two}});
  float v;
  const auto f = SafetensorsFile::read(path);
  f.copy_to(*f.find("x"), &v);
  EXPECT_EQ(v, 2.0f);
  for (const auto& e : std::filesystem::directory_iterator(path.parent_path()))
    EXPECT_EQ(e.path().string().find(".tmp."), std::string::npos) << e.path();
  // a failed write (directory missing) says where and leaves nothing behind
  try {
    write_safetensors(path.parent_path() / "no_such_dir" / "x.safetensors", {{"x", Dtype::F32, {1}, &one}});
    FAIL() << "no throw";
  } catch (const IoError& e) {  // a failed write is the machine's fault, not the file's (0043)
    EXPECT_NE(std::string(e.what()).find("no_such_dir/x.safetensors.tmp."), std::string::npos) << e.what();
  }
}

TEST(Safetensors, WriterRefusesWhatTheReaderWould) {
  const float v = 0;
  EXPECT_THROW(safetensors_header({{"a", Dtype::F32, {1}, &v}, {"a", Dtype::F32, {1}, &v}}, {}), ValueError);
  EXPECT_THROW(safetensors_header({{"__metadata__", Dtype::F32, {1}, &v}}, {}), ValueError);
  EXPECT_THROW(safetensors_header({}, {{"k", "bad \xFF utf8"}}), ValueError);
  EXPECT_THROW(safetensors_header({}, {{"k", "1"}, {"k", "2"}}), ValueError);
  EXPECT_THROW(safetensors_header({{"huge", Dtype::F64, {1ULL << 62, 8}, &v}}, {}), ValueError);
  EXPECT_THROW(safetensors_header({{"null", Dtype::F64, {3}, nullptr}}, {}), ValueError);
}

TEST(Safetensors, FileErrorsNameTheFile) {
  try {
    (void)SafetensorsFile::read("/nonexistent/ckpt.safetensors");
    FAIL();
  } catch (const CheckpointError& e) {
    EXPECT_NE(std::string(e.what()).find("/nonexistent/ckpt.safetensors: cannot open"), std::string::npos);
  }
  EXPECT_THROW((void)SafetensorsFile::read(scratch("").string()), CheckpointError);  // a directory
}

const char* kEntry = R"("a":{"dtype":"F32","shape":[2],"data_offsets":[0,8]})";

TEST(SafetensorsRules, LengthField) {
  EXPECT_REFUSED(std::vector<std::byte>(7), "too short for the 8-byte header length");
  EXPECT_REFUSED(raw("{}", 0, 100'000'001), "exceeds the limit of 100000000 bytes");
  EXPECT_REFUSED(raw("{}", 0, UINT64_MAX - 1), "exceeds the limit");
  EXPECT_REFUSED(raw("{}", 0, 3), "runs past the end of the file");
  EXPECT_REFUSED(raw("", 0), "does not start with '{'");
  EXPECT_REFUSED(raw(" {}", 0), "does not start with '{'");
}

TEST(SafetensorsRules, Json) {
  EXPECT_REFUSED(raw("{"), "expected a string as a tensor name");
  EXPECT_REFUSED(raw("{}x"), "unexpected bytes after the header object");
  EXPECT_REFUSED(raw("{} {}"), "unexpected bytes after the header object");
  EXPECT_REFUSED(raw(R"({"a" {}})"), "expected ':'");
  EXPECT_REFUSED(raw(R"({"a":{"dtype":"F32","shape":[2],"data_offsets":[0,8]},})", 8), "expected a string");
  EXPECT_REFUSED(raw(R"({"a":{"dtype":"F32" "shape":[2]}})"), "expected ',' or '}'");
  EXPECT_REFUSED(raw("{\"a\nb\":{}}"), "raw control character");
  EXPECT_REFUSED(raw(R"({"a\q":{}})"), "unknown escape");
  EXPECT_REFUSED(raw(R"({"a\u12)"), "truncated \\u escape");
  EXPECT_REFUSED(raw(R"({"a\u12g4":{}})"), "bad hex digit");
  EXPECT_REFUSED(raw(R"({"a\ud83d":{}})"), "high surrogate without its pair");
  EXPECT_REFUSED(raw(R"({"a\ude00":{}})"), "lone low surrogate");
  EXPECT_REFUSED(raw("{\"a\xC0\xAF\":{}}"), "invalid UTF-8");          // overlong '/'
  EXPECT_REFUSED(raw("{\"a\xED\xA0\x80\":{}}"), "invalid UTF-8");      // encoded surrogate
  EXPECT_REFUSED(raw("{\"a\xF4\x90\x80\x80\":{}}"), "invalid UTF-8");  // above U+10FFFF
  EXPECT_REFUSED(raw("{\"a\xFF\":{}}"), "invalid UTF-8");
  EXPECT_REFUSED(raw("{\"a\xE2\x82"), "truncated UTF-8");
  EXPECT_REFUSED(raw(R"({"a":{"dtype":"F32","shape":[2],"data_offsets":[0,8])"), "expected ',' or '}'");
}

TEST(SafetensorsRules, Nesting) {
  EXPECT_REFUSED(raw(R"({"a":[[[[]]]]})"), "tensor 'a': expected '{' for its entry, found '['");
  EXPECT_REFUSED(raw(R"({"a":{"dtype":"F32","shape":[[2]],"data_offsets":[0,8]}})", 8),
                 "expected a non-negative integer in the shape");
  EXPECT_REFUSED(raw(R"({"__metadata__":{"k":{"x":"y"}}})"), "expected a string as the value of __metadata__ 'k'");
  EXPECT_REFUSED(raw(R"({"__metadata__":[]})"), "expected '{' for __metadata__");
  std::string deep = "{\"a\":" + std::string(100000, '[') + std::string(100000, ']') + "}";
  EXPECT_REFUSED(raw(deep), "tensor 'a': expected '{'");
}

TEST(SafetensorsRules, Numbers) {
  auto entry = [](const std::string& shape, const std::string& offsets) {
    return raw("{\"a\":{\"dtype\":\"F32\",\"shape\":" + shape + ",\"data_offsets\":" + offsets + "}}", 8);
  };
  EXPECT_REFUSED(entry("[-2]", "[0,8]"), "expected a non-negative integer in the shape");
  EXPECT_REFUSED(entry("[2.0]", "[0,8]"), "found a fraction or exponent");
  EXPECT_REFUSED(entry("[2e0]", "[0,8]"), "found a fraction or exponent");
  EXPECT_REFUSED(entry("[02]", "[0,8]"), "leading zero");
  EXPECT_REFUSED(entry("[\"2\"]", "[0,8]"), "expected a non-negative integer");
  EXPECT_REFUSED(entry("[18446744073709551616]", "[0,8]"), "overflows 64 bits");
  EXPECT_REFUSED(entry("[2]", "[0,18446744073709551616]"), "overflows 64 bits");
  EXPECT_REFUSED(entry("[2]", "[0]"), "it needs two numbers");
  EXPECT_REFUSED(entry("[2]", "[0,8,16]"), "it needs two numbers");
  EXPECT_REFUSED(entry("[4294967296,4294967296,4]", "[0,8]"), "needs more than 2^64 bytes");
  EXPECT_REFUSED(entry("[2]", "[8,0]"), "end before they begin");
  std::string rank65 = "[";
  for (int i = 0; i < 65; ++i) rank65 += i ? ",1" : "1";
  EXPECT_REFUSED(entry(rank65 + "]", "[0,4]"), "tensor 'a': shape has more than 64 dimensions");
  std::string rank64 = "[2";
  for (int i = 1; i < 64; ++i) rank64 += ",1";
  EXPECT_EQ(refusal(entry(rank64 + "]", "[0,8]")), "");
  EXPECT_EQ(refusal(entry("[2]", "[0,8]")), "");  // the control: this one is valid
}

TEST(SafetensorsRules, Entries) {
  EXPECT_REFUSED(raw(R"({"a":{"dtype":"F31","shape":[2],"data_offsets":[0,8]}})", 8), "unknown dtype 'F31'");
  EXPECT_REFUSED(raw(R"({"a":{"shape":[2],"data_offsets":[0,8]}})", 8), "tensor 'a': has no dtype");
  EXPECT_REFUSED(raw(R"({"a":{"dtype":"F32","data_offsets":[0,8]}})", 8), "tensor 'a': has no shape");
  EXPECT_REFUSED(raw(R"({"a":{"dtype":"F32","shape":[2]}})", 8), "tensor 'a': has no data_offsets");
  EXPECT_REFUSED(raw(R"({"a":{}})"), "tensor 'a': has no dtype");
  EXPECT_REFUSED(raw(R"({"a":{"dtype":"F32","dtype":"F32","shape":[2],"data_offsets":[0,8]}})", 8),
                 "tensor 'a': 'dtype' appears twice");
  EXPECT_REFUSED(raw(R"({"a":{"dtype":"F32","shape":[2],"data_offsets":[0,8],"extra":1}})", 8),
                 "tensor 'a': unknown field 'extra'");
  EXPECT_REFUSED(raw(R"({"a":{"dtype":"F32","shape":[3],"data_offsets":[0,8]}})", 8),
                 "tensor 'a': F32 [3] needs 12 bytes, data_offsets give 8");
}

TEST(SafetensorsRules, DuplicateNames) {
  EXPECT_REFUSED(raw(std::string("{") + kEntry + "," + kEntry + "}", 16), "tensor 'a' appears twice");
  EXPECT_REFUSED(raw(R"({"__metadata__":{},"__metadata__":{}})"), "'__metadata__' appears twice");
  EXPECT_REFUSED(raw(R"({"__metadata__":{"k":"1","k":"2"}})"), "__metadata__ key 'k' appears twice");
}

TEST(SafetensorsRules, LayoutOfTheBuffer) {
  const std::string b = R"("b":{"dtype":"F32","shape":[1],"data_offsets":[8,12]})";
  EXPECT_EQ(refusal(raw(std::string("{") + kEntry + "," + b + "}", 12)), "");
  EXPECT_REFUSED(raw(std::string("{") + kEntry + "," + b + "}", 16), "4 trailing bytes after the last tensor");
  EXPECT_REFUSED(raw(std::string("{") + kEntry + "," + b + "}", 11), "tensors need 12 buffer bytes, the file holds 11");
  const std::string hole = R"("b":{"dtype":"F32","shape":[1],"data_offsets":[12,16]})";
  EXPECT_REFUSED(raw(std::string("{") + kEntry + "," + hole + "}", 16), "leaving a hole after byte 8");
  const std::string overlap = R"("b":{"dtype":"F32","shape":[1],"data_offsets":[4,8]})";
  EXPECT_REFUSED(raw(std::string("{") + kEntry + "," + overlap + "}", 8), "overlapping data before byte 8");
  const std::string late = R"("a":{"dtype":"F32","shape":[2],"data_offsets":[4,12]})";
  EXPECT_REFUSED(raw("{" + late + "}", 12), "starts at buffer byte 4, leaving a hole after byte 0");
  EXPECT_REFUSED(raw("{}", 1), "1 trailing bytes");
  EXPECT_EQ(refusal(raw("{}", 0)), "");
}

}  // namespace
}  // namespace odm::io
