// The text form of a query region that the HTTP API's parameters and
// semmapctl's options share: box=XMIN,YMIN,XMAX,YMAX, circle=X,Y,RADIUS,
// polygon=X1,Y1,X2,Y2,X3,Y3[,...] (metres, map frame; at most one) and the
// test centroid | intersects | within. One parser, so that both say the same
// about the same mistake.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "semmap/core/status.h"
#include "semmap/v1/types.pb.h"

namespace semmap::text {

struct RegionText {
  std::optional<std::string> box, circle, polygon, test;
  // How the options are spelt for messages: "" for box= and region_test=,
  // "--" for --box and --region-test.
  std::string prefix;
};

// Sets `filter`'s region from the text (none given: unchanged).
// INVALID_ARGUMENT naming the option for a malformed value, two regions, or
// a test without a region. The values themselves (finite, min <= max, a
// simple polygon) are the server's to check.
Status fillRegion(const RegionText& text, v1::ObjectFilter* filter);

// The comma-separated finite numbers of `text` (spaces around them allowed);
// INVALID_ARGUMENT "OPTION: expected SHAPE, got "TEXT"" otherwise.
StatusOr<std::vector<double>> numbers(const std::string& text, const std::string& option, const std::string& shape);

}  // namespace semmap::text
