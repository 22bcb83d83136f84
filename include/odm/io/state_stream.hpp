// StateWriter / StateReader: a small tagged binary stream for the run state a checkpoint needs
// beyond tensors (environment copies, wrappers, trainer counters), so a resumed run continues
// bit for bit (docs/design/0038).
//
// Every value goes in with a name and a kind; reading checks both, so a stream written by another
// version, a different body, or a damaged file fails with a ValueError naming the field instead
// of being read as something else. Doubles are stored as their bits. text()/from_text() give a
// hex form that fits a safetensors metadata string.
#pragma once

#include <bit>
#include <cstdint>
#include <cstring>
#include <random>
#include <span>
#include <sstream>
#include <string>
#include <string_view>
#include <type_traits>
#include <vector>

#include "odm/core/error.hpp"

namespace odm::io {

class StateWriter {
 public:
  void u64(std::string_view name, std::uint64_t v) {
    tag(name, 'u');
    raw(v);
  }
  void f64(std::string_view name, double v) {
    tag(name, 'd');
    raw(std::bit_cast<std::uint64_t>(v));
  }
  void f64s(std::string_view name, std::span<const double> v) {
    tag(name, 'D');
    raw(std::uint64_t(v.size()));
    for (double x : v) raw(std::bit_cast<std::uint64_t>(x));
  }
  void bytes(std::string_view name, std::string_view v) {
    tag(name, 's');
    raw(std::uint64_t(v.size()));
    out_.append(v);
  }
  // A standard engine, through its own text form (exact by the standard's definition), whose
  // numbers are stored as 8-byte words: 2.5 KB for an mt19937_64 instead of 6.5 KB of digits.
  template <class Engine>
  void engine(std::string_view name, const Engine& e) {
    static_assert(std::is_same_v<Engine, std::mt19937_64>,
                  "StateWriter::engine: only std::mt19937_64, whose reader validates its state");
    std::ostringstream os;
    os << e;
    std::istringstream is(os.str());
    std::vector<std::uint64_t> words;
    for (std::uint64_t w; is >> w;) words.push_back(w);
    tag(name, 'e');
    raw(std::uint64_t(words.size()));
    for (std::uint64_t w : words) raw(w);
  }

  const std::string& data() const { return out_; }
  // Lower-case hex, two characters a byte.
  std::string text() const {
    static constexpr char digits[] = "0123456789abcdef";
    std::string s;
    s.reserve(2 * out_.size());
    for (unsigned char c : out_) s.push_back(digits[c >> 4]), s.push_back(digits[c & 15]);
    return s;
  }

 private:
  void tag(std::string_view name, char kind) {
    raw(std::uint64_t(name.size()));
    out_.append(name);
    out_.push_back(kind);
  }
  void raw(std::uint64_t v) {
    for (int i = 0; i < 8; ++i) out_.push_back(char((v >> (8 * i)) & 0xff));  // little-endian
  }
  std::string out_;
};

class StateReader {
 public:
  // `what` names the stream in errors ("checkpoint runs/x/checkpoint.safetensors: env state").
  StateReader(std::string data, std::string what) : in_(std::move(data)), what_(std::move(what)) {}

  static StateReader from_text(std::string_view hex, std::string what) {
    if (hex.size() % 2 != 0)
      throw ValueError(what + ": hex text of odd length " + std::to_string(hex.size()));
    std::string data(hex.size() / 2, '\0');
    for (std::size_t i = 0; i < data.size(); ++i) {
      const int hi = nibble(hex[2 * i]), lo = nibble(hex[2 * i + 1]);
      if (hi < 0 || lo < 0)
        throw ValueError(what + ": not hex at character " + std::to_string(2 * i + (hi < 0 ? 0 : 1)));
      data[i] = char(hi * 16 + lo);
    }
    return StateReader(std::move(data), std::move(what));
  }

