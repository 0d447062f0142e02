// RINEX 2.10/2.11/3.0x observation reader: header, per-system column layout and epoch records.
#include "core/gnss/rinex.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <new>
#include <optional>
#include <utility>

#include "core/gnss/rinex_text.h"

namespace canyon {

using rinex_text::column;
using rinex_text::excerpt;
using rinex_text::Field;
using rinex_text::has_label;
using rinex_text::is_blank;
using rinex_text::LineCursor;
using rinex_text::parse_int;
using rinex_text::parse_real;
using rinex_text::trim;
using rinex_text::where;

namespace {

constexpr int kMaxObsTypes = 96;  // per system; real receivers write fewer than 40
constexpr std::size_t kMaxWarnings = 200;
constexpr int kSystemCount = 7;  // Constellation values
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr std::string_view kSystemLetters = "GRECJSI";

enum class Kind : std::int8_t { kIgnore, kCode, kPhase, kDoppler, kSnr };

int system_index(char letter) {
  const auto c = constellation_from_letter(letter);
  return c ? static_cast<int>(*c) : -1;
}

Kind kind_of(char type_letter) {
  switch (type_letter) {
    case 'C':
    case 'P':
      return Kind::kCode;
    case 'L':
      return Kind::kPhase;
    case 'D':
      return Kind::kDoppler;
    case 'S':
      return Kind::kSnr;
    default:
      return Kind::kIgnore;  // Septentrio "X1" channel numbers and anything unknown
  }
}

}  // namespace

struct RinexObsLayout {
  struct Column {
    Kind kind = Kind::kIgnore;
    std::int8_t slot = -1;  // fixed signal slot; -1 = chosen per satellite (RINEX 2 L/D/S)
    std::uint8_t band = 0;
    double scale = 1.0;  // SYS / SCALE FACTOR divisor
  };
  struct System {
    std::vector<Column> columns;
    std::vector<std::array<char, 3>> slot_codes;  // sorted by band, then header order
    // RINEX 2: per band, the slots an L/D/S column may join, most preferred first.
    std::array<std::vector<std::uint8_t>, 10> band_candidates;  // slot indices
  };
  struct Scale {
    int system = 0;
    std::string type;  // empty = every type of the system
    double factor = 1.0;
  };
  double version = 0.0;
  std::vector<std::string> v2_types;  // RINEX 2 types as written ("C1", "P2")
  std::vector<Scale> scales;
  std::array<System, kSystemCount> systems;
  // Systems already warned about (no obs types, too many signals); shared by reader copies.
  mutable std::uint32_t warned_no_types = 0;
  mutable std::uint32_t warned_overflow = 0;
};

namespace {

using Layout = RinexObsLayout;

// RINEX 2 code attribute for a C/P column (RINEX 3 letter), 0 when there is none.
char v2_code_attribute(Constellation sys, char type, int band) {
  if (type == 'P') {
    if (band != 1 && band != 2) return 0;
    return sys == Constellation::kGlonass ? 'P' : 'W';
  }
  if (sys == Constellation::kBeidou) return 'I';
  if (band == 1) return sys == Constellation::kGalileo ? 'X' : 'C';
  if (band == 2) return sys == Constellation::kGlonass ? 'C' : 'X';
  return 'X';
}

// Attribute of an L/D/S column whose band has no pseudorange column to join.
char v2_default_attribute(Constellation sys, int band) {
  if (sys == Constellation::kBeidou) return 'I';
  if (band == 1) return sys == Constellation::kGalileo ? 'X' : 'C';
  if (band == 2) {
    if (sys == Constellation::kGps) return 'W';
    if (sys == Constellation::kGlonass) return 'P';
  }
  return 'X';
}

// RINEX 2.12 BeiDou "1"/"2" both mean B1, stored as band 2 like RINEX 3.03+.
int v2_band(Constellation sys, int digit) {
  if (sys == Constellation::kBeidou && digit == 1) return 2;
  return digit;
}

// Preference of a code attribute for phase in its band (lower first): L1 follows C/A, L2 the
// P(Y)/semi-codeless tracking when present.
int v2_preference(int band, char attr) {
  if (band == 1) return attr == 'C' ? 0 : 1;
  if (band == 2) return (attr == 'W' || attr == 'P') ? 0 : 1;
  return 0;
}

int find_slot(const Layout::System& s, std::array<char, 3> code) {
  for (std::size_t i = 0; i < s.slot_codes.size(); ++i) {
    if (s.slot_codes[i] == code) return static_cast<int>(i);
  }
  return -1;
}

double scale_for(const Layout& layout, int sys, std::string_view type) {
  for (const Layout::Scale& sc : layout.scales) {
    if (sc.system == sys && (sc.type.empty() || sc.type == type)) return sc.factor;
  }
  return 1.0;
}

void sort_slots_by_band(Layout::System* s) {
  std::stable_sort(s->slot_codes.begin(), s->slot_codes.end(),
                   [](const auto& a, const auto& b) { return a[0] < b[0]; });
}

// Column map of one system of a RINEX 3 file; also remaps BeiDou B1I (C1I in 3.02) to band 2.
void build_v3_system(Layout* layout, int sys, const std::vector<std::string>& types) {
  Layout::System& s = layout->systems[sys];
  s = Layout::System{};
  const bool beidou = sys == static_cast<int>(Constellation::kBeidou);
  std::vector<std::array<char, 3>> codes(types.size(), std::array<char, 3>{});
  for (std::size_t i = 0; i < types.size(); ++i) {
    const std::string& t = types[i];
    if (t.size() != 3 || kind_of(t[0]) == Kind::kIgnore || t[0] == 'P') continue;
    if (t[1] < '1' || t[1] > '9') continue;
    char band = t[1];
    const char attr = t[2];
    // 3.02 numbers B1 as band 1; 3.04 uses band 1 for B1C (D/P/X), so only I/Q move there.
    if (beidou && band == '1' && (layout->version < 3.025 || attr == 'I' || attr == 'Q')) {
      band = '2';
    }
    codes[i] = {band, attr, '\0'};
    if (find_slot(s, codes[i]) < 0) s.slot_codes.push_back(codes[i]);
  }
  sort_slots_by_band(&s);
  s.columns.resize(types.size());
  for (std::size_t i = 0; i < types.size(); ++i) {
    if (codes[i][0] == 0) continue;
    Layout::Column& c = s.columns[i];
    c.kind = kind_of(types[i][0]);
    c.slot = static_cast<std::int8_t>(find_slot(s, codes[i]));
    c.band = static_cast<std::uint8_t>(codes[i][0] - '0');
    c.scale = scale_for(*layout, sys, types[i]);
  }
}

// Column map of one system of a RINEX 2 file, and the RINEX 3 names of its types.
void build_v2_system(Layout* layout, int sys, std::vector<std::string>* names) {
  Layout::System& s = layout->systems[sys];
  s = Layout::System{};
  const auto csys = static_cast<Constellation>(sys);
  const std::vector<std::string>& types = layout->v2_types;
  std::vector<std::array<char, 3>> codes(types.size(), std::array<char, 3>{});
  std::array<bool, 10> floating_band{};
  for (std::size_t i = 0; i < types.size(); ++i) {
    const std::string& t = types[i];
    if (t.size() != 2 || kind_of(t[0]) == Kind::kIgnore || t[1] < '1' || t[1] > '9') continue;
    const int band = v2_band(csys, t[1] - '0');
    if (kind_of(t[0]) != Kind::kCode) {
      floating_band[band] = true;
      codes[i] = {static_cast<char>('0' + band), 0, 0};
      continue;
    }
    const char attr = v2_code_attribute(csys, t[0], band);
    if (attr == 0) continue;
    codes[i] = {static_cast<char>('0' + band), attr, '\0'};
    if (find_slot(s, codes[i]) < 0) s.slot_codes.push_back(codes[i]);
  }
  for (int band = 1; band <= 9; ++band) {
    if (!floating_band[band]) continue;
    bool any = false;
    for (const auto& code : s.slot_codes) any = any || code[0] == '0' + band;
    if (!any) {
      s.slot_codes.push_back(
          {static_cast<char>('0' + band), v2_default_attribute(csys, band), '\0'});
    }
  }
  sort_slots_by_band(&s);
  for (int band = 1; band <= 9; ++band) {
    std::vector<std::uint8_t>& cand = s.band_candidates[band];
    for (std::size_t j = 0; j < s.slot_codes.size(); ++j) {
      if (s.slot_codes[j][0] == '0' + band) cand.push_back(static_cast<std::uint8_t>(j));
    }
    std::stable_sort(cand.begin(), cand.end(), [&](std::uint8_t a, std::uint8_t b) {
      return v2_preference(band, s.slot_codes[a][1]) < v2_preference(band, s.slot_codes[b][1]);
    });
  }
  s.columns.resize(types.size());
  names->clear();
  for (std::size_t i = 0; i < types.size(); ++i) {
    Layout::Column& c = s.columns[i];
    if (codes[i][0] == 0) {
      names->push_back(types[i]);
      continue;
    }
    c.kind = kind_of(types[i][0]);
    c.band = static_cast<std::uint8_t>(codes[i][0] - '0');
    std::array<char, 3> name_code = codes[i];
    if (codes[i][1] != 0) {
      c.slot = static_cast<std::int8_t>(find_slot(s, codes[i]));
    } else {
      name_code = s.slot_codes[s.band_candidates[c.band].front()];
    }
    const char letter = c.kind == Kind::kCode ? 'C' : types[i][0];
    names->push_back(std::string{letter, name_code[0], name_code[1]});
  }
}

std::shared_ptr<const Layout> build_layout(RinexObsHeader* h, std::vector<std::string> v2_types,
                                           std::vector<Layout::Scale> scales) {
  auto layout = std::make_shared<Layout>();
  layout->version = h->version;
  layout->v2_types = std::move(v2_types);
  layout->scales = std::move(scales);
  if (h->version < 3.0) {
    std::vector<std::string> names;
    for (int sys = 0; sys < kSystemCount; ++sys) {
      build_v2_system(layout.get(), sys, &names);
      const char letter = kSystemLetters[static_cast<std::size_t>(sys)];
      const bool listed = h->system == 'M' ? letter != 'I' : h->system == letter;
      h->obs_types[static_cast<unsigned char>(letter)] =
          listed ? names : std::vector<std::string>{};
    }
  } else {
    for (int sys = 0; sys < kSystemCount; ++sys) {
      const char letter = kSystemLetters[static_cast<std::size_t>(sys)];
      build_v3_system(layout.get(), sys, h->obs_types[static_cast<unsigned char>(letter)]);
    }
  }
  return layout;
}

TimeSystem time_system_from_name(std::string_view name, char file_system) {
  if (name == "GPS") return TimeSystem::kGpst;
  if (name == "GLO") return TimeSystem::kUtc;  // RINEX: "GLO (= UTC time system)"
  if (name == "GAL") return TimeSystem::kGst;
  if (name == "BDT" || name == "BDS") return TimeSystem::kBdt;
  if (name == "QZS") return TimeSystem::kQzsst;
  switch (file_system) {  // blank: the file's single system, GPS for mixed files
    case 'R':
      return TimeSystem::kUtc;
    case 'E':
      return TimeSystem::kGst;
    case 'C':
      return TimeSystem::kBdt;
    case 'J':
      return TimeSystem::kQzsst;
    default:
      return TimeSystem::kGpst;
  }
}

// Reads header records one line at a time, carrying continuation-line state.
class HeaderParser {
 public:
  HeaderParser(RinexObsHeader* h, std::string_view file, std::vector<std::string>* warnings,
               std::vector<std::string> v2_types, std::vector<Layout::Scale> scales)
      : h_(h),
        file_(file),
        warnings_(warnings),
        v2_types_(std::move(v2_types)),
        scales_(std::move(scales)) {}

