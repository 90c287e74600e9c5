#include "tools/eval/metrics/accuracy_json.h"

#include <gtest/gtest.h>

namespace semedge::eval {
namespace {

TEST(AccuracyJson, HasTheReportStructure) {
  const std::vector<Edge> gt = {{"lane_marking", false, {{0, 0, 0}, {10, 0, 0}}, 1},
                                {"curb", false, {{0, 5, 0}, {10, 5, 0}}, 1}};
  const std::vector<Edge> rec = {{"lane_marking", false, {{0, 0.15, 0}, {10, 0.15, 0}}, 0}};
  const absl::StatusOr<EdgeAccuracy> accuracy =
      EvaluateEdges(gt, rec, Coverage::Everywhere(), EdgeEvalOptions());
  ASSERT_TRUE(accuracy.ok());
  const nlohmann::json json = AccuracyToJson(*accuracy);

  ASSERT_TRUE(json.is_object());
  EXPECT_EQ(json.size(), 3u);
  for (const char* name : {"all", "lane_marking", "curb"}) {
    ASSERT_TRUE(json.contains(name)) << name;
    const nlohmann::json& block = json.at(name);
    EXPECT_EQ(block.size(), 9u) << block.dump();
    for (const char* share : {"precision", "recall", "f1"}) {
      ASSERT_TRUE(block.at(share).is_object());
      EXPECT_EQ(block.at(share).size(), 4u);
      for (const char* t : {"0.05", "0.1", "0.2", "0.5"}) EXPECT_TRUE(block.at(share).contains(t));
    }
    for (const char* key : {"mean_m", "median_m", "p95_m", "mean_vertical_m", "gt_length_m",
                            "rec_length_m"}) {
      EXPECT_TRUE(block.contains(key)) << name << " " << key;
    }
  }
  const nlohmann::json& lane = json.at("lane_marking");
  EXPECT_DOUBLE_EQ(lane.at("precision").at("0.1").get<double>(), 0.0);
  EXPECT_DOUBLE_EQ(lane.at("recall").at("0.2").get<double>(), 1.0);
  EXPECT_NEAR(lane.at("mean_m").get<double>(), 0.15, 1e-9);
  EXPECT_NEAR(lane.at("gt_length_m").get<double>(), 10.0, 1e-9);
  // Nothing reconstructed of class curb: its precision and errors are undefined.
  const nlohmann::json& curb = json.at("curb");
  EXPECT_TRUE(curb.at("precision").at("0.05").is_null());
  EXPECT_TRUE(curb.at("f1").at("0.5").is_null());
  EXPECT_TRUE(curb.at("mean_m").is_null());
  EXPECT_DOUBLE_EQ(curb.at("recall").at("0.5").get<double>(), 0.0);
  EXPECT_DOUBLE_EQ(curb.at("rec_length_m").get<double>(), 0.0);
  EXPECT_NEAR(json.at("all").at("recall").at("0.2").get<double>(), 0.5, 1e-12);
  // Round trip through text.
  EXPECT_EQ(nlohmann::json::parse(json.dump()), json);
}

TEST(AccuracyJson, ThresholdKeys) {
  EXPECT_EQ(ThresholdKey(0.05), "0.05");
  EXPECT_EQ(ThresholdKey(0.1), "0.1");
  EXPECT_EQ(ThresholdKey(0.5), "0.5");
  EXPECT_EQ(ThresholdKey(1.0), "1");
}

}  // namespace
}  // namespace semedge::eval
