#include "clients/vehicle_sim/world/geojson.h"

#include <cctype>
#include <cstdlib>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "clients/vehicle_sim/world/built_in_world.h"

namespace semedge::vehicle_sim {
namespace {

// A minimal JSON reader, enough to check the structure of the output.
struct Json {
  enum Kind { kNull, kBool, kNumber, kString, kArray, kObject } kind = kNull;
  double number = 0.0;
  std::string text;
  std::vector<Json> items;
  std::map<std::string, Json> fields;
};

class JsonParser {
 public:
  explicit JsonParser(const std::string& text) : text_(text) {}

  bool Parse(Json* out) {
    if (!Value(out)) return false;
    Skip();
    return pos_ == text_.size();
  }

 private:
  void Skip() {
    while (pos_ < text_.size() && std::isspace(static_cast<unsigned char>(text_[pos_]))) ++pos_;
  }
  bool String(std::string* out) {
    if (text_[pos_] != '"') return false;
    ++pos_;
    while (pos_ < text_.size() && text_[pos_] != '"') {
      if (text_[pos_] == '\\') ++pos_;
      out->push_back(text_[pos_++]);
    }
    if (pos_ >= text_.size()) return false;
    ++pos_;
    return true;
  }
  bool Value(Json* out) {
    Skip();
    if (pos_ >= text_.size()) return false;
    const char c = text_[pos_];
    if (c == '{') {
      out->kind = Json::kObject;
      ++pos_;
      Skip();
      if (text_[pos_] == '}') return ++pos_, true;
      while (true) {
        Skip();
        std::string key;
        if (!String(&key)) return false;
        Skip();
        if (text_[pos_++] != ':') return false;
        if (!Value(&out->fields[key])) return false;
        Skip();
        if (text_[pos_] == ',') {
          ++pos_;
          continue;
        }
        return text_[pos_++] == '}';
      }
    }
    if (c == '[') {
      out->kind = Json::kArray;
      ++pos_;
      Skip();
      if (text_[pos_] == ']') return ++pos_, true;
      while (true) {
        out->items.emplace_back();
        if (!Value(&out->items.back())) return false;
        Skip();
        if (text_[pos_] == ',') {
          ++pos_;
          continue;
        }
        return text_[pos_++] == ']';
      }
    }
    if (c == '"') {
      out->kind = Json::kString;
      return String(&out->text);
    }
    if (text_.compare(pos_, 4, "true") == 0 || text_.compare(pos_, 5, "false") == 0) {
      out->kind = Json::kBool;
      pos_ += text_[pos_] == 't' ? 4 : 5;
      return true;
    }
    if (text_.compare(pos_, 4, "null") == 0) {
      pos_ += 4;
      return true;
    }
    char* end = nullptr;
    out->kind = Json::kNumber;
    out->number = std::strtod(text_.c_str() + pos_, &end);
    if (end == text_.c_str() + pos_) return false;
    pos_ = end - text_.c_str();
    return true;
  }

  const std::string& text_;
  size_t pos_ = 0;
};

TEST(GeoJson, ParsesAndRoundTripsCoordinates) {
  BuiltInTown::Options options;
  options.blocks_x = 3;
  options.blocks_y = 3;
  absl::StatusOr<World> world = BuiltInWorld(options, 2);
  ASSERT_TRUE(world.ok()) << world.status();
  const std::vector<GroundTruthEdge> edges = world->GroundTruthEdges();
  const std::string text = GroundTruthToGeoJson(edges, world->frame());
  Json root;
  ASSERT_TRUE(JsonParser(text).Parse(&root));
  ASSERT_EQ(root.kind, Json::kObject);
  EXPECT_EQ(root.fields["type"].text, "FeatureCollection");
  const std::vector<Json>& features = root.fields["features"].items;
  ASSERT_EQ(features.size(), edges.size());
  double max_error_m = 0.0;
  for (size_t i = 0; i < features.size(); ++i) {
    const Json& feature = features[i];
    const GroundTruthEdge& edge = edges[i];
    EXPECT_EQ(feature.fields.at("type").text, "Feature");
    const Json& properties = feature.fields.at("properties");
    EXPECT_EQ(properties.fields.at("class").text, EdgeClassName(edge.edge_class));
    EXPECT_EQ(properties.fields.at("type").text, EdgeTypeName(edge.edge_type));
    const Json& geometry = feature.fields.at("geometry");
    const bool polygon = geometry.fields.at("type").text == "Polygon";
    EXPECT_EQ(polygon, edge.edge_class != EdgeClass::kDrivableArea);
    const std::vector<Json>& positions =
        polygon ? geometry.fields.at("coordinates").items.at(0).items
                : geometry.fields.at("coordinates").items;
    // Closed rings repeat the first position.
    ASSERT_EQ(positions.size(), edge.points_in_enu.size() + (edge.closed ? 1 : 0));
    EXPECT_EQ(positions.front().items[0].number, positions.back().items[0].number);
    Polyline2 ring;
    for (const Json& position : positions) {
      ASSERT_EQ(position.items.size(), 3u);
      const Eigen::Vector3d point_in_enu = world->frame().ToEnu(
          position.items[1].number, position.items[0].number, position.items[2].number);
      ring.push_back(point_in_enu.head<2>());
      double best_m = 1e9;
      for (const Eigen::Vector3d& p : edge.points_in_enu) best_m = std::min(best_m, (p - point_in_enu).norm());
      max_error_m = std::max(max_error_m, best_m);
    }
    if (polygon) {
      ring.pop_back();
      EXPECT_GT(SignedArea(ring), 0.0) << "RFC 7946 exterior rings are counterclockwise";
    }
  }
  EXPECT_LT(max_error_m, 1e-3);
}

TEST(GeoJson, WritesFile) {
  BuiltInTown::Options options;
  options.blocks_x = 3;
  options.blocks_y = 3;
  absl::StatusOr<World> world = BuiltInWorld(options, 2);
  ASSERT_TRUE(world.ok());
  const std::string path = ::testing::TempDir() + "/truth.geojson";
  EXPECT_TRUE(WriteGeoJson(*world, path).ok());
  EXPECT_FALSE(WriteGeoJson(*world, "/nonexistent-dir/x.geojson").ok());
}

}  // namespace
}  // namespace semedge::vehicle_sim