  // An Error only for records the data cannot be read without (observation types).
  std::optional<Error> apply(std::string_view line, int line_no);
  // Checks done at END OF HEADER.
  std::optional<Error> finish(int line_no);
  bool types_changed() const { return types_changed_; }
  std::vector<std::string> take_v2_types() { return std::move(v2_types_); }
  std::vector<Layout::Scale> take_scales() { return std::move(scales_); }

 private:
  void warn(int line_no, std::string_view reason) {
    if (warnings_->size() < kMaxWarnings) warnings_->push_back(where(file_, line_no, reason));
  }
  // Three numbers read as blank-separated tokens: some writers (gLAB) shift the 3F14.4 columns.
  bool read_vector(std::string_view line, int line_no, Eigen::Vector3d* v) {
    const std::string_view data = column(line, 0, 60);
    Eigen::Vector3d out;
    std::size_t i = 0;
    for (int k = 0; k < 3; ++k) {
      while (i < data.size() && data[i] == ' ') ++i;
      std::size_t j = i;
      while (j < data.size() && data[j] != ' ') ++j;
      if (parse_real(data.substr(i, j - i), &out[k]) != Field::kOk) {
        warn(line_no, "unreadable XYZ/HEN vector ignored");
        return false;
      }
      i = j;
    }
    *v = out;
    return true;
  }
  std::optional<Error> apply_v2_types(std::string_view line, int line_no);
  std::optional<Error> apply_v3_types(std::string_view line, int line_no);
  void apply_scale(std::string_view line, int line_no);
  void apply_glonass_slots(std::string_view line);

