#include "common/submap/semantic_class.h"

#include <set>
#include <string>

#include <gtest/gtest.h>

namespace semedge::submap {
namespace {

TEST(SemanticClassName, NamesEveryClassOnceAndParsesBack) {
  std::set<std::string> names;
  for (const v1::SemanticClass semantic_class : NamedSemanticClasses()) {
    const std::string_view name = SemanticClassName(semantic_class);
    EXPECT_NE(name, "unspecified");
    names.insert(std::string(name));
    EXPECT_EQ(ParseSemanticClassName(name), semantic_class) << name;
  }
  EXPECT_EQ(names.size(), NamedSemanticClasses().size());
  // Every value of the enum but UNSPECIFIED is named.
  EXPECT_EQ(static_cast<int>(NamedSemanticClasses().size()), v1::SemanticClass_ARRAYSIZE - 1);
  EXPECT_EQ(SemanticClassName(v1::SEMANTIC_CLASS_UNSPECIFIED), "unspecified");
  EXPECT_EQ(SemanticClassName(static_cast<v1::SemanticClass>(99)), "unspecified");
  EXPECT_FALSE(ParseSemanticClassName("unspecified").has_value());
  EXPECT_FALSE(ParseSemanticClassName("Lane_Marking").has_value());
  EXPECT_EQ(SemanticClassName(v1::SEMANTIC_CLASS_DRIVABLE_AREA), "drivable_area");
}

}  // namespace
}  // namespace semedge::submap