  std::uint64_t u64(std::string_view name) {
    expect(name, 'u');
    return raw(name);
  }
  // A count in [0, limit]; anything else is an error naming the field (hostile or damaged
  // files must not turn into negative or oversized counters).
  std::int64_t count(std::string_view name, std::int64_t limit) {
    const std::uint64_t v = u64(name);
    if (v > std::uint64_t(limit))
      throw ValueError(what_ + ": field '" + std::string(name) + "' is " + std::to_string(v) +
                       ", outside [0, " + std::to_string(limit) + "]");
    return std::int64_t(v);
  }
  double f64(std::string_view name) {
    expect(name, 'd');
    return std::bit_cast<double>(raw(name));
  }
  // Reads exactly out.size() doubles; a stream holding another count is an error naming it.
  void f64s(std::string_view name, std::span<double> out) {
    expect(name, 'D');
    const std::uint64_t n = raw(name);
    if (n != out.size())
      throw ValueError(what_ + ": field '" + std::string(name) + "' holds " + std::to_string(n) +
                       " numbers, this run needs " + std::to_string(out.size()));
    for (double& x : out) x = std::bit_cast<double>(raw(name));
  }
  std::string bytes(std::string_view name) {
    expect(name, 's');
    const std::uint64_t n = raw(name);
    if (n > in_.size() - at_) truncated(name);
    std::string s = in_.substr(at_, std::size_t(n));
    at_ += std::size_t(n);
    return s;
  }
  template <class Engine>
  void engine(std::string_view name, Engine& e) {
    // libstdc++ checks an mt19937_64's restored position; other engines' it may not.
    static_assert(std::is_same_v<Engine, std::mt19937_64>,
                  "StateReader::engine: only std::mt19937_64, whose reader validates its state");
    expect(name, 'e');
    const std::uint64_t n = raw(name);
    if (n > (in_.size() - at_) / 8) truncated(name);
    std::string text;
    for (std::uint64_t i = 0; i < n; ++i) text += std::to_string(raw(name)) + ' ';
    std::istringstream is(text);
    Engine read;
    is >> read >> std::ws;
    if (is.fail() || !is.eof())
      throw ValueError(what_ + ": field '" + std::string(name) + "' is not an engine state");
    e = read;
  }

  // Call after the last field: bytes left over mean the writer saved more than was read.
  void finish() const {
    if (at_ != in_.size())
      throw ValueError(what_ + ": " + std::to_string(in_.size() - at_) +
                       " bytes left after the last field (written by a different run layout?)");
  }
  const std::string& what() const { return what_; }

 private:
  static int nibble(char c) {
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    return -1;
  }
  [[noreturn]] void truncated(std::string_view name) const {
    throw ValueError(what_ + ": ends inside field '" + std::string(name) + "' (truncated)");
  }
  void expect(std::string_view name, char kind) {
    const std::uint64_t n = raw(name);
    if (n > in_.size() - at_ || in_.compare(at_, std::size_t(n), name) != 0) {
      const std::string found = n <= in_.size() - at_ && n < 200 ? in_.substr(at_, std::size_t(n)) : "?";
      throw ValueError(what_ + ": expected field '" + std::string(name) + "', found '" + found + "'");
    }
    at_ += std::size_t(n);
    if (at_ >= in_.size()) truncated(name);
    if (in_[at_] != kind)
      throw ValueError(what_ + ": field '" + std::string(name) + "' has the wrong kind");
    ++at_;
  }
  std::uint64_t raw(std::string_view name) {
    if (in_.size() - at_ < 8) truncated(name);
    std::uint64_t v = 0;
    for (int i = 0; i < 8; ++i) v |= std::uint64_t(static_cast<unsigned char>(in_[at_ + std::size_t(i)])) << (8 * i);
    at_ += 8;
    return v;
  }
  std::string in_;
  std::string what_;
  std::size_t at_ = 0;
};

}  // namespace odm::io
