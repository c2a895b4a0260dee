#include <catch2/catch.hpp>

#include "ts/io/can.hpp"
#include "ts/io/canopen.hpp"

using namespace ts::io::canopen;

TEST_CASE("NMT, SYNC and heartbeat frames", "[io][canopen]") {
  const can_frame start = nmt(NmtCommand::start, 3);
  CHECK(start.can_id == 0x000u);
  CHECK(start.can_dlc == 2);
  CHECK(start.data[0] == 0x01);
  CHECK(start.data[1] == 3);
  CHECK(ts::io::format_candump({1'000'000, "sim", nmt(NmtCommand::reset_node, 0)}) == "(0.001000) sim 000#8100");
  CHECK(sync_frame().can_id == 0x080u);
  CHECK(sync_frame().can_dlc == 0);
  can_frame hb{};
  hb.can_id = 0x702;
  hb.can_dlc = 1;
  hb.data[0] = 0x05;
  const auto h = parse_heartbeat(hb);
  REQUIRE(h.has_value());
  CHECK(h->node == 2);
  CHECK(h->state == NmtState::operational);
  CHECK(to_string(h->state) == "operational");
  hb.data[0] = 0x33;
  CHECK_FALSE(parse_heartbeat(hb).has_value());
  hb.can_id = 0x582;
  CHECK_FALSE(parse_heartbeat(hb).has_value());
  CHECK(tpdo(1, 5) == 0x185u);
  CHECK(rpdo(2, 5) == 0x305u);
}

TEST_CASE("EMCY frames decode with their meaning", "[io][canopen]") {
  can_frame f{};
  f.can_id = 0x081;
  f.can_dlc = 8;
  f.data[0] = 0x11;
  f.data[1] = 0x86;
  f.data[2] = 0x20;
  const auto e = parse_emcy(f);
  REQUIRE(e.has_value());
  CHECK(e->node == 1);
  CHECK(e->code == 0x8611);
  CHECK(describe_emcy(e->code) == "following error");
  CHECK(describe_emcy(0x2310) == "output current (overcurrent)");
  CHECK(describe_emcy(0x0000) == "error reset / no error");
  CHECK_FALSE(parse_emcy(sync_frame()).has_value());  // SYNC shares 0x080 without a node
}

TEST_CASE("SDO requests and responses", "[io][canopen]") {
  SECTION("expedited download of a controlword (2 bytes)") {
    const can_frame f = sdo_download_expedited(2, kControlword, 0, 0x0F, 2);
    CHECK(ts::io::format_candump({0, "sim", f}) == "(0.000000) sim 602#2B4060000F000000");
  }
  SECTION("responses") {
    can_frame r{};
    r.can_id = 0x582;
    r.can_dlc = 8;
    r.data[0] = 0x60;
    r.data[1] = 0x40;
    r.data[2] = 0x60;
    auto p = parse_sdo_response(r, 2);
    REQUIRE(p.has_value());
    CHECK(p->kind == SdoResponse::Kind::download_ack);
    CHECK(p->index == 0x6040);
    r.data[0] = 0x4B;  // expedited upload, 2 bytes
    r.data[1] = 0x41;
    r.data[4] = 0x37;
    r.data[5] = 0x06;
    r.data[6] = 0xFF;
    p = parse_sdo_response(r, 2);
    REQUIRE(p.has_value());
    CHECK(p->kind == SdoResponse::Kind::upload_expedited);
    CHECK(p->size == 2);
    CHECK(p->value == 0x0637);
    CHECK(drive_state(static_cast<std::uint16_t>(p->value)) == DriveState::operation_enabled);
    const can_frame abort = sdo_abort(2, 0x1234, 1, kAbortNoObject, true);
    p = parse_sdo_response(abort, 2);
    REQUIRE(p.has_value());
    CHECK(p->kind == SdoResponse::Kind::abort);
    CHECK(p->abort_code == 0x06020000u);
    CHECK(describe_sdo_abort(p->abort_code) == "object does not exist in the object dictionary");
    CHECK(describe_sdo_abort(kAbortTimeout) == "SDO protocol timed out");
    CHECK_FALSE(parse_sdo_response(abort, 3).has_value());  // another node's server
  }
  SECTION("segmented transfer frames") {
    const std::uint8_t data[7] = {'t', 'i', 's', 's', 'u', 'e', '-'};
    const can_frame seg = sdo_download_segment(4, data, 3, true, true);
    CHECK(seg.data[0] == (0x10 | (4 << 1) | 1));
    CHECK(seg.data[3] == 's');
    CHECK(sdo_download_initiate(4, 0x1008, 0, 12).data[4] == 12);
    CHECK(sdo_upload_segment_request(4, true).data[0] == 0x70);
    can_frame up{};
    up.can_id = 0x584;
    up.can_dlc = 8;
    up.data[0] = 0x10 | (2 << 1) | 1;  // toggle, 5 bytes used, last
    const auto p = parse_sdo_response(up, 4);
    REQUIRE(p.has_value());
    CHECK(p->kind == SdoResponse::Kind::upload_segment);
    CHECK(p->size == 5);
    CHECK(p->last);
    CHECK(p->toggle);
  }
}

TEST_CASE("CiA 402 power states and the enable sequence 0x06, 0x07, 0x0F", "[io][canopen][cia402]") {
  CHECK(drive_state(0x0250) == DriveState::switch_on_disabled);
  CHECK(drive_state(0x0231) == DriveState::ready_to_switch_on);
  CHECK(drive_state(0x0233) == DriveState::switched_on);
  CHECK(drive_state(0x0237) == DriveState::operation_enabled);
  CHECK(drive_state(0x0217) == DriveState::quick_stop_active);
  CHECK(drive_state(0x021F) == DriveState::fault_reaction_active);
  CHECK(drive_state(0x0218) == DriveState::fault);
  CHECK(to_string(DriveState::fault) == "fault");
  CHECK(next_controlword_towards_enabled(DriveState::switch_on_disabled) == controlword::kShutdown);
  CHECK(next_controlword_towards_enabled(DriveState::ready_to_switch_on) == controlword::kSwitchOn);
  CHECK(next_controlword_towards_enabled(DriveState::switched_on) == controlword::kEnableOperation);
  CHECK(next_controlword_towards_enabled(DriveState::fault) == controlword::kFaultReset);
  CHECK_FALSE(next_controlword_towards_enabled(DriveState::operation_enabled).has_value());
}
