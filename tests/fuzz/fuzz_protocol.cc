// Fuzz target: every protocol decoder on the same bytes. A DecodeError is the expected answer to bad
// input; anything else (a crash, a sanitizer report, another exception) is a finding.
#include <cstddef>
#include <cstdint>

#include "protocol/messages.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace speechmesh::protocol;
  const std::span<const std::uint8_t> bytes(data, size);
  try {
    DecodeIngest(bytes);
  } catch (const DecodeError&) {
  }
  try {
    DecodeControl(bytes);
  } catch (const DecodeError&) {
  }
  try {
    DecodeFrame(bytes);
  } catch (const DecodeError&) {
  }
  try {
    DecodeModelReply(bytes);
  } catch (const DecodeError&) {
  }
  try {
    DecodeDaemonStatus(bytes);
  } catch (const DecodeError&) {
  }
  try {
    DecodeReplyHeader(bytes);
  } catch (const DecodeError&) {
  }
  return 0;
}
