#include "platform/outbox.h"

namespace speechmesh {

Outboxes::Outboxes(std::size_t threads, std::size_t bytes, std::size_t max_message)
    : scratch_(max_message), max_message_(max_message) {
  for (std::size_t k = 0; k < threads; ++k) rings_.push_back(std::make_unique<SpscRing<std::uint8_t>>(bytes));
}

bool Outboxes::Put(std::size_t k, std::string_view topic, std::span<const char> payload) {
  if (topic.size() + payload.size() > max_message_) return false;
  const Header h{static_cast<std::uint32_t>(topic.size()), static_cast<std::uint32_t>(payload.size())};
  const std::span<const std::uint8_t> parts[] = {
      {reinterpret_cast<const std::uint8_t*>(&h), sizeof h},
      {reinterpret_cast<const std::uint8_t*>(topic.data()), topic.size()},
      {reinterpret_cast<const std::uint8_t*>(payload.data()), payload.size()}};
  return rings_[k]->PushParts(parts);
}

void Outboxes::Notify() { wake_.Notify(); }

}  // namespace speechmesh
