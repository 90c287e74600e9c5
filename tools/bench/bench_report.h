#pragma once

#include <fstream>
#include <string>

#include "absl/strings/str_cat.h"

namespace semedge::bench {

// A flat JSON object written key by key, for build/bench/NAME.json.
class JsonReport {
 public:
  void Add(const std::string& key, double value) { Append(absl::StrCat("\"", key, "\": ", value)); }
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
