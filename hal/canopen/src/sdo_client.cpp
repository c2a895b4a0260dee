#include "ts/hal/canopen/sdo_client.hpp"

#include <algorithm>
#include <cstring>
#include <ctime>
#include <stdexcept>
#include <string>

#include "ts/core/monotonic.hpp"

namespace ts::hal::canopen {
namespace co = io::canopen;

SdoClient::SdoClient(io::CanSocket& bus, int node, std::int64_t timeout_ns)
    : bus_(bus), node_(node), timeout_ns_(timeout_ns) {
  if (!co::valid_node(node)) {
    throw std::invalid_argument("SdoClient: node id " + std::to_string(node) + " is outside 1..127");
  }
}

SdoClient::Wait SdoClient::await(co::SdoResponse& r) {
  const std::int64_t deadline = monotonic_ns() + timeout_ns_;
  for (;;) {
    const std::int64_t left = deadline - monotonic_ns();
    if (left <= 0) {
      return Wait::timeout;
    }
    can_frame f{};
    const int n = bus_.receive(f, nullptr, left);
    if (n < 0) {
      return Wait::io_error;
    }
    if (n == 0) {
      return Wait::timeout;
    }
    if (const auto p = co::parse_sdo_response(f, node_)) {
      r = *p;
      return r.kind == co::SdoResponse::Kind::abort ? Wait::aborted : Wait::ok;
    }
    if (other_) {
      other_(f);
    }
  }
}

Status SdoClient::fail(const char* what, std::uint16_t index, std::uint8_t sub, Wait w, const co::SdoResponse& r) {
  if (w == Wait::timeout) {
    last_abort_ = co::kAbortTimeout;
    (void)bus_.send(co::sdo_abort(node_, index, sub, co::kAbortTimeout, false));
    return Status::error(
        "node %d: SDO %s of 0x%04X:%u: no answer within %.0f ms (is the drive powered and "
        "on the bus at this node id?)",
        node_, what, index, sub, static_cast<double>(timeout_ns_) * 1e-6);
  }
  if (w == Wait::io_error) {
    last_abort_ = co::kAbortGeneral;
    return Status::deactivate("node %d: SDO %s of 0x%04X:%u: the CAN link failed", node_, what, index, sub);
  }
  last_abort_ = r.kind == co::SdoResponse::Kind::abort ? r.abort_code : co::kAbortGeneral;
  const std::string text = co::describe_sdo_abort(last_abort_);
  return Status::error("node %d: SDO %s of 0x%04X:%u aborted with 0x%08X (%s)", node_, what, index, sub, last_abort_,
                       text.c_str());
}

Status SdoClient::write(std::uint16_t index, std::uint8_t sub, std::uint32_t value, int bytes) {
  if (bytes < 1 || bytes > 4) {
    return Status::error("node %d: SDO write of 0x%04X:%u: %d bytes is not 1..4", node_, index, sub, bytes);
  }
  if (bus_.send(co::sdo_download_expedited(node_, index, sub, value, bytes)) != 0) {
    return fail("write", index, sub, Wait::io_error, {});
  }
  co::SdoResponse r;
  const Wait w = await(r);
  if (w != Wait::ok || r.kind != co::SdoResponse::Kind::download_ack || r.index != index || r.sub != sub) {
    return fail("write", index, sub, w == Wait::ok ? Wait::aborted : w, r);
  }
  last_abort_ = 0;
  return Status::ok();
}

Status SdoClient::write_bytes(std::uint16_t index, std::uint8_t sub, std::span<const std::uint8_t> data) {
  if (data.size() <= 4) {
    std::uint32_t v = 0;
    for (std::size_t i = 0; i < data.size(); ++i) {
      v |= static_cast<std::uint32_t>(data[i]) << (8 * i);
    }
    return write(index, sub, v, std::max<int>(1, static_cast<int>(data.size())));
  }
  if (bus_.send(co::sdo_download_initiate(node_, index, sub, static_cast<std::uint32_t>(data.size()))) != 0) {
    return fail("write", index, sub, Wait::io_error, {});
  }
  co::SdoResponse r;
  Wait w = await(r);
  if (w != Wait::ok || r.kind != co::SdoResponse::Kind::download_ack) {
    return fail("write", index, sub, w == Wait::ok ? Wait::aborted : w, r);
  }
  bool toggle = false;
  for (std::size_t pos = 0; pos < data.size(); pos += 7) {
    const int n = static_cast<int>(std::min<std::size_t>(7, data.size() - pos));
    const bool last = pos + 7 >= data.size();
    if (bus_.send(co::sdo_download_segment(node_, data.data() + pos, n, toggle, last)) != 0) {
      return fail("write", index, sub, Wait::io_error, {});
    }
    w = await(r);
    if (w != Wait::ok || r.kind != co::SdoResponse::Kind::download_segment_ack || r.toggle != toggle) {
      return fail("write", index, sub, w == Wait::ok ? Wait::aborted : w, r);
    }
    toggle = !toggle;
  }
  last_abort_ = 0;
  return Status::ok();
}

Status SdoClient::read(std::uint16_t index, std::uint8_t sub, std::vector<std::uint8_t>& out) {
  out.clear();
  if (bus_.send(co::sdo_upload_initiate(node_, index, sub)) != 0) {
    return fail("read", index, sub, Wait::io_error, {});
  }
  co::SdoResponse r;
  Wait w = await(r);
  if (w != Wait::ok) {
    return fail("read", index, sub, w, r);
  }
  if (r.kind == co::SdoResponse::Kind::upload_expedited) {
    for (std::uint32_t i = 0; i < r.size; ++i) {
      out.push_back(static_cast<std::uint8_t>(r.value >> (8 * i)));
    }
    last_abort_ = 0;
    return Status::ok();
  }
  if (r.kind != co::SdoResponse::Kind::upload_segmented) {
    return fail("read", index, sub, Wait::aborted, r);
  }
  const std::uint32_t expected = r.size;
  bool toggle = false;
  for (int guard = 0; guard < 100000; ++guard) {
    if (bus_.send(co::sdo_upload_segment_request(node_, toggle)) != 0) {
      return fail("read", index, sub, Wait::io_error, {});
    }
    w = await(r);
    if (w != Wait::ok || r.kind != co::SdoResponse::Kind::upload_segment || r.toggle != toggle) {
      if (w == Wait::ok && r.kind == co::SdoResponse::Kind::upload_segment) {
        (void)bus_.send(co::sdo_abort(node_, index, sub, co::kAbortToggle, false));
        last_abort_ = co::kAbortToggle;
        return Status::error("node %d: SDO read of 0x%04X:%u: toggle bit not alternated", node_, index, sub);
      }
      return fail("read", index, sub, w == Wait::ok ? Wait::aborted : w, r);
    }
    out.insert(out.end(), r.data, r.data + r.size);
    if (r.last) {
      if (expected != 0 && out.size() != expected) {
        last_abort_ = co::kAbortGeneral;
        return Status::error("node %d: SDO read of 0x%04X:%u: %zu bytes received, %u announced", node_, index, sub,
                             out.size(), expected);
      }
      last_abort_ = 0;
      return Status::ok();
    }
    toggle = !toggle;
  }
  return Status::error("node %d: SDO read of 0x%04X:%u never ended", node_, index, sub);
}

Status SdoClient::read_u32(std::uint16_t index, std::uint8_t sub, std::uint32_t& value) {
  std::vector<std::uint8_t> bytes;
  const Status s = read(index, sub, bytes);
  if (!s.is_ok()) {
    return s;
  }
  if (bytes.empty() || bytes.size() > 4) {
    return Status::error("node %d: 0x%04X:%u holds %zu bytes, not an integer of 1..4", node_, index, sub, bytes.size());
  }
  value = 0;
  for (std::size_t i = 0; i < bytes.size(); ++i) {
    value |= static_cast<std::uint32_t>(bytes[i]) << (8 * i);
  }
  return Status::ok();
}

}  // namespace ts::hal::canopen
