#pragma once

// NOTIFY channels between the services (payloads described at each).

namespace semedge::db {

// A processing tile published a new map version (services/reconstruct/tile_publisher.h);
// the payload is "z/x/y/version". The tile server's cache listens.
inline constexpr char kPublishChannel[] = "semedge_publish";

}  // namespace semedge::db
