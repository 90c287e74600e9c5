#pragma once

#include <cstddef>
#include <string>

#include "absl/strings/str_cat.h"

namespace semedge::submap {

// The path of a field in a submap, e.g. "keyframes[12].contours[3].points", built as a chain
// of stack objects and turned into text only when an error is reported, so that checking
// every point of a submap allocates nothing.
//
//   const FieldPath keyframes("keyframes");
//   const FieldPath keyframe = keyframes.Index(12);
//   Check(keyframe.Field("stamp_ns"));  // a temporary child is fine as an argument
//   keyframe.Field("odometry").ToString();  // "keyframes[12].odometry"
//
// A child points at its parent: keep every level that has children in a named variable.
class FieldPath {
 public:
  explicit FieldPath(const char* field) : field_(field) {}

  // The child named `field` (may contain dots: "gps.sigma_enu_m").
  FieldPath Field(const char* field) const { return FieldPath(this, field, 0); }
  // The element `index` of this list.
  FieldPath Index(size_t index) const { return FieldPath(this, nullptr, index); }

  std::string ToString() const {
    std::string text = parent_ != nullptr ? parent_->ToString() : std::string();
    if (field_ != nullptr) {
      if (!text.empty()) text += ".";
      text += field_;
    } else {
      absl::StrAppend(&text, "[", index_, "]");
    }
    return text;
  }

 private:
  FieldPath(const FieldPath* parent, const char* field, size_t index)
      : parent_(parent), field_(field), index_(index) {}

  const FieldPath* parent_ = nullptr;
  const char* field_ = nullptr;
  size_t index_ = 0;
};

}  // namespace semedge::submap
