// ProgressLog: a run's CSV log, one row per iteration, from one table of columns that writes the
// header, writes every row and reads the file back on resume, so the three cannot disagree.
//
//   const std::vector<run::Column<Stats>> columns = {
//       {"time/iterations", [](const Stats& s) { return double(s.iteration); }, run::integer},
//       {"rollout/ep_rew_mean", [](const Stats& s) { return s.ep_rew_mean; }}};
//   run::ProgressLog<Stats> log(dir.file("progress.csv"), columns);
//   log.start();                 // a new run: the header, replacing any old file
//   log.resume(iteration);       // or: keep the rows up to the checkpoint's iteration
//   log.append(stats);           // every iteration; the row is on disk when it returns
//   log.column("rollout/ep_rew_mean")   // every kept and appended value (for the plot)
//
// The first column is the row's key (an iteration count): resume(k) drops the rows a dead run wrote
// after its last checkpoint (key > k), because the resumed run writes them again. It rewrites the
// file atomically (io::write_file_atomically), so a full disk during a resume leaves the log as it
// was; each append() is whole or an IoError. A row that is not numbers, a row with too few fields,
// or a header that is not this table's is an error naming the file and line.
#pragma once

#include <charconv>
#include <cmath>
#include <filesystem>
#include <functional>
#include <sstream>
#include <string>
#include <string_view>
#include <vector>

#include "odm/core/error.hpp"
#include "odm/io/durable_file.hpp"

namespace odm::run {

enum ColumnKind { real, integer };

template <class Row>
struct Column {
  std::string name;
  std::function<double(const Row&)> value;
  ColumnKind kind = real;  // integer: written without a fraction or exponent
};

template <class Row>
class ProgressLog {
 public:
  ProgressLog(std::string path, std::vector<Column<Row>> columns)
      : path_(std::move(path)), columns_(std::move(columns)) {
    if (columns_.empty()) throw ValueError("odm::run::ProgressLog: no columns");
    for (const auto& c : columns_) header_ += (header_.empty() ? "" : ",") + c.name;
  }

  const std::string& path() const { return path_; }
  const std::string& header() const { return header_; }

  // A new run: the header alone, replacing whatever was there.
  void start() {
    rows_.clear();
    io::write_file_atomically(path_, header_ + "\n");
    file_ = io::AppendFile(path_);
  }

  // A resumed run: keeps the rows whose key is at most `last_key`, in order. A run resumed into
  // another folder has no log there yet: it starts one.
  void resume(double last_key) {
    if (!std::filesystem::exists(path_) && !std::filesystem::is_symlink(path_)) return start();
    rows_.clear();
    std::string kept = header_ + "\n";
    std::istringstream in(io::read_text_file(path_, "progress log"));
    std::size_t line_no = 0;
    bool header_seen = false;
    for (std::string line; std::getline(in, line);) {
      ++line_no;
      if (line.empty()) continue;
      if (!header_seen) {
        if (line != header_)
          throw ValueError(where(line_no) + "the header is not this trainer's columns (expected '" +
                           header_ + "'); move the file away to resume");
        header_seen = true;
        continue;
      }
      std::vector<double> row = parse_row(line, line_no);
      if (row[0] > last_key) continue;
      kept += line + "\n";
      rows_.push_back(std::move(row));
    }
    if (!header_seen) throw ValueError(where(1) + "empty: no header; move the file away to resume");
    io::write_file_atomically(path_, kept);
    file_ = io::AppendFile(path_);
  }

  void append(const Row& r) {
    std::vector<double> values;
    values.reserve(columns_.size());
    std::ostringstream line;
    for (std::size_t i = 0; i < columns_.size(); ++i) {
      const double v = columns_[i].value(r);
      values.push_back(v);
      if (i) line << ',';
      if (columns_[i].kind == integer && std::isfinite(v))
        line << static_cast<long long>(v);
      else
        line << v;
    }
    line << '\n';
    file_.append(line.str());
    rows_.push_back(std::move(values));
  }

  // Durable on disk (call at checkpoints).
  void sync() { file_.sync(); }

  std::size_t rows() const { return rows_.size(); }
  std::vector<double> column(std::string_view name) const {
    const std::size_t c = index_of(name);
    std::vector<double> out;
    out.reserve(rows_.size());
    for (const auto& r : rows_) out.push_back(r[c]);
    return out;
  }

 private:
  std::string where(std::size_t line) const { return path_ + ":" + std::to_string(line) + ": "; }

  std::size_t index_of(std::string_view name) const {
    for (std::size_t i = 0; i < columns_.size(); ++i)
      if (columns_[i].name == name) return i;
    throw ValueError("odm::run::ProgressLog: no column '" + std::string(name) + "'");
  }

  std::vector<double> parse_row(const std::string& line, std::size_t line_no) const {
    std::vector<double> row;
    std::size_t at = 0;
    while (at <= line.size()) {
      const std::size_t comma = std::min(line.find(',', at), line.size());
      const std::string_view f(line.data() + at, comma - at);
      double v = 0;
      const auto r = std::from_chars(f.data(), f.data() + f.size(), v);
      if (f.empty() || r.ec != std::errc() || r.ptr != f.data() + f.size())
        throw ValueError(where(line_no) + "'" + printable(f, 40) +
                         "' is not a number; fix or remove the row to resume");
      row.push_back(v);
      at = comma + 1;
    }
    if (row.size() != columns_.size())
      throw ValueError(where(line_no) + std::to_string(row.size()) + " fields, the log has " +
                       std::to_string(columns_.size()) + " columns; fix or remove the row to resume");
    return row;
  }

  std::string path_;
  std::vector<Column<Row>> columns_;
  std::string header_;
  io::AppendFile file_;
  std::vector<std::vector<double>> rows_;
};

}  // namespace odm::run
