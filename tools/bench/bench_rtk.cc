// End-to-end RTK speed: `canyon solve --mode rtk` against RTKLIB's `rnx2rtkp -p 2` (kinematic)
// on the same files. Prints the ratio and exits non-zero when canyon is not at least
// `--min-ratio` (default 3) times faster (tools/bench/vs_rtklib.h).
#include <sstream>
#include <string>
#include <vector>

#include "tools/bench/vs_rtklib.h"

namespace {

using canyon::bench::Comparison;

// base_llh "lat,lon,h" (the data set's base position) is given to both programs.
Comparison rtk(const std::string& name, const std::string& obs_gz, const std::string& base_gz,
               const std::vector<std::string>& navs, const std::string& base_llh,
               const std::string& systems_canyon) {
  Comparison c;
  c.name = name;
  c.required_file = obs_gz;
  c.canyon_args = [=] {
    const std::string out = (canyon::bench::work_dir() / (name + "_canyon.pos")).string();
    std::vector<std::string> args = {std::string(CANYON_BIN_DIR) + "/canyon",
                                     "solve",
                                     "--mode",
                                     "rtk",
                                     "--obs",
                                     canyon::bench::plain_obs(obs_gz, name + "_rover"),
                                     "--base",
                                     canyon::bench::plain_obs(base_gz, name + "_base"),
                                     "--base-pos",
                                     base_llh,
                                     "--systems",
                                     systems_canyon,
                                     "--out",
                                     out,
                                     "--quiet"};
    for (const auto& n : navs) args.insert(args.end(), {"--nav", n});
    return args;
  };
  // rnx2rtkp options of the comparison (tools/bench/rtk_rnx2rtkp.conf holds the same as a conf
  // file for -k): kinematic, L1+L2, 15 deg mask, base position as given.
  c.rtklib_args = [=] {
    const std::string out = (canyon::bench::work_dir() / (name + "_rtklib.pos")).string();
    std::vector<std::string> args = {"rnx2rtkp", "-p", "2", "-f", "2", "-m", "15", "-l"};
    std::string llh = base_llh;
    for (char& ch : llh) {
      if (ch == ',') ch = ' ';
    }
    std::istringstream ss(llh);
    for (std::string tok; ss >> tok;) args.push_back(tok);
    args.insert(args.end(), {"-o", out, canyon::bench::plain_obs(obs_gz, name + "_rover"),
                             canyon::bench::plain_obs(base_gz, name + "_base")});
    args.insert(args.end(), navs.begin(), navs.end());
    return args;
  };
  return c;
}

}  // namespace

int main(int argc, char** argv) {
  const std::string nagoya = std::string(CANYON_SHARED_DATA) + "/matrtklib_static_nagoya_rtk/";
  return canyon::bench::run_comparisons(
      argc, argv, "bench_rtk", "rnx2rtkp",
      {rtk("nagoya_rtk", nagoya + "rover.obs.gz", nagoya + "base.obs.gz", {nagoya + "base.nav"},
           "35.134707705,136.977577939,104.853", "GECJ")});
}
