// The ELAS options shared by the stereo subcommands (disparity, cloud).
#pragma once

#include <CLI/CLI.hpp>
#include <string>

#include "ts/kernels/stereo/elas.hpp"

namespace ts::app {

struct ElasOptions {
  std::string preset = "middlebury";
  int max_disparity = 255;
};

/// Adds --preset and --max-disparity to `sub` (defaults: the values already in `o`).
inline void add_elas_options(CLI::App& sub, ElasOptions& o) {
  sub.add_option("--preset", o.preset, "ELAS parameter set")
      ->check(CLI::IsMember({"robotics", "middlebury"}))
      ->capture_default_str();
  sub.add_option("--max-disparity", o.max_disparity, "Largest disparity searched (inclusive)")
      ->check(CLI::Range(10, 1023))
      ->capture_default_str();
}

/// The preset's parameters with the chosen disparity range.
[[nodiscard]] inline kernels::stereo::ElasParams elas_params_of(const ElasOptions& o) {
  auto p = kernels::stereo::elas_params(o.preset == "robotics" ? kernels::stereo::ElasPreset::robotics
                                                               : kernels::stereo::ElasPreset::middlebury);
  p.disp_max = o.max_disparity;
  return p;
}

}  // namespace ts::app
