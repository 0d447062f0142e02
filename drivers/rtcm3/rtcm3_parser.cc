// RTCM 3 parser: routes framed payloads to the message decoders and the epoch builder.
#include "drivers/rtcm3/rtcm3_parser.h"

#include "drivers/rtcm3/rtcm3_signals.h"

namespace canyon::rtcm3 {

void Parser::feed(std::span<const std::byte> data) {
  framer_.feed(data, [this](std::span<const std::uint8_t> payload) { on_frame(payload); });
}

void Parser::finish() {
  if (obs_.flush()) sink_->on_epoch(obs_.epoch());
}

void Parser::count(DecodeStatus status) {
  ParserStats& s = framer_.stats();
  switch (status) {
    case DecodeStatus::kOk:
      ++s.decoded;
      break;
    case DecodeStatus::kShort:
      ++s.short_payload;
      break;
    case DecodeStatus::kInvalid:
      ++s.unknown;
      break;
  }
}

void Parser::on_frame(std::span<const std::uint8_t> payload) {
  const int type = message_number(payload);
  const auto msm_sys = msm_constellation(type);
  if (msm_sys && msm_level(type) >= 4) {
    const DecodeStatus st = decode_msm(payload, ref_, &msm_);
    count(st);
    if (st != DecodeStatus::kOk) return;
    if (msm_.header.time_resolved) ref_.t = msm_.header.time;
    sink_->on_msm(msm_);
    obs_.add(msm_, [this](const ObsEpoch& epoch) { sink_->on_epoch(epoch); });
    return;
  }
  switch (type) {
    case 1005:
    case 1006: {
      StationArp arp;
      const DecodeStatus st = decode_station_arp(payload, &arp);
      count(st);
      if (st == DecodeStatus::kOk) sink_->on_station(arp);
      return;
    }
    case 1007:
    case 1008:
    case 1033: {
      const DecodeStatus st = decode_descriptor(payload, &descriptor_);
      count(st);
      if (st == DecodeStatus::kOk) sink_->on_descriptor(descriptor_);
      return;
    }
    case 1019:
    case 1042:
    case 1044:
    case 1045:
    case 1046: {
      const DecodeStatus st = decode_kepler(payload, ref_, &kepler_);
      count(st);
      if (st != DecodeStatus::kOk) return;
      // Galileo and BeiDou weeks are unambiguous: they can seed an unknown reference.
      if (!ref_.known && kepler_.time_resolved) ref_ = TimeReference{kepler_.eph.toe, true};
      sink_->on_kepler(kepler_);
      return;
    }
    case 1020: {
      const DecodeStatus st = decode_glonass_eph(payload, ref_, &glonass_);
      count(st);
      if (st != DecodeStatus::kOk) return;
      obs_.set_glonass_channel(glonass_.eph.sat.prn, glonass_.eph.freq_channel);
      sink_->on_glonass(glonass_);
      return;
    }
    case 1230: {
      GlonassBiases b;
      const DecodeStatus st = decode_glonass_biases(payload, &b);
      count(st);
      if (st == DecodeStatus::kOk) sink_->on_glonass_biases(b);
      return;
    }
    default:
      ++framer_.stats().unknown;
      sink_->on_other(type, payload);
      return;
  }
}

}  // namespace canyon::rtcm3
