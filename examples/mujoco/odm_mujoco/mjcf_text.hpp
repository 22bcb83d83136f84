// Editing MJCF text before MuJoCo sees it: a small, non-recursive scanner of elements and
// attributes, attribute get/set, element insertion and removal, and strict number parsing.
//
// MuJoCo 2.2.2 has no model-editing API, so the Unimal loader rewrites the file's text the way
// MetaMorph rewrites its XML tree (unimal.hpp). The scanner keeps a stack, not recursion, and
// every number is parsed by hand or std::from_chars (no regex), so a hostile file (deep nesting,
// a 30,000-digit njmax) gets a ValueError naming what is wrong, never a crash. Edits re-scan the
// text, which is a few kB for a body; loading is not on any hot path.
#pragma once

#include <charconv>
#include <cstddef>
#include <limits>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "odm/core/error.hpp"

namespace odm::mujoco::mjcf {

struct Attribute {
  std::string_view name;
  std::size_t value_begin, value_end;  // the value's characters, quotes excluded
};

struct Element {
  std::string name;
  std::size_t open_begin = 0, open_end = 0;    // "<name ...>" or "<name .../>": [begin, end)
  std::size_t close_begin = 0, close_end = 0;  // "</name>"; equals the open tag if self-closing
  bool self_closing = false;
  int parent = -1;
};

// A value as it may appear in a message: control bytes escaped, long values shortened.
inline std::string quoted(std::string_view v) {
  std::string out = "\"";
  const std::size_t shown = v.size() > 40 ? 24 : v.size();
  for (std::size_t i = 0; i < shown; ++i) {
    const unsigned char c = static_cast<unsigned char>(v[i]);
    if (c < 0x20 || c >= 0x7f) {
      static const char* hex = "0123456789abcdef";
      out += "\\x";
      out += hex[c >> 4];
      out += hex[c & 15];
    } else {
      out += char(c);
    }
  }
  out += "\"";
  if (shown < v.size()) out += "... (" + std::to_string(v.size()) + " characters)";
  return out;
}

namespace detail {
inline bool is_space(char c) { return c == ' ' || c == '\t' || c == '\n' || c == '\r'; }
inline bool ends_name(char c) { return is_space(c) || c == '/' || c == '>' || c == '='; }
[[noreturn]] inline void fail(const std::string& source, const std::string& what) {
  throw ValueError("odm::mujoco: MJCF '" + source + "': " + what);
}

// The attributes of the start tag that begins at `at` (just past the name); sets `end` to one
// past its '>' and `self_closing`.
inline std::vector<Attribute> parse_tag(std::string_view x, std::size_t k, std::size_t& end,
                                        bool& self_closing, const std::string& source,
                                        const std::string& element) {
  std::vector<Attribute> attrs;
  for (;;) {
    while (k < x.size() && is_space(x[k])) ++k;
    if (k >= x.size()) fail(source, "unterminated <" + element + "> tag");
    if (x[k] == '>') {
      end = k + 1, self_closing = false;
      return attrs;
    }
    if (x[k] == '/') {
      if (k + 1 >= x.size() || x[k + 1] != '>') fail(source, "stray '/' in <" + element + ">");
      end = k + 2, self_closing = true;
      return attrs;
    }
    const std::size_t name_begin = k;
    while (k < x.size() && !ends_name(x[k])) ++k;
    if (k == name_begin) fail(source, "malformed attribute in <" + element + ">");
    const std::string_view name = x.substr(name_begin, k - name_begin);
    while (k < x.size() && is_space(x[k])) ++k;
    if (k >= x.size() || x[k] != '=')
      fail(source, "attribute " + std::string(name) + " of <" + element + "> has no value");
    ++k;
    while (k < x.size() && is_space(x[k])) ++k;
    if (k >= x.size() || (x[k] != '"' && x[k] != '\''))
      fail(source, "attribute " + std::string(name) + " of <" + element + "> is not quoted");
    const char q = x[k++];
    const std::size_t close = x.find(q, k);
    if (close == std::string_view::npos)
      fail(source, "attribute " + std::string(name) + " of <" + element + "> is unterminated");
    attrs.push_back({name, k, close});
    k = close + 1;
  }
}
}  // namespace detail

// Every element of the document in order of its start tag. Comments, processing instructions
// and declarations are skipped. Throws ValueError (naming `source`) on malformed markup.
inline std::vector<Element> scan(std::string_view x, const std::string& source) {
  std::vector<Element> out;
  std::vector<int> open;
  std::size_t i = 0;
  while ((i = x.find('<', i)) != std::string_view::npos) {
    auto skip_to = [&](std::string_view closer, const char* what) {
      const std::size_t j = x.find(closer, i + 2);
      if (j == std::string_view::npos) detail::fail(source, std::string("unterminated ") + what);
      i = j + closer.size();
    };
    const std::string_view rest = x.substr(i);
    if (rest.substr(0, 4) == "<!--") {
      skip_to("-->", "comment");
    } else if (rest.substr(0, 9) == "<![CDATA[") {
      skip_to("]]>", "CDATA section");
    } else if (rest.substr(0, 2) == "<?") {
      skip_to("?>", "processing instruction");
    } else if (rest.substr(0, 2) == "<!") {
      skip_to(">", "declaration");
    } else if (rest.substr(0, 2) == "</") {
      std::size_t k = i + 2;
      while (k < x.size() && !detail::ends_name(x[k])) ++k;
      const std::string name(x.substr(i + 2, k - i - 2));
      while (k < x.size() && detail::is_space(x[k])) ++k;
      if (k >= x.size() || x[k] != '>') detail::fail(source, "malformed </" + name + ">");
      if (open.empty() || out[std::size_t(open.back())].name != name)
        detail::fail(source, "</" + name + "> closes " +
                                 (open.empty() ? std::string("nothing")
                                               : "<" + out[std::size_t(open.back())].name + ">"));
      Element& e = out[std::size_t(open.back())];
      e.close_begin = i, e.close_end = k + 1;
      open.pop_back();
      i = k + 1;
    } else {
      std::size_t k = i + 1;
      while (k < x.size() && !detail::ends_name(x[k])) ++k;
      Element e;
      e.name = std::string(x.substr(i + 1, k - i - 1));
      if (e.name.empty()) detail::fail(source, "a '<' that starts no element");
      e.open_begin = i;
      e.parent = open.empty() ? -1 : open.back();
      detail::parse_tag(x, k, e.open_end, e.self_closing, source, e.name);
      if (e.self_closing) e.close_begin = e.open_begin, e.close_end = e.open_end;
      i = e.open_end;
      out.push_back(std::move(e));
      if (!out.back().self_closing) open.push_back(int(out.size()) - 1);
    }
  }
  if (!open.empty())
    detail::fail(source, "<" + out[std::size_t(open.back())].name + "> is never closed");
  if (out.empty()) detail::fail(source, "no element");
  return out;
}

inline std::vector<Attribute> attributes(std::string_view x, const Element& e,
                                         const std::string& source) {
  std::size_t end = 0;
  bool self_closing = false;
  return detail::parse_tag(x, e.open_begin + 1 + e.name.size(), end, self_closing, source, e.name);
}

inline std::optional<std::string> get(std::string_view x, const Element& e, std::string_view name,
                                      const std::string& source) {
  for (const Attribute& a : attributes(x, e, source))
    if (a.name == name) return std::string(x.substr(a.value_begin, a.value_end - a.value_begin));
  return std::nullopt;
}

// Sets (replaces or adds) attribute `name` of `e` in `x`; `e` and later offsets are then stale.
inline void set(std::string& x, const Element& e, std::string_view name, const std::string& value,
                const std::string& source) {
  for (const Attribute& a : attributes(x, e, source))
    if (a.name == name) {
      x.replace(a.value_begin, a.value_end - a.value_begin, value);
      return;
    }
  const std::size_t at = e.self_closing ? e.open_end - 2 : e.open_end - 1;
  x.insert(at, " " + std::string(name) + "=\"" + value + "\"");
}

// The index of the first element named `name` whose parent is `parent` (-1: a root), or -1.
inline int child(const std::vector<Element>& es, int parent, std::string_view name) {
  for (std::size_t i = 0; i < es.size(); ++i)
    if (es[i].parent == parent && es[i].name == name) return int(i);
  return -1;
}
inline int first_child(const std::vector<Element>& es, int parent) {
  for (std::size_t i = 0; i < es.size(); ++i)
    if (es[i].parent == parent) return int(i);
  return -1;
}

// Inserts `text` as the first content of `e` (turning "<e/>" into "<e>text</e>").
inline void insert_first(std::string& x, const Element& e, const std::string& text) {
  if (e.self_closing) {
    x.replace(e.open_end - 2, 2, ">" + text + "</" + e.name + ">");
  } else {
    x.insert(e.open_end, text);
  }
}

// A whole number in [lo, hi], digits only (an optional leading '-'); anything else, or a value
// out of range, is refused naming `field`, the value and the range.
inline long long whole_number(std::string_view v, const std::string& field, long long lo,
                              long long hi, const std::string& source) {
  std::size_t b = 0, e = v.size();
  while (b < e && detail::is_space(v[b])) ++b;
  while (e > b && detail::is_space(v[e - 1])) --e;
  const std::string_view t = v.substr(b, e - b);
  long long out = 0;
  const auto r = std::from_chars(t.data(), t.data() + t.size(), out);
  const std::string range =
      "a whole number in [" + std::to_string(lo) + ", " + std::to_string(hi) + "]";
  if (t.empty() || r.ptr != t.data() + t.size() ||
      (r.ec != std::errc() && r.ec != std::errc::result_out_of_range))
    detail::fail(source, field + " = " + quoted(v) + " is not " + range);
  if (r.ec == std::errc::result_out_of_range || out < lo || out > hi)
    detail::fail(source, field + " = " + quoted(v) + " is out of range: must be " + range);
  return out;
}

// Exactly `n` finite decimal numbers separated by spaces.
inline std::vector<double> numbers(std::string_view v, std::size_t n, const std::string& field,
                                   const std::string& source) {
  std::vector<double> out;
  std::size_t k = 0;
  while (true) {
    while (k < v.size() && detail::is_space(v[k])) ++k;
    if (k >= v.size()) break;
    std::size_t end = k;
    while (end < v.size() && !detail::is_space(v[end])) ++end;
    double d = 0;
    const char* first = v.data() + k;
    if (*first == '+') ++first;  // from_chars does not take a leading '+'
    const auto r = std::from_chars(first, v.data() + end, d);
    if (r.ec != std::errc() || r.ptr != v.data() + end || !(d - d == 0))
      detail::fail(source,
                   field + " = " + quoted(v) + " is not " + std::to_string(n) + " finite numbers");
    out.push_back(d);
    k = end;
  }
  if (out.size() != n)
    detail::fail(source, field + " = " + quoted(v) + " is not " + std::to_string(n) + " numbers");
  return out;
}

}  // namespace odm::mujoco::mjcf
