// `canyon candump-decode LOG`: one JSON line per frame with the DBC's physical signal values.
#include "tools/canyon/candump_cmd.h"

#include <cstdio>
#include <fstream>
#include <memory>
#include <string>

#include "daemon/can_candump.h"
#include "daemon/can_dbc.h"
#include "drivers/common/json_line.h"

namespace canyon {
namespace {

struct CandumpArgs {
  std::string log;
  std::string dbc = "/usr/share/canyon/canyon.dbc";
  bool unknown = false;
};

int run_candump(const CandumpArgs& args) {
  auto db = load_dbc(args.dbc);
  if (!db) {
    std::fprintf(stderr, "canyon candump-decode: %s\n", db.error().message.c_str());
    return 1;
  }
  std::ifstream in(args.log == "-" ? "/dev/stdin" : args.log);
  if (!in) {
    std::fprintf(stderr, "canyon candump-decode: %s: cannot open\n", args.log.c_str());
    return 1;
  }
  std::string line;
  int line_no = 0;
  std::uint64_t frames = 0, decoded = 0, unknown = 0, bad = 0;
  while (std::getline(in, line)) {
    ++line_no;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.empty()) continue;
    auto rec = parse_candump_line(line);
    if (!rec) {
      if (++bad <= 10) {
        std::fprintf(stderr, "canyon candump-decode: %s:%d: %s\n", args.log.c_str(), line_no,
                     rec.error().message.c_str());
      }
      continue;
    }
    ++frames;
    const CanFrame& f = rec->frame;
    const DbcMessage* msg = f.rtr || f.error_frame ? nullptr : db->find(f.id, f.extended);
    if (msg == nullptr) {
      ++unknown;
      if (!args.unknown) continue;
    }
    char id[16];
    std::snprintf(id, sizeof(id), f.extended ? "0x%08X" : "0x%03X", f.id);
    JsonLine j;
    j.field("t_s", static_cast<double>(rec->time_us) * 1e-6)
        .field("interface", rec->interface)
        .field("id", id)
        .field("fd", f.fd)
        .field("len", static_cast<unsigned>(f.len));
    if (msg != nullptr) {
      ++decoded;
      j.field("message", msg->name);
      if (f.len < msg->length) j.field("short", true);
      j.begin_object("signals");
      for (const DecodedSignal& s : decode_message(*msg, f.payload())) {
        const std::string_view label = value_name(*s.signal, s.raw);
        if (label.empty()) {
          j.field(s.signal->name, s.value);
        } else {
          j.begin_object(s.signal->name).field("value", s.value).field("name", label).end_object();
        }
      }
      j.end_object();
    }
    std::puts(j.str().c_str());
  }
  std::fprintf(stderr,
               "canyon candump-decode: %llu frames, %llu decoded, %llu not in %s, %llu bad lines\n",
               static_cast<unsigned long long>(frames), static_cast<unsigned long long>(decoded),
               static_cast<unsigned long long>(unknown), args.dbc.c_str(),
               static_cast<unsigned long long>(bad));
  return bad == 0 ? 0 : 1;
}

}  // namespace

void add_candump_command(CLI::App& app) {
  auto args = std::make_shared<CandumpArgs>();
  CLI::App* cmd =
      app.add_subcommand("candump-decode", "Decode a `candump -L` log with a DBC into JSON lines");
  cmd->add_option("log", args->log, "candump -L log ('-' = stdin)")->required();
  cmd->add_option("--dbc", args->dbc, "CAN database")->capture_default_str();
  cmd->add_flag("--unknown", args->unknown, "Also print frames whose id is not in the DBC");
  cmd->callback([args] {
    const int rc = run_candump(*args);
    if (rc != 0) throw CLI::RuntimeError(rc);
  });
}

}  // namespace canyon
