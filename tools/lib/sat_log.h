// Per-satellite, per-epoch CSV log (one row per SatReport) with an extensible column set.
#pragma once

#include <functional>
#include <ostream>
#include <string>
#include <vector>

#include "core/gnss/solution.h"

namespace canyon {

// One CSV column: its header name and how to print its value for a satellite of an epoch. Later
// stages (NLOS classifier, corrected delay, ...) append their own columns after the defaults, so
// the first ten columns stay stable for every consumer.
// `t` is the epoch's receiver time tag: a failed epoch's solution carries no trustworthy time.
struct SatLogColumn {
  std::string name;
  std::function<std::string(GnssTime t, const PositionSolution& epoch, const SatReport& sat)> value;
};

// week,tow,sat,el_deg,az_deg,cn0_dbhz,residual_m,weight,used,reason
std::vector<SatLogColumn> default_sat_log_columns();
// The defaults plus what the estimator interface reports for every stage: los_class (unknown,
// los, nlos, cnlos, fnlos) and nlos_delay_m (empty when none).
std::vector<SatLogColumn> estimator_sat_log_columns();

// The header line (with '\n') and the rows of one epoch, for callers that own the stream.
std::string sat_log_header(const std::vector<SatLogColumn>& columns = default_sat_log_columns());
std::string format_sat_log_rows(
    GnssTime t, const PositionSolution& epoch,
    const std::vector<SatLogColumn>& columns = default_sat_log_columns());

class SatLogWriter {
 public:
  // Writes the header line at once. `out` must outlive the writer.
  explicit SatLogWriter(std::ostream& out,
                        std::vector<SatLogColumn> columns = default_sat_log_columns());

  // One row per satellite report of the epoch (also epochs without a position: their reports
  // say why each satellite was unusable).
  void write(GnssTime t, const PositionSolution& epoch);
  std::size_t rows_written() const { return rows_; }

 private:
  std::ostream& out_;
  std::vector<SatLogColumn> columns_;
  std::size_t rows_ = 0;
};

}  // namespace canyon
