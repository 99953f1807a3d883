#include "gps/live/live_farm.h"

#include <utility>

namespace gps::live {

void LiveFarm::Publish(FarmSnapshot snapshot) {
  auto next = std::make_shared<FarmSnapshot>(std::move(snapshot));
  std::shared_ptr<const FarmSnapshot> previous;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    next->sequence = ++sequence_;
    previous = std::move(latest_);
    latest_ = std::move(next);
  }
  // `previous` is freed here, outside the lock.
}

std::shared_ptr<const FarmSnapshot> LiveFarm::Latest() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return latest_;
}

}  // namespace gps::live
