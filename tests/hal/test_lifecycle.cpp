#include <catch2/catch.hpp>
#include <string>

#include "ts/hal/lifecycle.hpp"

using ts::hal::Lifecycle;
using ts::hal::LifecycleState;

TEST_CASE("Lifecycle allows only the documented transitions", "[hal][lifecycle]") {
  Lifecycle lc;
  CHECK(lc.state() == LifecycleState::unconfigured);
  CHECK_FALSE(lc.can_read().is_ok());
  CHECK_FALSE(lc.can_activate().is_ok());
  CHECK_FALSE(lc.can_command().is_ok());
  REQUIRE(lc.can_configure().is_ok());
  lc.commit(LifecycleState::inactive);

  CHECK(lc.can_read().is_ok());
  CHECK_FALSE(lc.can_command().is_ok());
  CHECK_FALSE(lc.can_configure().is_ok());
  CHECK_FALSE(lc.can_deactivate().is_ok());
  REQUIRE(lc.can_activate().is_ok());
  lc.commit(LifecycleState::active);

  CHECK(lc.can_read().is_ok());
  CHECK(lc.can_command().is_ok());
  REQUIRE(lc.can_deactivate().is_ok());
  lc.commit(LifecycleState::inactive);
  lc.commit(LifecycleState::finalized);
  CHECK_FALSE(lc.can_read().is_ok());
  CHECK_FALSE(lc.can_activate().is_ok());
  CHECK_FALSE(lc.can_configure().is_ok());
}

TEST_CASE("Refused transitions say what and in which state", "[hal][lifecycle]") {
  Lifecycle lc;
  const auto s = lc.can_command();
  CHECK(std::string(s.reason()) == "a command is not allowed in state unconfigured");
  CHECK(ts::hal::to_string(LifecycleState::finalized) == "finalized");
}
