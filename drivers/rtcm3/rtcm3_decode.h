// Pure RTCM 3 message decoders: one payload (message number first) -> one typed message.
#pragma once

#include <cstdint>
#include <span>

#include "core/time/gnss_time.h"
#include "drivers/rtcm3/rtcm3_messages.h"

namespace canyon::rtcm3 {

enum class DecodeStatus : std::uint8_t {
  kOk,
  kShort,    // payload shorter than the message definition needs
  kInvalid,  // fields out of their defined range (e.g. more than 64 MSM cells)
};

// The instant week/day numbers are resolved against (the caller's approximate GPST; the parser
// moves it along with each decoded epoch).
struct TimeReference {
  GnssTime t;
  bool known = false;
};

// Message number (DF002) of a payload, 0 when it is shorter than 12 bits.
int message_number(std::span<const std::uint8_t> payload);

DecodeStatus decode_msm(std::span<const std::uint8_t> payload, const TimeReference& ref,
                        MsmMessage* out);
DecodeStatus decode_station_arp(std::span<const std::uint8_t> payload, StationArp* out);
DecodeStatus decode_descriptor(std::span<const std::uint8_t> payload, Descriptor* out);
// 1019 (GPS), 1042 (BDS), 1044 (QZSS), 1045 (GAL F/NAV), 1046 (GAL I/NAV).
DecodeStatus decode_kepler(std::span<const std::uint8_t> payload, const TimeReference& ref,
                           KeplerMessage* out);
DecodeStatus decode_glonass_eph(std::span<const std::uint8_t> payload, const TimeReference& ref,
                                GlonassMessage* out);
DecodeStatus decode_glonass_biases(std::span<const std::uint8_t> payload, GlonassBiases* out);

// Epoch-time resolution (pure, tested): the instant nearest to `ref` with the given time of
// week/day. GPS/GAL/QZS TOW in ms; BDT TOW in ms (BDT = GPST - 14 s); GLONASST time of day in
// ms (GLONASST = UTC + 3 h, so leap seconds apply).
GnssTime resolve_gps_tow_ms(GnssTime ref, std::uint32_t tow_ms);
GnssTime resolve_bdt_tow_ms(GnssTime ref, std::uint32_t tow_ms);
GnssTime resolve_glonass_tod_ms(GnssTime ref, std::uint32_t tod_ms);

// Minimum lock time in ms that an MSM lock-time indicator stands for: DF402 (4 bits, MSM1-5)
// and DF407 (10 bits with extended range and resolution, MSM6/7).
std::uint32_t lock_time_ms_df402(unsigned indicator);
std::uint32_t lock_time_ms_df407(unsigned indicator);

// URA index (GPS/QZS/BDS) -> metres, SISA index (Galileo) -> metres (-1 for "no accuracy
// prediction available"), as RINEX writes them.
double ura_m(int index);
double sisa_m(int index);

}  // namespace canyon::rtcm3