  RinexObsHeader* h_;
  std::string_view file_;
  std::vector<std::string>* warnings_;
  std::vector<std::string> v2_types_;
  std::vector<Layout::Scale> scales_;
  int v2_left_ = 0;
  int v2_count_ = 0;
  int v3_system_ = -1;
  int v3_left_ = 0;
  int scale_system_ = -1;
  int scale_left_ = 0;
  double scale_factor_ = 1.0;
  bool types_changed_ = false;
  bool time_system_given_ = false;
};

std::optional<Error> HeaderParser::apply_v2_types(std::string_view line, int line_no) {
  int count = 0;
  const Field f = parse_int(column(line, 0, 6), &count);
  if (f == Field::kBad) return Error{where(file_, line_no, "unreadable # / TYPES OF OBSERV count")};
  if (f == Field::kOk) {
    if (count < 1 || count > kMaxObsTypes) {
      return Error{where(file_, line_no,
                         "# / TYPES OF OBSERV count " + std::to_string(count) + " outside [1, " +
                             std::to_string(kMaxObsTypes) + "]")};
    }
    v2_types_.clear();
    v2_left_ = count;
    v2_count_ = count;
    types_changed_ = true;
  }
  bool extra = false;
  for (std::size_t k = 0; k < 9; ++k) {
    const std::string_view t = trim(column(line, 6 + 6 * k, 6));
    if (t.empty()) continue;
    if (v2_left_ == 0) {
      extra = true;
      continue;
    }
    v2_types_.emplace_back(t);
    --v2_left_;
  }
  if (extra) warn(line_no, "more observation types listed than the count says; extra ignored");
  return std::nullopt;
}

std::optional<Error> HeaderParser::apply_v3_types(std::string_view line, int line_no) {
  const char letter = line.empty() ? ' ' : line[0];
  if (letter != ' ') {
    v3_system_ = system_index(letter);
    int count = 0;
    if (parse_int(column(line, 3, 3), &count) != Field::kOk || count < 1 || count > kMaxObsTypes) {
      return Error{
          where(file_, line_no,
                "bad SYS / # / OBS TYPES count '" + std::string(trim(column(line, 3, 3))) + "'")};
    }
    v3_left_ = count;
    types_changed_ = true;
    if (v3_system_ < 0) {
      warn(line_no, std::string("unknown satellite system '") + letter + "'; its types ignored");
    } else {
      h_->obs_types[static_cast<unsigned char>(kSystemLetters[v3_system_])].clear();
    }
  }
  for (std::size_t k = 0; k < 13; ++k) {
    const std::string_view t = trim(column(line, 7 + 4 * k, 3));
    if (t.empty() || v3_left_ == 0) continue;
    --v3_left_;
    if (v3_system_ >= 0) {
      h_->obs_types[static_cast<unsigned char>(kSystemLetters[v3_system_])].emplace_back(t);
    }
  }
  return std::nullopt;
}

void HeaderParser::apply_scale(std::string_view line, int line_no) {
  const char letter = line.empty() ? ' ' : line[0];
  if (letter != ' ') {
    scale_system_ = system_index(letter);
    int factor = 0;
    int count = 0;
    const Field ff = parse_int(column(line, 2, 4), &factor);
    const Field fc = parse_int(column(line, 8, 2), &count);
    if (scale_system_ < 0 || ff != Field::kOk ||
        (factor != 1 && factor != 10 && factor != 100 && factor != 1000) || fc == Field::kBad) {
      warn(line_no, "unreadable SYS / SCALE FACTOR ignored");
      scale_system_ = -1;
      return;
    }
    scale_factor_ = factor;
    scale_left_ = fc == Field::kOk ? count : 0;
    if (scale_left_ == 0 && factor != 1) scales_.push_back({scale_system_, "", scale_factor_});
  }
  if (scale_system_ < 0) return;
  for (std::size_t k = 0; k < 12 && scale_left_ > 0; ++k) {
    const std::string_view t = trim(column(line, 11 + 4 * k, 3));
    if (t.empty()) continue;
    --scale_left_;
    if (scale_factor_ != 1.0) scales_.push_back({scale_system_, std::string(t), scale_factor_});
  }
  types_changed_ = true;
}

// "R01  1 R02 -4": parsed as tokens, since some writers pack the pairs into 6 columns.
void HeaderParser::apply_glonass_slots(std::string_view line) {
  std::string_view s = column(line, 3, 57);
  std::size_t i = 0;
  auto skip_spaces = [&] {
    while (i < s.size() && s[i] == ' ') ++i;
  };
  while (true) {
    skip_spaces();
    if (i + 3 > s.size() || s[i] != 'R') return;
    const auto sat = SatId::parse(s.substr(i, 3));
    i += 3;
    skip_spaces();
    std::size_t j = i;
    if (j < s.size() && (s[j] == '-' || s[j] == '+')) ++j;
    while (j < s.size() && s[j] >= '0' && s[j] <= '9') ++j;
    int k = 0;
    if (!sat || parse_int(s.substr(i, j - i), &k) != Field::kOk) return;
    i = j;
    if (k >= -7 && k <= 13) h_->glonass_slots.emplace_back(sat->prn, k);
  }
}

std::optional<Error> HeaderParser::apply(std::string_view line, int line_no) {
  if (has_label(line, "COMMENT")) return std::nullopt;
  if (has_label(line, "# / TYPES OF OBSERV")) return apply_v2_types(line, line_no);
  if (has_label(line, "SYS / # / OBS TYPES")) return apply_v3_types(line, line_no);
  if (has_label(line, "SYS / SCALE FACTOR")) {
    apply_scale(line, line_no);
  } else if (has_label(line, "MARKER NAME")) {
    h_->marker_name = std::string(trim(column(line, 0, 60)));
  } else if (has_label(line, "REC # / TYPE / VERS")) {
    h_->receiver_type = std::string(trim(column(line, 20, 20)));
  } else if (has_label(line, "APPROX POSITION XYZ")) {
    read_vector(line, line_no, &h_->approx_pos_m);
  } else if (has_label(line, "ANTENNA: DELTA H/E/N")) {
    read_vector(line, line_no, &h_->antenna_delta_hen_m);
  } else if (has_label(line, "TIME OF FIRST OBS")) {
    h_->time_system = time_system_from_name(trim(column(line, 48, 3)), h_->system);
    time_system_given_ = true;
  } else if (has_label(line, "INTERVAL")) {
    double v = 0.0;
    if (parse_real(column(line, 0, 10), &v) == Field::kOk && v >= 0.0) {
      h_->interval_s = v;
    } else {
      warn(line_no, "unreadable INTERVAL ignored");
    }
  } else if (has_label(line, "LEAP SECONDS")) {
    int v = 0;
    if (parse_int(column(line, 0, 6), &v) == Field::kOk && v >= 0 && v < 100) {
      h_->leap_seconds = v;
    } else {
      warn(line_no, "unreadable LEAP SECONDS ignored");
    }
  } else if (has_label(line, "GLONASS SLOT / FRQ #")) {
    apply_glonass_slots(line);
  }
  return std::nullopt;
}

std::optional<Error> HeaderParser::finish(int line_no) {
  if (!time_system_given_) h_->time_system = time_system_from_name("", h_->system);
  if (h_->version < 3.0) {
    if (v2_types_.empty()) return Error{where(file_, line_no, "no # / TYPES OF OBSERV record")};
    if (v2_left_ > 0) {
      warn(line_no, "fewer observation types listed than the count says; missing ones skipped");
      // The count fixes the record layout (5 values a line), so keep placeholders.
      while (static_cast<int>(v2_types_.size()) < v2_count_) v2_types_.emplace_back("??");
    }
  } else {
    bool any = false;
    for (char letter : kSystemLetters) {
      any = any || !h_->obs_types[static_cast<unsigned char>(letter)].empty();
    }
    if (!any) return Error{where(file_, line_no, "no SYS / # / OBS TYPES record")};
    if (v3_left_ > 0) warn(line_no, "fewer observation types listed than the count says");
  }
  return std::nullopt;
}

struct EpochLine {
  GnssTime t;
  int flag = 0;
  int n = 0;
  bool has_time = false;
};

// Parses the date, flag and count of an epoch line (RINEX 2 and 3 column sets).
bool parse_epoch_fields(std::string_view line, bool v3, TimeSystem ts, EpochLine* e) {
  using rinex_text::parse_seconds_ns;
  int year = 0, month = 0, day = 0, hour = 0, minute = 0, sec = 0;
  std::int64_t frac_ns = 0;
  Field fy, fm, fd, fh, fmin, fs, ff, fn;
  if (v3) {
    fy = parse_int(column(line, 1, 5), &year);
    fm = parse_int(column(line, 6, 3), &month);
    fd = parse_int(column(line, 9, 3), &day);
    fh = parse_int(column(line, 12, 3), &hour);
    fmin = parse_int(column(line, 15, 3), &minute);
    fs = parse_seconds_ns(column(line, 18, 11), &sec, &frac_ns);
    ff = parse_int(column(line, 29, 3), &e->flag);
    fn = parse_int(column(line, 32, 3), &e->n);
  } else {
    fy = parse_int(column(line, 0, 3), &year);
    fm = parse_int(column(line, 3, 3), &month);
    fd = parse_int(column(line, 6, 3), &day);
    fh = parse_int(column(line, 9, 3), &hour);
    fmin = parse_int(column(line, 12, 3), &minute);
    fs = parse_seconds_ns(column(line, 15, 11), &sec, &frac_ns);
    ff = parse_int(column(line, 26, 3), &e->flag);
    fn = parse_int(column(line, 29, 3), &e->n);
    if (fy == Field::kOk && year >= 0 && year < 100) year += year < 80 ? 2000 : 1900;
  }
  if (ff == Field::kBad || fn == Field::kBad) return false;
  if (ff == Field::kBlank) e->flag = 0;
  if (fn == Field::kBlank) e->n = 0;
  if (e->flag < 0 || e->flag > 6 || e->n < 0) return false;
  const Field fields[] = {fy, fm, fd, fh, fmin, fs};
  const bool all_blank =
      std::all_of(std::begin(fields), std::end(fields), [](Field f) { return f == Field::kBlank; });
  if (all_blank && e->flag >= 2 && e->flag <= 5) {  // event records may omit the time
    e->has_time = false;
    return true;
  }
  const bool all_ok =
      std::all_of(std::begin(fields), std::end(fields), [](Field f) { return f == Field::kOk; });
  if (!all_ok || !rinex_text::valid_calendar(year, month, day, hour, minute, sec)) return false;
  CalendarTime cal{year, month, day, hour, minute, static_cast<double>(sec)};
  e->t = from_calendar(cal, ts);
  e->t.ns += frac_ns;
  e->has_time = true;
  return true;
}

// A RINEX 2 observation epoch line lists its first 12 satellites (columns 33-68): all of them
// readable, so that a line of garbage or of observation values is not taken for an epoch. Event
// records (flags 2-5) carry a count of header lines instead.
bool v2_satellite_list_readable(std::string_view line, const EpochLine& e) {
  if (e.flag >= 2 && e.flag <= 5) return true;
  for (int j = 0; j < std::min(e.n, 12); ++j) {
    if (!SatId::parse(column(line, 32 + 3 * static_cast<std::size_t>(j), 3))) return false;
  }
  return true;
}

// Storage for a SignalObs that is constructed only when its slot is first used.
union SlotBuffer {
  SlotBuffer() {}
  SignalObs signal;
};

// Per-satellite decode of the value/LLI/SSI fields of one record.
enum class SatDecode { kOk, kBadNumber, kOutOfRange };

// Whether a decoded (scaled) value is within kRinexObsBounds for its observation kind.
bool plausible(Kind kind, double v) {
  const RinexObsBounds& b = kRinexObsBounds;
  switch (kind) {
    case Kind::kCode:
      return std::abs(v) <= b.pseudorange_m;
    case Kind::kPhase:
      return std::abs(v) <= b.carrier_cycles;
    case Kind::kDoppler:
      return std::abs(v) <= b.doppler_hz;
    case Kind::kSnr:
      return std::abs(v) <= b.snr;
    case Kind::kIgnore:
      break;
  }
  return true;
}

SatDecode decode_sat(const Layout::System& sys, SatId id, const std::string_view* fields,
                     int n_fields, SatObs* out, bool* overflow) {
  // Slots are set up on first use only: most of a system's codes are absent for any one satellite.
  const std::size_t n_slots = sys.slot_codes.size();
  std::array<SlotBuffer, kMaxObsTypes> buffer;
  std::array<bool, kMaxObsTypes> used;
  std::fill_n(used.begin(), n_slots, false);
  auto slot_at = [&](std::size_t j) -> SignalObs& {
    SignalObs& s = buffer[j].signal;
    if (!used[j]) {
      used[j] = true;
      new (&s) SignalObs{};
      s.code = sys.slot_codes[j];
      s.band = static_cast<std::uint8_t>(s.code[0] - '0');
      s.pseudorange_m = kNaN;
      s.carrier_cycles = kNaN;
      s.doppler_hz = kNaN;
    }
    return s;
  };
  const int n = std::min<int>(n_fields, static_cast<int>(sys.columns.size()));
  // Pass 0: columns with a fixed signal; pass 1: RINEX 2 L/D/S joining a pseudorange.
  for (int pass = 0; pass < 2; ++pass) {
    for (int i = 0; i < n; ++i) {
      const Layout::Column& c = sys.columns[static_cast<std::size_t>(i)];
      if (c.kind == Kind::kIgnore || (pass == 0) != (c.slot >= 0)) continue;
      const std::string_view f = fields[i];
      double v = 0.0;
      const Field st = parse_real(column(f, 0, 14), &v);
      if (st == Field::kBad) return SatDecode::kBadNumber;
      const char lli_char = f.size() > 14 ? f[14] : ' ';
      const std::uint8_t lli =
          lli_char >= '0' && lli_char <= '9' ? static_cast<std::uint8_t>(lli_char - '0') : 0;
      // A blank phase may still carry a loss-of-lock digit: keep the LLI, value stays absent.
      if (st == Field::kBlank && (c.kind != Kind::kPhase || lli == 0)) continue;
      int slot = c.slot;
      if (slot < 0) {
        const std::vector<std::uint8_t>& cand = sys.band_candidates[c.band];
        slot = cand.front();
        for (const std::uint8_t k : cand) {
          if (used[static_cast<std::size_t>(k)] &&
              !std::isnan(buffer[static_cast<std::size_t>(k)].signal.pseudorange_m)) {
            slot = k;
            break;
          }
        }
      }
      if (st == Field::kOk) {
        v /= c.scale;
        if (!std::isfinite(v) || !plausible(c.kind, v)) return SatDecode::kOutOfRange;
      }
      SignalObs& s = slot_at(static_cast<std::size_t>(slot));
      switch (c.kind) {
        case Kind::kCode:
          s.pseudorange_m = v;
          break;
        case Kind::kPhase:
          if (st == Field::kOk) s.carrier_cycles = v;
          s.lli |= lli;
          break;
        case Kind::kDoppler:
          s.doppler_hz = v;
          break;
        case Kind::kSnr:
          s.cn0_dbhz = v;
          break;
        case Kind::kIgnore:
          break;
      }
    }
  }
  out->sat = id;
  out->n_signals = 0;
  for (std::size_t j = 0; j < n_slots; ++j) {
    if (!used[j]) continue;
    if (out->n_signals == kMaxSignalsPerSat) {
      *overflow = true;
      break;
    }
    out->signals[out->n_signals++] = buffer[j].signal;
  }
  return SatDecode::kOk;
}

}  // namespace

struct RinexObsReaderAccess {
  static void warn(RinexObsReader& r, int line_no, std::string_view reason) {
    if (r.warnings_.size() < kMaxWarnings) {
      r.warnings_.push_back(where(r.file_name_, line_no, reason));
    } else if (r.warnings_.size() == kMaxWarnings) {
      r.warnings_.push_back(r.file_name_ + ": further warnings suppressed");
    }
  }

