// Satellite CSV log writer.
#include "tools/lib/sat_log.h"

#include <cmath>
#include <cstdio>

namespace canyon {
namespace {

constexpr double kRadToDeg = 180.0 / 3.14159265358979323846;

// Fixed decimals; NaN/inf (residual not computed) as an empty field, which CSV readers take as
// missing rather than as the string "nan".
std::string number(double v, int decimals) {
  if (!std::isfinite(v)) return "";
  char buf[48];
  std::snprintf(buf, sizeof(buf), "%.*f", decimals, v);
  return buf;
}

// "G05"; an RTK-LIO landmark entry "L01".
std::string sat_name(const SatReport& s) {
  if (s.kind != SatKind::kLandmark) return s.sat.to_string();
  char buf[8];
  std::snprintf(buf, sizeof(buf), "L%02u", static_cast<unsigned>(s.sat.prn));
  return buf;
}

}  // namespace

std::vector<SatLogColumn> default_sat_log_columns() {
  return {
      {"week", [](GnssTime t, const PositionSolution&,
                  const SatReport&) { return std::to_string(t.week()); }},
      {"tow",
       [](GnssTime t, const PositionSolution&, const SatReport&) { return number(t.tow_s(), 3); }},
      {"sat", [](GnssTime, const PositionSolution&, const SatReport& s) { return sat_name(s); }},
      {"el_deg", [](GnssTime, const PositionSolution&,
                    const SatReport& s) { return number(s.el_rad * kRadToDeg, 2); }},
      {"az_deg", [](GnssTime, const PositionSolution&,
                    const SatReport& s) { return number(s.az_rad * kRadToDeg, 2); }},
      {"cn0_dbhz",
       [](GnssTime, const PositionSolution&, const SatReport& s) { return number(s.cn0_dbhz, 1); }},
      {"residual_m", [](GnssTime, const PositionSolution&,
                        const SatReport& s) { return number(s.residual_m, 3); }},
      {"weight",
       [](GnssTime, const PositionSolution&, const SatReport& s) {
         char buf[32];
         std::snprintf(buf, sizeof(buf), "%.6g", s.weight);
         return std::string(buf);
       }},
      {"used", [](GnssTime, const PositionSolution&,
                  const SatReport& s) { return std::string(s.used ? "1" : "0"); }},
      {"reason", [](GnssTime, const PositionSolution&,
                    const SatReport& s) { return std::string(to_string(s.reason)); }},
  };
}

std::vector<SatLogColumn> estimator_sat_log_columns() {
  std::vector<SatLogColumn> c = default_sat_log_columns();
  c.push_back({"los_class", [](GnssTime, const PositionSolution&, const SatReport& s) {
                 return std::string(to_string(s.los_class));
               }});
  c.push_back({"nlos_delay_m", [](GnssTime, const PositionSolution&, const SatReport& s) {
                 return number(s.nlos_delay_m, 3);
               }});
  return c;
}

std::string sat_log_header(const std::vector<SatLogColumn>& columns) {
  std::string out;
  for (std::size_t i = 0; i < columns.size(); ++i) {
    if (i) out += ',';
    out += columns[i].name;
  }
  out += '\n';
  return out;
}

std::string format_sat_log_rows(GnssTime t, const PositionSolution& epoch,
                                const std::vector<SatLogColumn>& columns) {
  std::string out;
  for (const SatReport& sat : epoch.sats) {
    for (std::size_t i = 0; i < columns.size(); ++i) {
      if (i) out += ',';
      out += columns[i].value(t, epoch, sat);
    }
    out += '\n';
  }
  return out;
}

SatLogWriter::SatLogWriter(std::ostream& out, std::vector<SatLogColumn> columns)
    : out_(out), columns_(std::move(columns)) {
  out_ << sat_log_header(columns_);
}

void SatLogWriter::write(GnssTime t, const PositionSolution& epoch) {
  out_ << format_sat_log_rows(t, epoch, columns_);
  rows_ += epoch.sats.size();
}

}  // namespace canyon
