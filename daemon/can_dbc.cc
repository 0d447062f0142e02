// DBC reader: statement by statement, with quoted strings (comments may span lines and hold ';').
#include "daemon/can_dbc.h"

#include <algorithm>
#include <charconv>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <sstream>

namespace canyon {
namespace {

constexpr std::uint32_t kDbcExtendedFlag = 0x80000000u;

// A cursor over one statement's text.
class Scanner {
 public:
  explicit Scanner(std::string_view s) : s_(s) {}
  void skip_space() {
    while (pos_ < s_.size() &&
           (s_[pos_] == ' ' || s_[pos_] == '\t' || s_[pos_] == '\r' || s_[pos_] == '\n')) {
      ++pos_;
    }
  }
  bool at_end() {
    skip_space();
    return pos_ >= s_.size();
  }
  bool literal(char c) {
    skip_space();
    if (pos_ < s_.size() && s_[pos_] == c) {
      ++pos_;
      return true;
    }
    return false;
  }
  std::optional<std::string_view> identifier() {
    skip_space();
    const std::size_t b = pos_;
    while (pos_ < s_.size() &&
           (std::isalnum(static_cast<unsigned char>(s_[pos_])) != 0 || s_[pos_] == '_')) {
      ++pos_;
    }
    if (b == pos_) return std::nullopt;
    return s_.substr(b, pos_ - b);
  }
  std::optional<double> number() {
    skip_space();
    const std::size_t b = pos_;
    while (pos_ < s_.size() && (std::isdigit(static_cast<unsigned char>(s_[pos_])) != 0 ||
                                std::strchr("+-.eE", s_[pos_]) != nullptr)) {
      ++pos_;
    }
    if (b == pos_) return std::nullopt;
    const std::string text(s_.substr(b, pos_ - b));
    char* end = nullptr;
    const double v = std::strtod(text.c_str(), &end);
    if (end != text.c_str() + text.size()) return std::nullopt;
    return v;
  }
  std::optional<std::int64_t> integer() {
    skip_space();
    std::int64_t v = 0;
    const auto r = std::from_chars(s_.data() + pos_, s_.data() + s_.size(), v);
    if (r.ec != std::errc()) return std::nullopt;
    pos_ = static_cast<std::size_t>(r.ptr - s_.data());
    return v;
  }
  std::optional<std::string> quoted() {
    skip_space();
    if (pos_ >= s_.size() || s_[pos_] != '"') return std::nullopt;
    std::string out;
    for (++pos_; pos_ < s_.size(); ++pos_) {
      if (s_[pos_] == '\\' && pos_ + 1 < s_.size()) {
        out.push_back(s_[++pos_]);
      } else if (s_[pos_] == '"') {
        ++pos_;
        return out;
      } else {
        out.push_back(s_[pos_]);
      }
    }
    return std::nullopt;
  }
  std::string_view rest() const { return s_.substr(std::min(pos_, s_.size())); }