  static Result<RinexObsReader> open(std::string_view text, std::string file_name);
  static Result<bool> next(RinexObsReader& r, ObsEpoch* epoch);

  // One damage occurrence: counted by kind, with its warning.
  static void damage(RinexObsReader& r, RinexObsDamage kind, int line_no, std::string_view reason) {
    ++r.damage_.by_kind[static_cast<std::size_t>(kind)];
    warn(r, line_no, reason);
  }
  static void drop_epoch(RinexObsReader& r, int epoch_line, RinexObsDamage first) {
    ++r.damage_.dropped_epochs;
    warn(r, epoch_line, "epoch dropped (" + std::string(to_string(first)) + ")");
  }
  // Whether the last line read by `cur` is the file's last one and has no line end: the file
  // was cut inside it.
  static bool cut_last_line(const RinexObsReader& r, const LineCursor& cur) {
    return cur.pos == r.text_.size() && !r.text_.empty() && r.text_.back() != '\n';
  }

  // Decodes one satellite from its fields; false (with a warning) when it is dropped. Damage
  // (a value that is not a number or not plausible) is counted and its kind set in *bad.
  static bool add_sat(RinexObsReader& r, const Layout& layout, SatId id,
                      const std::string_view* fields, int n_fields, int line_no, ObsEpoch* epoch,
                      std::optional<RinexObsDamage>* bad) {
    const int sys = static_cast<int>(id.sys);
    const Layout::System& s = layout.systems[static_cast<std::size_t>(sys)];
    if (s.columns.empty()) {
      if (!(layout.warned_no_types & (1u << sys))) {
        layout.warned_no_types |= 1u << sys;
        warn(r, line_no,
             "no observation types for system " + std::string(1, kSystemLetters[sys]) +
                 "; its satellites skipped");
      }
      return false;
    }
    SatObs sat;
    bool overflow = false;
    switch (decode_sat(s, id, fields, n_fields, &sat, &overflow)) {
      case SatDecode::kOk:
        break;
      case SatDecode::kBadNumber:
        damage(r, RinexObsDamage::kNonNumeric, line_no,
               "unreadable value for " + id.to_string() + " (not a number)");
        if (!*bad) *bad = RinexObsDamage::kNonNumeric;
        return false;
      case SatDecode::kOutOfRange:
        damage(r, RinexObsDamage::kOutOfRange, line_no,
               "implausible value for " + id.to_string() + " (beyond the bounds for its type)");
        if (!*bad) *bad = RinexObsDamage::kOutOfRange;
        return false;
    }
    if (overflow && !(layout.warned_overflow & (1u << sys))) {
      layout.warned_overflow |= 1u << sys;
      warn(r, line_no,
           "more than " + std::to_string(kMaxSignalsPerSat) + " signals for " + id.to_string() +
               "; higher bands dropped");
    }
    if (sat.n_signals == 0) return false;
    epoch->sats.push_back(sat);
    return true;
  }

