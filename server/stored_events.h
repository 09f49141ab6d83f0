// The change events and subscription transitions of a map as its store
// keeps them (live_map.cpp).
#pragma once

#include "event_log.h"
#include "semmap/storage/map_store.h"

namespace semmap::server {

ChangeEvent fromStored(storage::StoredChange c);
SubscriptionTransition fromStored(storage::StoredTransition t);

}  // namespace semmap::server
