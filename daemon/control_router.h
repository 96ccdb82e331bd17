// The control endpoint's envelope: a ROUTER socket that speaks REQ/REP's ([routing id, empty, request] in,
// [routing id, empty, reply] out), so that any REQ client talks to it as to a REP socket and no peer can
// wedge it by sending half a conversation. The daemon's and the proxy's control loops share it.
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <span>
#include <string>
#include <zmq.hpp>

namespace speechmesh::daemon {

// Answers every request waiting on `router` (without blocking): `handle` turns a one-part request into its
// reply. A request that is not [envelope, empty, one part] calls `bad` with what was wrong; it is answered
// with an error when it has an envelope to answer to, else dropped. Returns the requests read.
int AnswerPendingRequests(zmq::socket_t& router,
                          const std::function<std::string(std::span<const std::uint8_t>)>& handle,
                          const std::function<void(const std::string&)>& bad);

// The control thread: answers requests on `router` as they come (polling every 50 ms) until `stop`.
void ServeRequests(zmq::socket_t& router, const std::atomic<bool>& stop,
                   const std::function<std::string(std::span<const std::uint8_t>)>& handle,
                   const std::function<void(const std::string&)>& bad);

}  // namespace speechmesh::daemon