 private:
  std::string_view s_;
  std::size_t pos_ = 0;
};

std::string at(std::string_view origin, int line) {
  return std::string(origin) + ":" + std::to_string(line) + ": ";
}

// Statements that end with ';' (possibly lines later); the others end at the line's end.
bool semicolon_terminated(std::string_view keyword) {
  static constexpr std::string_view kKeywords[] = {"CM_",
                                                   "BA_DEF_",
                                                   "BA_",
                                                   "BA_DEF_DEF_",
                                                   "VAL_",
                                                   "VAL_TABLE_",
                                                   "SIG_VALTYPE_",
                                                   "BO_TX_BU_",
                                                   "SIG_GROUP_",
                                                   "EV_",
                                                   "BA_DEF_REL_",
                                                   "BA_REL_",
                                                   "BA_DEF_DEF_REL_",
                                                   "SG_MUL_VAL_",
                                                   "ENVVAR_DATA_",
                                                   "SIGTYPE_",
                                                   "SIG_TYPE_REF_"};
  return std::find(std::begin(kKeywords), std::end(kKeywords), keyword) != std::end(kKeywords);
}

// Finds the ';' ending a statement that starts at `begin`, skipping quoted text.
std::size_t statement_end(std::string_view text, std::size_t begin) {
  bool in_string = false;
  for (std::size_t i = begin; i < text.size(); ++i) {
    const char c = text[i];
    if (in_string) {
      if (c == '\\') {
        ++i;
      } else if (c == '"') {
        in_string = false;
      }
    } else if (c == '"') {
      in_string = true;
    } else if (c == ';') {
      return i;
    }
  }
  return std::string_view::npos;
}

Result<DbcSignal> parse_signal(Scanner& sc, std::string_view origin, int line) {
  const std::string where = at(origin, line);
  DbcSignal s;
  const auto name = sc.identifier();
  if (!name) return Error{where + "SG_: expected a signal name"};
  s.name = std::string(*name);
  // Optional multiplexing indicator before ':' ("M", "m3", "m3M").
  if (!sc.literal(':')) {
    const auto mux = sc.identifier();
    if (!mux) return Error{where + "SG_ " + s.name + ": expected ':'"};
    std::string_view m = *mux;
    if (m == "M") {
      s.multiplexer = true;
    } else if (m.size() >= 2 && m[0] == 'm') {
      int v = 0;
      std::string_view digits = m.substr(1);
      if (digits.back() == 'M') {
        s.multiplexer = true;  // extended multiplexing: treated as a plain selector
        digits.remove_suffix(1);
      }
      const auto r = std::from_chars(digits.data(), digits.data() + digits.size(), v);
      if (r.ec != std::errc() || r.ptr != digits.data() + digits.size()) {
        return Error{where + "SG_ " + s.name + ": bad multiplexer '" + std::string(m) + "'"};
      }
      s.multiplexed = v;
    } else {
      return Error{where + "SG_ " + s.name + ": bad multiplexer '" + std::string(m) + "'"};
    }
    if (!sc.literal(':')) return Error{where + "SG_ " + s.name + ": expected ':'"};
  }
  const auto start = sc.integer();
  if (!start || !sc.literal('|')) return Error{where + "SG_ " + s.name + ": expected start|length"};
  const auto len = sc.integer();
  if (!len || !sc.literal('@')) return Error{where + "SG_ " + s.name + ": expected length@order"};
  const auto order = sc.integer();
  if (!order || (*order != 0 && *order != 1)) {
    return Error{where + "SG_ " + s.name + ": byte order must be @0 (Motorola) or @1 (Intel)"};
  }
  bool is_signed = false;
  if (sc.literal('-')) {
    is_signed = true;
  } else if (!sc.literal('+')) {
    return Error{where + "SG_ " + s.name + ": expected + or - after the byte order"};
  }
  if (*len < 1 || *len > 64 || *start < 0 || *start > 511) {
    return Error{where + "SG_ " + s.name + ": start " + std::to_string(*start) + " length " +
                 std::to_string(*len) + " outside [0, 511] / [1, 64]"};
  }
  s.start_bit = static_cast<int>(*start);
  s.length = static_cast<int>(*len);
  s.little_endian = *order == 1;
  s.is_signed = is_signed;
  if (!sc.literal('(')) return Error{where + "SG_ " + s.name + ": expected (factor,offset)"};
  const auto factor = sc.number();
  if (!factor || !sc.literal(',')) return Error{where + "SG_ " + s.name + ": bad factor"};
  const auto offset = sc.number();
  if (!offset || !sc.literal(')')) return Error{where + "SG_ " + s.name + ": bad offset"};
  if (!sc.literal('[')) return Error{where + "SG_ " + s.name + ": expected [min|max]"};
  const auto min = sc.number();
  if (!min || !sc.literal('|')) return Error{where + "SG_ " + s.name + ": bad minimum"};
  const auto max = sc.number();
  if (!max || !sc.literal(']')) return Error{where + "SG_ " + s.name + ": bad maximum"};
  const auto unit = sc.quoted();
  if (!unit) return Error{where + "SG_ " + s.name + ": expected a quoted unit"};
  s.factor = *factor;
  s.offset = *offset;
  s.min = *min;
  s.max = *max;
  s.unit = *unit;
  return s;  // receivers are not needed for decoding
}

DbcSignal* find_signal(DbcDatabase* db, std::uint32_t raw_id, std::string_view name) {
  const bool ext = (raw_id & kDbcExtendedFlag) != 0;
  const std::uint32_t id = raw_id & ~kDbcExtendedFlag;
  for (auto& m : db->messages) {
    if (m.id != id || m.extended != ext) continue;
    for (auto& s : m.signals) {
      if (s.name == name) return &s;
    }
  }
  return nullptr;
}

}  // namespace

const DbcSignal* DbcMessage::find(std::string_view signal) const {
  for (const auto& s : signals) {
    if (s.name == signal) return &s;
  }
  return nullptr;
}

const DbcMessage* DbcDatabase::find(std::uint32_t id, bool extended) const {
  for (const auto& m : messages) {
    if (m.id == id && m.extended == extended) return &m;
  }
  return nullptr;
}

const DbcMessage* DbcDatabase::find(std::string_view name) const {
  for (const auto& m : messages) {
    if (m.name == name) return &m;
  }
  return nullptr;
}

Result<DbcDatabase> parse_dbc(std::string_view text, std::string_view origin) {
  DbcDatabase db;
  std::size_t pos = 0;
  int line = 1;
  bool in_ns_block = false;
  DbcMessage* current = nullptr;
  while (pos < text.size()) {
    std::size_t eol = text.find('\n', pos);
    if (eol == std::string_view::npos) eol = text.size();
    std::string_view ln = text.substr(pos, eol - pos);
    const bool indented = !ln.empty() && (ln[0] == ' ' || ln[0] == '\t');
    Scanner sc(ln);
    const auto keyword = sc.identifier();
    const int stmt_line = line;
    std::size_t next = eol + 1;

    if (!keyword) {
      // Blank line (or a stray token): ends an NS_ block, is otherwise ignored.
      if (!sc.at_end()) return Error{at(origin, line) + "unexpected '" + std::string(ln) + "'"};
      in_ns_block = false;
    } else if (in_ns_block && indented) {
      // NS_ lists the optional keywords, one per indented line.
    } else if (*keyword == "NS_") {
      in_ns_block = true;
    } else if (*keyword == "BO_") {
      in_ns_block = false;
      const auto raw_id = sc.integer();
      const auto name = sc.identifier();
      if (!raw_id || *raw_id < 0 || *raw_id > 0xFFFFFFFFll || !name || !sc.literal(':')) {
        return Error{at(origin, line) + "BO_: expected '<id> <name>: <length> <transmitter>'"};
      }
      const auto len = sc.integer();
      if (!len || *len < 0 || *len > 64) {
        return Error{at(origin, line) + "BO_ " + std::string(*name) + ": length outside [0, 64]"};
      }
      DbcMessage m;
      const auto id = static_cast<std::uint32_t>(*raw_id);
      m.extended = (id & kDbcExtendedFlag) != 0;
      m.id = id & ~kDbcExtendedFlag;
      // VECTOR__INDEPENDENT_SIG_MSG (0xC0000000) holds unplaced signals: flagged, id 0x40000000.
      const bool bad_standard = !m.extended && m.id > 0x7FF;
      const bool bad_extended = m.extended && m.id > 0x1FFFFFFF && m.id != 0x40000000u;
      if (bad_standard || bad_extended) {
        return Error{at(origin, line) + "BO_ " + std::string(*name) + ": id " +
                     std::to_string(*raw_id) + " is neither an 11-bit nor a flagged 29-bit id"};
      }
      m.name = std::string(*name);
      m.length = static_cast<int>(*len);
      if (const auto tx = sc.identifier()) m.transmitter = std::string(*tx);
      db.messages.push_back(std::move(m));
      current = &db.messages.back();
    } else if (*keyword == "SG_") {
      if (current == nullptr) return Error{at(origin, line) + "SG_ outside a BO_ message"};
      auto sig = parse_signal(sc, origin, line);
      if (!sig) return sig.error();
      const int bytes = current->length;
      // The last bit an Intel signal touches is start + length - 1; Motorola runs downwards.
      const int last_bit = sig->little_endian ? sig->start_bit + sig->length - 1 : sig->start_bit;
      if (last_bit >= bytes * 8 && current->id != 0x40000000u) {
        return Error{at(origin, line) + "SG_ " + sig->name + ": bits beyond the " +
                     std::to_string(bytes) + "-byte message " + current->name};
      }
      current->signals.push_back(std::move(sig).value());
    } else if (semicolon_terminated(*keyword)) {
      in_ns_block = false;
      const std::size_t end = statement_end(text, pos);
      if (end == std::string_view::npos) {
        return Error{at(origin, line) + std::string(*keyword) + ": missing ';'"};
      }
      const std::string_view stmt = text.substr(pos, end - pos);
      line += static_cast<int>(std::count(stmt.begin(), stmt.end(), '\n'));
      next = end + 1;
      // The rest of the physical line after ';' must be empty.
      Scanner body(stmt);
      body.identifier();
      if (*keyword == "VAL_") {
        const auto raw_id = body.integer();
        const auto sig_name = body.identifier();
        if (raw_id && sig_name) {  // "VAL_ <env var> ..." (no id) is for environment variables
          DbcSignal* s = find_signal(&db, static_cast<std::uint32_t>(*raw_id), *sig_name);
          if (s == nullptr) {
            return Error{at(origin, stmt_line) + "VAL_ " + std::to_string(*raw_id) + " " +
                         std::string(*sig_name) + ": no such signal"};
          }
          s->values.clear();
          while (!body.at_end()) {
            const auto v = body.integer();
            const auto label = body.quoted();
            if (!v || !label) {
              return Error{at(origin, stmt_line) + "VAL_ " + s->name +
                           ": expected <value> \"<text>\" pairs"};
            }
            s->values.emplace_back(*v, *label);
          }
        }
      } else if (*keyword == "SIG_VALTYPE_") {
        const auto raw_id = body.integer();
        const auto sig_name = body.identifier();
        body.literal(':');
        const auto type = body.integer();
        DbcSignal* s = raw_id && sig_name
                           ? find_signal(&db, static_cast<std::uint32_t>(*raw_id), *sig_name)
                           : nullptr;
        if (s == nullptr || !type || *type < 0 || *type > 2) {
          return Error{at(origin, stmt_line) + "SIG_VALTYPE_: expected '<id> <signal> : 0|1|2'"};
        }
        if ((*type == 1 && s->length != 32) || (*type == 2 && s->length != 64)) {
          return Error{at(origin, stmt_line) + "SIG_VALTYPE_ " + s->name +
                       ": float type needs a 32 (1) or 64 (2) bit signal"};
        }
        s->value_type = static_cast<DbcSignal::ValueType>(*type);
      }
      // CM_, BA_* and the rest carry documentation and attributes, not layout.
    } else {
      in_ns_block = false;
      // VERSION, BS_, BU_ and other one-line sections: nothing the decoder needs.
    }
    if (next <= eol) next = eol + 1;
    // Count the newline that ends this physical line (a ';' statement counted its own).
    if (next == eol + 1) ++line;
    pos = next;
  }
  return db;
}

Result<DbcDatabase> load_dbc(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return Error{path + ": cannot open"};
  std::ostringstream text;
  text << in.rdbuf();
  return parse_dbc(text.str(), path);
}

std::optional<std::int64_t> extract_raw(const DbcSignal& s, std::span<const std::uint8_t> data) {
  std::uint64_t raw = 0;
  if (s.length < 1 || s.length > 64) return std::nullopt;
  if (s.little_endian) {
    for (int i = 0; i < s.length; ++i) {
      const int bit = s.start_bit + i;
      if (static_cast<std::size_t>(bit / 8) >= data.size()) return std::nullopt;
      raw |= static_cast<std::uint64_t>((data[bit / 8] >> (bit % 8)) & 1u) << i;
    }
  } else {
    // Motorola: the start bit is the MSB; within a byte bits run 7..0, then the next byte's 7.
    int bit = s.start_bit;
    for (int i = 0; i < s.length; ++i) {
      if (bit < 0 || static_cast<std::size_t>(bit / 8) >= data.size()) return std::nullopt;
      raw = (raw << 1) | ((data[bit / 8] >> (bit % 8)) & 1u);
      bit = (bit % 8 == 0) ? bit + 15 : bit - 1;
    }
  }
  if (s.is_signed && s.length < 64 && ((raw >> (s.length - 1)) & 1u)) {
    raw |= ~0ull << s.length;
  }
  return static_cast<std::int64_t>(raw);
}

std::optional<double> decode_signal(const DbcSignal& s, std::span<const std::uint8_t> data) {
  const auto raw = extract_raw(s, data);
  if (!raw) return std::nullopt;
  double v = 0.0;
  if (s.value_type == DbcSignal::ValueType::kFloat32) {
    const auto bits = static_cast<std::uint32_t>(*raw);
    float f = 0.0f;
    std::memcpy(&f, &bits, sizeof(f));
    v = f;
  } else if (s.value_type == DbcSignal::ValueType::kFloat64) {
    const auto bits = static_cast<std::uint64_t>(*raw);
    std::memcpy(&v, &bits, sizeof(v));
  } else if (s.is_signed) {
    v = static_cast<double>(*raw);
  } else {
    v = static_cast<double>(static_cast<std::uint64_t>(*raw));
  }
  return v * s.factor + s.offset;
}

std::string_view value_name(const DbcSignal& s, std::int64_t raw) {
  for (const auto& [v, text] : s.values) {
    if (v == raw) return text;
  }
  return {};
}

std::vector<DecodedSignal> decode_message(const DbcMessage& msg,
                                          std::span<const std::uint8_t> data) {
  std::vector<DecodedSignal> out;
  std::optional<std::int64_t> selector;
  for (const auto& s : msg.signals) {
    if (s.multiplexer) selector = extract_raw(s, data);
  }
  for (const auto& s : msg.signals) {
    if (s.multiplexed && (!selector || *selector != *s.multiplexed)) continue;
    const auto raw = extract_raw(s, data);
    const auto value = decode_signal(s, data);
    if (!raw || !value) continue;
    out.push_back(DecodedSignal{&s, *raw, *value});
  }
  return out;
}

}  // namespace canyon
