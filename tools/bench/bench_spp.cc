// End-to-end SPP speed: `canyon solve` against RTKLIB's `rnx2rtkp -p 0` on the same files.
// Prints the ratio and exits non-zero when canyon is not at least `--min-ratio` (default 3)
// times faster (tools/bench/vs_rtklib.h).
#include <string>
#include <vector>

#include "tools/bench/vs_rtklib.h"

namespace {

using canyon::bench::Comparison;

Comparison spp(const std::string& name, const std::string& obs_gz,
               const std::vector<std::string>& navs, const std::string& systems_rtklib,
               const std::string& systems_canyon) {
  Comparison c;
  c.name = name;
  c.required_file = obs_gz;
  c.canyon_args = [=] {
    const std::string out = (canyon::bench::work_dir() / (name + "_canyon.pos")).string();
    std::vector<std::string> args = {std::string(CANYON_BIN_DIR) + "/canyon",
                                     "solve",
                                     "--obs",
                                     canyon::bench::plain_obs(obs_gz, name),
                                     "--systems",
                                     systems_canyon,
                                     "--out",
                                     out};
    for (const auto& n : navs) args.insert(args.end(), {"--nav", n});
    return args;
  };
  c.rtklib_args = [=] {
    const std::string out = (canyon::bench::work_dir() / (name + "_rtklib.pos")).string();
    std::vector<std::string> args = {
        "rnx2rtkp",     "-p", "0", "-sys",
        systems_rtklib, "-o", out, canyon::bench::plain_obs(obs_gz, name)};
    args.insert(args.end(), navs.begin(), navs.end());
    return args;
  };
  return c;
}

}  // namespace

int main(int argc, char** argv) {
  const std::string root = CANYON_SHARED_DATA;
  const std::string tst = root + "/urbannav_hk_20190428_tst/";
  const std::string berlin = root + "/smartloc_berlin_potsdamer_platz/";
  return canyon::bench::run_comparisons(
      argc, argv, "bench_spp", "rnx2rtkp",
      {spp("urbannav_tst_2019", tst + "COM3_190428_124409.obs.gz",
           {tst + "hksc1180.19n", tst + "hksc1180.19b"}, "G,C", "GC"),
       spp("smartloc_berlin", berlin + "Berlin_Potsdamer_Platz.obs.gz",
           {berlin + "brdc1580.16n", berlin + "brdc1580.16g"}, "G,R", "GR")});
}
