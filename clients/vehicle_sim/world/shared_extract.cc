#include "clients/vehicle_sim/world/shared_extract.h"

#include <cstdlib>

namespace semedge::vehicle_sim {

std::string VaduzExtractPath() {
  const char* env = std::getenv("SEMEDGE_SHARED_DIR");
  const std::string shared = env != nullptr ? env : SEMEDGE_SHARED_DIR_DEFAULT;
  return shared + "/data/osm/liechtenstein-2013-08-03.osm.pbf";
}

}  // namespace semedge::vehicle_sim