  // Event records (flags 2-5): header records after flags 3/4 may redefine observation types.
  static void skip_event(RinexObsReader& r, LineCursor* cur, const EpochLine& e, bool v3) {
    warn(r, cur->line_no, "event record (epoch flag " + std::to_string(e.flag) + ") skipped");
    HeaderParser hp(&r.header_, r.file_name_, &r.warnings_, r.layout_->v2_types, r.layout_->scales);
    for (int j = 0; j < e.n; ++j) {
      LineCursor save = *cur;
      std::string_view line;
      if (!cur->next(&line)) return;
      if (v3 && !line.empty() && line[0] == '>') {
        *cur = save;
        break;
      }
      if (e.flag == 3 || e.flag == 4) {
        if (auto err = hp.apply(line, cur->line_no)) warn(r, cur->line_no, err->message);
      }
    }
    if (hp.types_changed()) {
      r.layout_ = build_layout(&r.header_, hp.take_v2_types(), hp.take_scales());
    }
  }

  static Result<bool> next_v3(RinexObsReader& r, ObsEpoch* epoch);
  static Result<bool> next_v2(RinexObsReader& r, ObsEpoch* epoch);
};

Result<RinexObsReader> RinexObsReaderAccess::open(std::string_view text, std::string file_name) {
  RinexObsReader r;
  r.text_ = text;
  r.file_name_ = std::move(file_name);
  LineCursor cur{text};
  std::string_view line;
  const std::string& fn = r.file_name_;
  if (!cur.next(&line)) return Error{where(fn, 1, "empty file")};
  if (rinex_text::is_crinex(line)) {
    return Error{
        where(fn, 1, "Hatanaka-compressed (CRINEX) file; decompress it with crx2rnx first")};
  }
  if (!has_label(line, "RINEX VERSION / TYPE")) {
    return Error{where(fn, 1, "not a RINEX file (no RINEX VERSION / TYPE on the first line)")};
  }
  RinexObsHeader& h = r.header_;
  if (parse_real(column(line, 0, 9), &h.version) != Field::kOk) {
    return Error{where(fn, 1, "unreadable RINEX version '" + excerpt(column(line, 0, 9)) + "'")};
  }
  const char type = line.size() > 20 ? line[20] : ' ';
  if (type != 'O') {
    std::string what = "RINEX file type '" + std::string(1, type) + "'";
    if (type == 'M') what = "meteorological RINEX file";
    if (type == 'N' || type == 'G' || type == 'H' || type == 'E' || type == 'L') {
      what = "navigation RINEX file";
    }
    return Error{where(fn, 1, what + ", not observation data")};
  }
  if (h.version < 2.0 || h.version >= 5.0) {
    return Error{where(fn, 1, "unsupported RINEX version " + excerpt(trim(column(line, 0, 9))))};
  }
  h.system = line.size() > 40 && line[40] != ' ' ? line[40] : 'G';
  if (system_index(h.system) < 0 && h.system != 'M') {
    return Error{where(fn, 1, "unknown satellite system '" + std::string(1, h.system) + "'")};
  }
  HeaderParser hp(&h, fn, &r.warnings_, {}, {});
  bool ended = false;
  while (cur.next(&line)) {
    if (has_label(line, "END OF HEADER")) {
      ended = true;
      break;
    }
    if (auto err = hp.apply(line, cur.line_no)) return *err;
  }
  if (!ended) return Error{where(fn, cur.line_no, "no END OF HEADER before the end of the file")};
  if (auto err = hp.finish(cur.line_no)) return *err;
  h.header_lines = cur.line_no;
  r.layout_ = build_layout(&h, hp.take_v2_types(), hp.take_scales());
  r.pos_ = cur.pos;
  r.line_no_ = cur.line_no;
  return r;
}

Result<bool> RinexObsReaderAccess::next_v3(RinexObsReader& r, ObsEpoch* epoch) {
  LineCursor cur{r.text_, r.pos_, r.line_no_};
  auto commit = [&] {
    r.pos_ = cur.pos;
    r.line_no_ = cur.line_no;
  };
  std::array<std::string_view, kMaxObsTypes> fields;
  bool resync = false;
  std::string_view line;
  while (cur.next(&line)) {
    if (is_blank(line)) continue;
    if (line[0] != '>') {
      if (!resync) {
        damage(r, RinexObsDamage::kStrayLines, cur.line_no,
               "line outside an epoch skipped up to the next '>'");
      }
      resync = true;
      continue;
    }
    EpochLine e;
    if (!parse_epoch_fields(line, true, r.header_.time_system, &e)) {
      damage(r, RinexObsDamage::kBadEpochLine, cur.line_no,
             "unreadable epoch line '" + excerpt(line) + "' skipped");
      resync = true;
      continue;
    }
    resync = false;
    if (e.flag >= 2 && e.flag <= 5) {
      skip_event(r, &cur, e, true);
      continue;
    }
    const bool slips = e.flag == 6;
    const int epoch_line = cur.line_no;
    epoch->t = e.t;
    epoch->flag = static_cast<std::uint8_t>(e.flag);
    epoch->sats.clear();
    // One allocation per epoch instead of log2(n) growth steps (e.n <= 999 checked above).
    epoch->sats.reserve(static_cast<std::size_t>(e.n));
    const Layout& layout = *r.layout_;
    std::optional<RinexObsDamage> bad;  // the first damage met in this epoch
    auto hit = [&](RinexObsDamage kind, int line_no, const std::string& reason) {
      damage(r, kind, line_no, reason);
      if (!bad) bad = kind;
    };
    bool cut_short = false;  // the records stopped before the count (end of file or a '>')
    for (int j = 0; j < e.n; ++j) {
      LineCursor save = cur;
      if (!cur.next(&line)) {
        hit(RinexObsDamage::kTruncatedEpoch, cur.line_no,
            "file ends inside the epoch of line " + std::to_string(epoch_line));
        cut_short = true;
        break;
      }
      if (!line.empty() && line[0] == '>') {
        cur = save;
        hit(RinexObsDamage::kSatelliteCount, epoch_line,
            "epoch lists " + std::to_string(e.n) + " satellites but " + std::to_string(j) +
                " follow");
        cut_short = true;
        break;
      }
      if (slips) continue;
      const auto id = SatId::parse(column(line, 0, 3));
      if (!id) {
        hit(RinexObsDamage::kBadSatellite, cur.line_no,
            "unreadable satellite '" + excerpt(column(line, 0, 3)) + "'");
        continue;
      }
      const int n_cols =
          static_cast<int>(layout.systems[static_cast<std::size_t>(id->sys)].columns.size());
      // Trailing blanks are padding, not a record that is too long.
      const std::size_t used = line.find_last_not_of(' ') + 1;
      if (n_cols > 0 && used > 3 + 16 * static_cast<std::size_t>(n_cols)) {
        hit(RinexObsDamage::kRecordLength, cur.line_no,
            "record of " + id->to_string() + " is " + std::to_string(used) +
                " characters; the header's " + std::to_string(n_cols) + " types allow " +
                std::to_string(3 + 16 * n_cols));
        continue;
      }
      for (int i = 0; i < n_cols; ++i) {
        fields[static_cast<std::size_t>(i)] =
            column(line, 3 + 16 * static_cast<std::size_t>(i), 16);
      }
      add_sat(r, layout, *id, fields.data(), n_cols, cur.line_no, epoch, &bad);
    }
    if (!cut_short) {
      if (cut_last_line(r, cur)) {
        hit(RinexObsDamage::kTruncatedEpoch, cur.line_no,
            "file ends inside the last line of the epoch of line " + std::to_string(epoch_line));
      } else {
        // Satellite records beyond the count make this epoch's count wrong: they are taken
        // into its damage, up to the next '>'. Lines that are no record (garbage between two
        // epochs) are left to the next call, which skips them as stray lines.
        LineCursor look = cur;
        LineCursor upto = cur;
        std::string_view l;
        int extra = 0;
        int junk = 0;
        while (look.next(&l)) {
          if (is_blank(l)) continue;
          if (l[0] == '>') break;
          ++(SatId::parse(column(l, 0, 3)) ? extra : junk);
          upto = look;
        }
        if (extra > 0) {
          cur = upto;
          hit(RinexObsDamage::kSatelliteCount, epoch_line,
              "epoch lists " + std::to_string(e.n) + " satellites but " + std::to_string(extra) +
                  " more records follow");
          if (junk > 0) {
            damage(r, RinexObsDamage::kStrayLines, epoch_line,
                   std::to_string(junk) + " lines that are no record after the epoch skipped");
          }
        }
      }
    }
    if (slips && !bad) {
      warn(r, epoch_line, "cycle-slip records (epoch flag 6) skipped");
      continue;
    }
    if (bad) {
      drop_epoch(r, epoch_line, *bad);
      continue;
    }
    r.epoch_line_ = epoch_line;
    commit();
    return true;
  }
  commit();
  return false;
}

Result<bool> RinexObsReaderAccess::next_v2(RinexObsReader& r, ObsEpoch* epoch) {
  LineCursor cur{r.text_, r.pos_, r.line_no_};
  auto commit = [&] {
    r.pos_ = cur.pos;
    r.line_no_ = cur.line_no;
  };
  std::array<std::string_view, kMaxObsTypes> fields;
  std::vector<std::optional<SatId>> ids;
  std::string_view line;
  // RINEX 2 has no epoch marker: after an unreadable epoch line (garbage, or the records of an
  // epoch whose count was wrong) every line is skipped up to the next one that reads as an epoch
  // line with a readable satellite list, as the '>' resync of RINEX 3 does.
  bool resync = false;
  while (cur.next(&line)) {
    if (is_blank(line)) continue;
    EpochLine e;
    if (!parse_epoch_fields(line, false, r.header_.time_system, &e) || e.n > 999 ||
        !v2_satellite_list_readable(line, e)) {
      if (!resync) {
        damage(r, RinexObsDamage::kBadEpochLine, cur.line_no,
               "unreadable epoch line '" + excerpt(line) + "': lines skipped up to the next epoch");
      }
      resync = true;
      continue;
    }
    resync = false;
    if (e.flag >= 2 && e.flag <= 5) {
      skip_event(r, &cur, e, false);
      continue;
    }
    const int epoch_line = cur.line_no;
    ids.clear();
    for (int j = 0; j < e.n; ++j) {
      if (j > 0 && j % 12 == 0 && !cur.next(&line)) {
        damage(r, RinexObsDamage::kTruncatedEpoch, cur.line_no,
               "file ends inside the satellite list of line " + std::to_string(epoch_line));
        drop_epoch(r, epoch_line, RinexObsDamage::kTruncatedEpoch);
        commit();
        return false;
      }
      ids.push_back(SatId::parse(column(line, 32 + 3 * static_cast<std::size_t>(j % 12), 3)));
    }
    const Layout& layout = *r.layout_;
    const int n_types = static_cast<int>(layout.v2_types.size());
    const int lines_per_sat = (n_types + 4) / 5;
    epoch->t = e.t;
    epoch->flag = static_cast<std::uint8_t>(e.flag);
    epoch->sats.clear();
    std::optional<RinexObsDamage> bad;  // the first damage met in this epoch
    auto hit = [&](RinexObsDamage kind, int line_no, const std::string& reason) {
      damage(r, kind, line_no, reason);
      if (!bad) bad = kind;
    };
    for (int j = 0; j < e.n; ++j) {
      const int first_line = cur.line_no + 1;
      bool long_record = false;
      for (int k = 0; k < lines_per_sat; ++k) {
        if (!cur.next(&line)) {
          damage(r, RinexObsDamage::kTruncatedEpoch, cur.line_no,
                 "file ends inside the epoch of line " + std::to_string(epoch_line));
          drop_epoch(r, epoch_line, bad ? *bad : RinexObsDamage::kTruncatedEpoch);
          commit();
          return false;
        }
        // Five 16-character fields per line; trailing blanks are padding.
        if (line.find_last_not_of(' ') + 1 > 80) long_record = true;
        for (int i = 5 * k; i < std::min(n_types, 5 * k + 5); ++i) {
          fields[static_cast<std::size_t>(i)] =
              column(line, 16 * static_cast<std::size_t>(i - 5 * k), 16);
        }
      }
      if (e.flag == 6) continue;
      const std::optional<SatId>& id = ids[static_cast<std::size_t>(j)];
      if (!id) {
        hit(RinexObsDamage::kBadSatellite, epoch_line,
            "unreadable satellite number " + std::to_string(j + 1));
        continue;
      }
      if (long_record) {
        hit(RinexObsDamage::kRecordLength, first_line,
            "record of " + id->to_string() + " has a line longer than 80 characters");
        continue;
      }
      add_sat(r, layout, *id, fields.data(), n_types, first_line, epoch, &bad);
    }
    if (cut_last_line(r, cur)) {
      hit(RinexObsDamage::kTruncatedEpoch, cur.line_no,
          "file ends inside the last line of the epoch of line " + std::to_string(epoch_line));
    }
    if (e.flag == 6 && !bad) {
      warn(r, epoch_line, "cycle-slip records (epoch flag 6) skipped");
      continue;
    }
    if (bad) {
      drop_epoch(r, epoch_line, *bad);
      continue;
    }
    r.epoch_line_ = epoch_line;
    commit();
    return true;
  }
  commit();
  return false;
}

Result<bool> RinexObsReaderAccess::next(RinexObsReader& r, ObsEpoch* epoch) {
  if (!r.layout_) return false;
  for (;;) {
    Result<bool> more = r.header_.version >= 3.0 ? next_v3(r, epoch) : next_v2(r, epoch);
    if (!more.ok() || !*more) return more;
    if (r.have_last_ && epoch->t.ns <= r.last_t_.ns) {
      const bool same = epoch->t.ns == r.last_t_.ns;
      const RinexObsDamage kind =
          same ? RinexObsDamage::kDuplicateEpoch : RinexObsDamage::kOutOfOrderEpoch;
      damage(
          r, kind, r.epoch_line_,
          same ? std::string("epoch repeats the previous epoch's time")
               : "epoch is " + std::to_string(r.last_t_ - epoch->t) + " s before the previous one");
      drop_epoch(r, r.epoch_line_, kind);
      continue;
    }
    r.last_t_ = epoch->t;
    r.have_last_ = true;
    return true;
  }
}

std::string_view to_string(RinexObsDamage kind) {
  switch (kind) {
    case RinexObsDamage::kSatelliteCount:
      return "satellite_count";
    case RinexObsDamage::kRecordLength:
      return "record_length";
    case RinexObsDamage::kTruncatedEpoch:
      return "truncated_epoch";
    case RinexObsDamage::kNonNumeric:
      return "non_numeric";
    case RinexObsDamage::kOutOfRange:
      return "out_of_range";
    case RinexObsDamage::kBadSatellite:
      return "bad_satellite";
    case RinexObsDamage::kBadEpochLine:
      return "bad_epoch_line";
    case RinexObsDamage::kStrayLines:
      return "stray_lines";
    case RinexObsDamage::kDuplicateEpoch:
      return "duplicate_epoch";
    case RinexObsDamage::kOutOfOrderEpoch:
      return "out_of_order_epoch";
  }
  return "unknown";
}

std::uint64_t RinexObsDamageCounts::total() const {
  std::uint64_t n = 0;
  for (const std::uint64_t c : by_kind) n += c;
  return n;
}

std::string RinexObsDamageCounts::summary() const {
  const std::uint64_t n = total();
  if (n == 0 && dropped_epochs == 0) return {};
  std::string s = std::to_string(n) + (n == 1 ? " parse error (" : " parse errors (");
  bool first = true;
  for (int k = 0; k < kRinexObsDamageKinds; ++k) {
    if (by_kind[static_cast<std::size_t>(k)] == 0) continue;
    if (!first) s += ", ";
    first = false;
    s += std::string(to_string(static_cast<RinexObsDamage>(k))) + " " +
         std::to_string(by_kind[static_cast<std::size_t>(k)]);
  }
  s += "), " + std::to_string(dropped_epochs) +
       (dropped_epochs == 1 ? " epoch dropped" : " epochs dropped");
  return s;
}

Result<RinexObsReader> RinexObsReader::open(std::string_view text, std::string file_name) {
  return RinexObsReaderAccess::open(text, std::move(file_name));
}

Result<bool> RinexObsReader::next(ObsEpoch* epoch) {
  return RinexObsReaderAccess::next(*this, epoch);
}

Result<RinexObsFile> parse_rinex_obs(std::string_view text, std::string file_name) {
  auto reader = RinexObsReader::open(text, std::move(file_name));
  if (!reader.ok()) return reader.error();
  RinexObsFile file;
  ObsEpoch epoch;
  while (true) {
    Result<bool> more = reader->next(&epoch);
    if (!more.ok()) return more.error();
    if (!more.value()) break;
    file.epochs.push_back(epoch);
  }
  file.header = reader->header();
  file.warnings = reader->warnings();
  file.damage = reader->damage();
  return file;
}

}  // namespace canyon
