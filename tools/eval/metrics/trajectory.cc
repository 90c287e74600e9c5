#include "tools/eval/metrics/trajectory.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <limits>
#include <sstream>
#include <utility>

#include <Eigen/SVD>

#include "absl/strings/ascii.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"
#include "absl/strings/string_view.h"
#include "common/util/file.h"

namespace semedge::eval {
namespace {

constexpr int64_t kNanosPerSecond = 1'000'000'000;
// Seconds that still fit in int64 nanoseconds, with margin.
constexpr double kMaxAbsStampS = 9.2e9;

// A plain decimal "[-+]digits[.digits]" to nanoseconds, rounding half away from zero at the
// tenth decimal. False for anything else (left to the double parser) or out of range.
bool ParseDecimalStamp(absl::string_view token, int64_t* stamp_ns) {
  size_t i = 0;
  bool negative = false;
  if (i < token.size() && (token[i] == '-' || token[i] == '+')) {
    negative = token[i] == '-';
    ++i;
  }
  int64_t seconds = 0;
  int integer_digits = 0;
  while (i < token.size() && absl::ascii_isdigit(static_cast<unsigned char>(token[i]))) {
    if (++integer_digits > 10) return false;
    seconds = seconds * 10 + (token[i] - '0');
    ++i;
  }
  int64_t nanos = 0;
  int fraction_digits = 0;
  bool round_up = false;
  if (i < token.size() && token[i] == '.') {
    ++i;
    while (i < token.size() && absl::ascii_isdigit(static_cast<unsigned char>(token[i]))) {
      if (fraction_digits < 9) {
        nanos = nanos * 10 + (token[i] - '0');
      } else if (fraction_digits == 9) {
        round_up = token[i] >= '5';
      }
      ++fraction_digits;
      ++i;
    }
  }
  if (i != token.size() || integer_digits + fraction_digits == 0) return false;
  if (static_cast<double>(seconds) > kMaxAbsStampS) return false;
  for (int k = std::min(fraction_digits, 9); k < 9; ++k) nanos *= 10;
  const int64_t magnitude = seconds * kNanosPerSecond + nanos + (round_up ? 1 : 0);
  *stamp_ns = negative ? -magnitude : magnitude;
  return true;
}

absl::StatusOr<int64_t> ParseStamp(absl::string_view token) {
  int64_t stamp_ns = 0;
  if (ParseDecimalStamp(token, &stamp_ns)) return stamp_ns;
  double seconds = 0.0;
  if (!absl::SimpleAtod(token, &seconds) || !std::isfinite(seconds) ||
      std::abs(seconds) > kMaxAbsStampS) {
    return absl::InvalidArgumentError(absl::StrCat("timestamp \"", token, "\""));
  }
  return static_cast<int64_t>(std::llround(seconds * 1e9));
}

std::string FormatStamp(int64_t stamp_ns) {
  const bool negative = stamp_ns < 0;
  const uint64_t magnitude = negative ? uint64_t{0} - static_cast<uint64_t>(stamp_ns)
                                      : static_cast<uint64_t>(stamp_ns);
  return absl::StrFormat("%s%d.%09d",
                         negative ? "-" : "",
                         magnitude / kNanosPerSecond,
                         magnitude % kNanosPerSecond);
}

double Median(std::vector<double> values) {
  std::sort(values.begin(), values.end());
  const size_t n = values.size();
  return n % 2 == 1 ? values[n / 2] : 0.5 * (values[n / 2 - 1] + values[n / 2]);
}

absl::Status CheckFinite(const Trajectory& trajectory, absl::string_view name) {
  for (size_t i = 0; i < trajectory.size(); ++i) {
    if (!trajectory[i].position_in_world.allFinite()) {
      return absl::InvalidArgumentError(
          absl::StrCat(name, "[", i, "].position_in_world: not finite"));
    }
  }
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<RotationErrorStats> ComputeRotationErrors(const std::vector<Eigen::Quaterniond>& reference,
                                                         const std::vector<Eigen::Quaterniond>& estimate) {
  if (reference.size() != estimate.size()) {
    return absl::InvalidArgumentError(absl::StrFormat("estimate: %d rotations against %d of the reference",
                                                      estimate.size(), reference.size()));
  }
  RotationErrorStats stats;
  stats.count = static_cast<int64_t>(reference.size());
  if (reference.empty()) return stats;
  double sum_squared_rad = 0.0;
  for (size_t i = 0; i < reference.size(); ++i) {
    const Eigen::AngleAxisd error(reference[i].normalized().conjugate() * estimate[i].normalized());
    // AngleAxis gives an angle in [0, pi]: the rotation vector is unique.
    const Eigen::Vector3d rotation_vector = error.angle() * error.axis();
    stats.errors_rad.push_back(rotation_vector);
    stats.mean_abs_rad += rotation_vector.cwiseAbs();
    sum_squared_rad += error.angle() * error.angle();
  }
  stats.mean_abs_rad /= static_cast<double>(reference.size());
  stats.rms_angle_rad = std::sqrt(sum_squared_rad / static_cast<double>(reference.size()));
  return stats;
}

ErrorStats ComputeErrorStats(const std::vector<double>& errors_m) {
  ErrorStats stats;
  stats.count = static_cast<int64_t>(errors_m.size());
  if (errors_m.empty()) return stats;
  const double n = static_cast<double>(errors_m.size());
  double sum = 0.0;
  double sum_squared = 0.0;
  for (double error : errors_m) {
    sum += error;
    sum_squared += error * error;
  }
  stats.mean_m = sum / n;
  stats.rmse_m = std::sqrt(sum_squared / n);
  double sum_deviation = 0.0;
  for (double error : errors_m) sum_deviation += (error - stats.mean_m) * (error - stats.mean_m);
  stats.std_m = std::sqrt(sum_deviation / n);
  stats.median_m = Median(errors_m);
  const auto [lo, hi] = std::minmax_element(errors_m.begin(), errors_m.end());
  stats.min_m = *lo;
  stats.max_m = *hi;
  return stats;
}

std::string FormatTum(const Trajectory& trajectory) {
  std::string text = "# timestamp tx ty tz qx qy qz qw\n";
  for (const StampedPose& pose : trajectory) {
    const Eigen::Vector3d& p = pose.position_in_world;
    const Eigen::Quaterniond& q = pose.world_from_body;
    absl::StrAppendFormat(&text,
                          "%s %.9f %.9f %.9f %.9f %.9f %.9f %.9f\n",
                          FormatStamp(pose.stamp_ns),
                          p.x(),
                          p.y(),
                          p.z(),
                          q.x(),
                          q.y(),
                          q.z(),
                          q.w());
  }
  return text;
}

absl::StatusOr<Trajectory> ParseTum(std::string_view text_view) {
  // This Abseil build has its own string_view type.
  const absl::string_view text(text_view.data(), text_view.size());
  Trajectory trajectory;
  int line_number = 0;
  for (absl::string_view line : absl::StrSplit(text, '\n')) {
    ++line_number;
    line = absl::StripAsciiWhitespace(line);
    if (line.empty() || line.front() == '#') continue;
    const std::vector<absl::string_view> fields =
        absl::StrSplit(line, absl::ByAnyChar(" \t"), absl::SkipEmpty());
    if (fields.size() != 8) {
      return absl::InvalidArgumentError(
          absl::StrCat("line ", line_number, ": ", fields.size(), " fields, need 8"));
    }
    StampedPose pose;
    absl::StatusOr<int64_t> stamp_ns = ParseStamp(fields[0]);
    if (!stamp_ns.ok()) {
      return absl::InvalidArgumentError(
          absl::StrCat("line ", line_number, ": ", stamp_ns.status().message()));
    }
    pose.stamp_ns = *stamp_ns;
    double values[7];
    for (int k = 0; k < 7; ++k) {
      if (!absl::SimpleAtod(fields[static_cast<size_t>(k) + 1], &values[k]) ||
          !std::isfinite(values[k])) {
        return absl::InvalidArgumentError(absl::StrCat(
            "line ", line_number, ": field ", k + 2, " \"", fields[static_cast<size_t>(k) + 1],
            "\" is not a finite number"));
      }
    }
    pose.position_in_world = Eigen::Vector3d(values[0], values[1], values[2]);
    const Eigen::Quaterniond q(values[6], values[3], values[4], values[5]);
    if (!(q.norm() > 1e-9)) {
      return absl::InvalidArgumentError(
          absl::StrCat("line ", line_number, ": zero quaternion"));
    }
    pose.world_from_body = q.normalized();
    trajectory.push_back(pose);
  }
  return trajectory;
}

absl::Status WriteTum(const std::string& path, const Trajectory& trajectory) {
  std::ofstream file(path, std::ios::binary | std::ios::trunc);
  if (!file) return absl::NotFoundError(absl::StrCat(path, ": cannot open for writing"));
  file << FormatTum(trajectory);
  file.close();
  if (!file) return absl::DataLossError(absl::StrCat(path, ": write failed"));
  return absl::OkStatus();
}

absl::StatusOr<Trajectory> ReadTum(const std::string& path) {
  absl::StatusOr<std::string> text = util::ReadFileToString(path);
  if (!text.ok()) return text.status();
  absl::StatusOr<Trajectory> trajectory = ParseTum(*text);
  if (!trajectory.ok()) {
    return absl::InvalidArgumentError(absl::StrCat(path, ": ", trajectory.status().message()));
  }
  return trajectory;
}

std::vector<StampMatch> MatchByStamp(const Trajectory& reference,
                                     const Trajectory& estimate,
                                     int64_t max_diff_ns) {
  const bool estimate_longer = estimate.size() > reference.size();
  const Trajectory& shorter = estimate_longer ? reference : estimate;
  const Trajectory& longer = estimate_longer ? estimate : reference;
  std::vector<StampMatch> matches;
  if (longer.empty()) return matches;
  const auto add = [&](size_t index_short, size_t index_long) {
    matches.push_back(estimate_longer ? StampMatch{index_short, index_long}
                                      : StampMatch{index_long, index_short});
  };

  bool sorted = true;
  for (size_t i = 1; i < longer.size() && sorted; ++i) {
    sorted = longer[i - 1].stamp_ns <= longer[i].stamp_ns;
  }
  constexpr int64_t kInfinity = std::numeric_limits<int64_t>::max();
  for (size_t i = 0; i < shorter.size(); ++i) {
    const int64_t stamp_ns = shorter[i].stamp_ns;
    if (!sorted) {
      // Linear search, the first of equal differences (numpy argmin).
      size_t best = 0;
      int64_t best_diff = kInfinity;
      for (size_t j = 0; j < longer.size(); ++j) {
        const int64_t diff = std::abs(longer[j].stamp_ns - stamp_ns);
        if (diff < best_diff) {
          best_diff = diff;
          best = j;
        }
      }
      if (best_diff <= max_diff_ns) add(i, best);
      continue;
    }
    if (stamp_ns < longer.front().stamp_ns - max_diff_ns ||
        stamp_ns > longer.back().stamp_ns + max_diff_ns) {
      continue;
    }
    // The first stamp greater than stamp_ns (searchsorted side="right"), clamped.
    size_t upper = static_cast<size_t>(
        std::upper_bound(longer.begin(),
                         longer.end(),
                         stamp_ns,
                         [](int64_t s, const StampedPose& pose) { return s < pose.stamp_ns; }) -
        longer.begin());
    upper = std::min(upper, longer.size() - 1);
    const int64_t diff_upper = longer[upper].stamp_ns - stamp_ns;
    const int64_t diff_lower = upper > 0 ? stamp_ns - longer[upper - 1].stamp_ns : kInfinity;
    if (diff_upper <= max_diff_ns && diff_upper < diff_lower) {
      add(i, upper);
    } else if (diff_lower <= max_diff_ns && diff_lower <= diff_upper) {
      add(i, upper - 1);
    }
  }
  return matches;
}

absl::Status AteOptions::Validate() const {
  if (!(max_time_diff_s >= 0.0 && max_time_diff_s <= 1e6)) {
    return absl::InvalidArgumentError(
        absl::StrCat("max_time_diff_s: ", max_time_diff_s, ", need 0 to 1e6"));
  }
  return absl::OkStatus();
}

absl::StatusOr<Eigen::Isometry3d> UmeyamaRigid(const std::vector<Eigen::Vector3d>& x,
                                               const std::vector<Eigen::Vector3d>& y) {
  if (x.empty() || x.size() != y.size()) {
    return absl::InvalidArgumentError(
        absl::StrCat("points: ", x.size(), " and ", y.size(), ", need equal and > 0"));
  }
  const double n = static_cast<double>(x.size());
  Eigen::Vector3d mean_x = Eigen::Vector3d::Zero();
  Eigen::Vector3d mean_y = Eigen::Vector3d::Zero();
  for (size_t i = 0; i < x.size(); ++i) {
    mean_x += x[i];
    mean_y += y[i];
  }
  mean_x /= n;
  mean_y /= n;
  Eigen::Matrix3d covariance = Eigen::Matrix3d::Zero();  // eq. 38
  for (size_t i = 0; i < x.size(); ++i) {
    covariance += (y[i] - mean_y) * (x[i] - mean_x).transpose();
  }
  covariance /= n;
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(covariance,
                                              Eigen::ComputeFullU | Eigen::ComputeFullV);
  int rank = 0;
  for (int k = 0; k < 3; ++k) {
    if (svd.singularValues()(k) > std::numeric_limits<double>::epsilon()) ++rank;
  }
  if (rank < 2) {
    return absl::FailedPreconditionError(
        absl::StrCat("degenerate covariance rank ", rank, ": points on a line or in one point"));
  }
  Eigen::Matrix3d s = Eigen::Matrix3d::Identity();  // eq. 43
  if (svd.matrixU().determinant() * svd.matrixV().determinant() < 0.0) s(2, 2) = -1.0;
  Eigen::Isometry3d y_from_x = Eigen::Isometry3d::Identity();
  y_from_x.linear() = svd.matrixU() * s * svd.matrixV().transpose();  // eq. 40
  y_from_x.translation() = mean_y - y_from_x.linear() * mean_x;      // eq. 41
  return y_from_x;
}

absl::StatusOr<AteResult> ComputeAte(const Trajectory& reference,
                                     const Trajectory& estimate,
                                     const AteOptions& options) {
  if (absl::Status status = options.Validate(); !status.ok()) return status;
  if (absl::Status status = CheckFinite(reference, "reference"); !status.ok()) return status;
  if (absl::Status status = CheckFinite(estimate, "estimate"); !status.ok()) return status;
  const int64_t max_diff_ns = static_cast<int64_t>(std::llround(options.max_time_diff_s * 1e9));
  const std::vector<StampMatch> matches = MatchByStamp(reference, estimate, max_diff_ns);
  if (matches.empty()) {
    return absl::NotFoundError(absl::StrCat("no matching timestamps between ",
                                            reference.size(), " reference and ",
                                            estimate.size(), " estimated poses within ",
                                            options.max_time_diff_s, " s"));
  }

  AteResult result;
  result.num_reference_poses = static_cast<int64_t>(reference.size());
  result.num_estimate_poses = static_cast<int64_t>(estimate.size());
  result.num_matched = static_cast<int64_t>(matches.size());
  std::vector<Eigen::Vector3d> reference_points;
  std::vector<Eigen::Vector3d> estimate_points;
  reference_points.reserve(matches.size());
  estimate_points.reserve(matches.size());
  for (const StampMatch& match : matches) {
    reference_points.push_back(reference[match.reference].position_in_world);
    estimate_points.push_back(estimate[match.estimate].position_in_world);
  }
  result.unaligned_errors_m.reserve(matches.size());
  for (size_t i = 0; i < matches.size(); ++i) {
    result.unaligned_errors_m.push_back((estimate_points[i] - reference_points[i]).norm());
  }
  result.unaligned = ComputeErrorStats(result.unaligned_errors_m);

  absl::StatusOr<Eigen::Isometry3d> alignment = UmeyamaRigid(estimate_points, reference_points);
  if (alignment.ok()) {
    result.has_alignment = true;
    result.reference_from_estimate = *alignment;
    result.aligned_errors_m.reserve(matches.size());
    for (size_t i = 0; i < matches.size(); ++i) {
      result.aligned_errors_m.push_back(
          (*alignment * estimate_points[i] - reference_points[i]).norm());
    }
    result.aligned = ComputeErrorStats(result.aligned_errors_m);
  } else {
    result.message = absl::StrCat("no alignment: ", alignment.status().message());
  }
  return result;
}

std::string AteResult::BriefReport() const {
  std::string report = absl::StrFormat(
      "ATE over %d matched poses (%d reference, %d estimated): rmse %.4f m, mean %.4f, "
      "median %.4f, max %.4f",
      num_matched,
      num_reference_poses,
      num_estimate_poses,
      unaligned.rmse_m,
      unaligned.mean_m,
      unaligned.median_m,
      unaligned.max_m);
  if (has_alignment) {
    absl::StrAppendFormat(&report,
                          "; SE(3)-aligned rmse %.4f m, mean %.4f, median %.4f, max %.4f",
                          aligned.rmse_m,
                          aligned.mean_m,
                          aligned.median_m,
                          aligned.max_m);
  } else {
    absl::StrAppend(&report, "; ", message);
  }
  return report;
}

}  // namespace semedge::eval
