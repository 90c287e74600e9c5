#pragma once

#include <algorithm>
#include <cmath>
#include <fstream>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"

namespace semedge::bench {

// The q-quantile (0..1) of `values` by the nearest order statistic; reorders them.
inline double Percentile(std::vector<double>& values, double q) {
  if (values.empty()) return 0.0;
  const size_t k = std::min(values.size() - 1, static_cast<size_t>(q * static_cast<double>(values.size())));
  std::nth_element(values.begin(), values.begin() + static_cast<long>(k), values.end());
  return values[k];
}

// A flat JSON object written key by key, for build/bench/NAME.json.
class JsonReport {
 public:
  // A value that is not finite (no figure) is written as null.
  void Add(const std::string& key, double value) {
    Append(absl::StrCat("\"", key, "\": ", std::isfinite(value) ? absl::StrCat(value) : std::string("null")));
  }
  void AddString(const std::string& key, const std::string& value) {
    Append(absl::StrCat("\"", key, "\": \"", value, "\""));
  }
  // `json` is already JSON (an object or array).
  void AddRaw(const std::string& key, const std::string& json) { Append(absl::StrCat("\"", key, "\": ", json)); }
  std::string ToString() const { return absl::StrCat("{\n", body_, "\n}\n"); }
  bool Write(const std::string& path) const {
    std::ofstream file(path);
    file << ToString();
    return static_cast<bool>(file);
  }

 private:
  void Append(const std::string& entry) { absl::StrAppend(&body_, body_.empty() ? "  " : ",\n  ", entry); }
  std::string body_;
};

}  // namespace semedge::bench
