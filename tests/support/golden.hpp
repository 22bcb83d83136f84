// Reads tests/golden/*.txt: "name rows cols" lines, each followed by its row-major values.
#pragma once

#include <fstream>
#include <map>
#include <sstream>
#include <stdexcept>
#include <string>

#include <Eigen/Core>

namespace odm::test {

class Golden {
 public:
  explicit Golden(const std::string& file) {
    std::ifstream in(std::string(ODM_TEST_DATA_DIR) + "/" + file);
    if (!in) throw std::runtime_error("cannot open golden file " + file);
    std::string line;
    while (std::getline(in, line)) {
      if (line.empty() || line[0] == '#') continue;
      std::istringstream head(line);
      std::string name;
      long rows = 0, cols = 0;
      head >> name >> rows >> cols;
      std::getline(in, line);
      std::istringstream body(line);
      Eigen::MatrixXd m(rows, cols);
      for (long i = 0; i < rows; ++i)
        for (long j = 0; j < cols; ++j) body >> m(i, j);
      if (!body) throw std::runtime_error("truncated golden entry " + name);
      tensors_[name] = m;
    }
  }
  const Eigen::MatrixXd& operator[](const std::string& name) const {
    auto it = tensors_.find(name);
    if (it == tensors_.end()) throw std::runtime_error("no golden entry " + name);
    return it->second;
  }

 private:
  std::map<std::string, Eigen::MatrixXd> tensors_;
};

}  // namespace odm::test
