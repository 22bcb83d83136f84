// `odm generate --count N --seed S --out DIR`: N bodies from the generator
// (examples/mujoco/odm_mujoco/unimal_generator.hpp), written as DIR/xml/<name>.xml and
// DIR/metadata/<name>.json, the layout of the Unimal-100 folder, so `--unimal DIR` reads them.
// The same seed gives byte-identical files. A file that is already there with other bytes is
// refused (nothing is overwritten); one with the same bytes is left as it is.
#include "generate_command.hpp"

#include <climits>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <system_error>

#include "../common/cli.hpp"
#include "odm_mujoco/unimal_generator.hpp"

namespace odm::examples {
namespace {

namespace fs = std::filesystem;

// Whole or not at all: a temporary beside the file, renamed over it once written.
void write_whole(const fs::path& file, const std::string& text) {
  std::error_code ec;
  if (fs::exists(file, ec)) {
    if (mujoco::read_text_file(file) == text) return;
    throw std::invalid_argument("--out: " + file.string() +
                                " already exists with other contents; choose another --out or seed");
  }
  const fs::path tmp = file.string() + ".tmp";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    out << text;
    out.flush();
    if (!out) {
      fs::remove(tmp, ec);
      throw IoError("cannot write " + tmp.string());
    }
  }
  fs::rename(tmp, file, ec);
  if (ec) throw IoError("cannot rename " + tmp.string() + " to " + file.string() + ": " + ec.message());
}

}  // namespace

int generate(int argc, char** argv) {
  Cli cli(argc, argv,
          "odm generate --count N --seed S --out DIR: new Unimal-like bodies (DERL's ranges), each "
          "checked not to touch itself at rest and to stand for --stand-steps zero-action steps; "
          "written as DIR/xml/gen-S-<i>.xml and DIR/metadata/gen-S-<i>.json (docs/worlds.md)");
  const long count = cli.integer("count", 1, 1, 100000);
  const long seed = cli.integer("seed", 0, 0, LONG_MAX);
  const std::string out = cli.text("out", "");
  mujoco::GeneratorConfig cfg;
  cfg.min_limbs = int(cli.integer("min-limbs", cfg.min_limbs, 1, mujoco::kUnimalMaxLimbs - 1));
  cfg.max_limbs = int(cli.integer("max-limbs", cfg.max_limbs, 1, mujoco::kUnimalMaxLimbs - 1));
  cfg.tries = int(cli.integer("tries", cfg.tries, 1, 1000000));
  cfg.stand_steps = int(cli.integer("stand-steps", cfg.stand_steps, 1, 100000));
  if (!cli.finish()) return 0;
  if (out.empty()) throw std::invalid_argument("--out: give the folder to write the bodies to");
  if (cfg.max_limbs < cfg.min_limbs)
    throw std::invalid_argument("--max-limbs " + std::to_string(cfg.max_limbs) + " is below --min-limbs " +
                                std::to_string(cfg.min_limbs));
  const fs::path dir(out);
  std::error_code ec;
  for (const fs::path& sub : {dir / "xml", dir / "metadata"}) {
    fs::create_directories(sub, ec);
    if (!fs::is_directory(sub, ec))
      throw std::invalid_argument("--out: cannot make the folder " + sub.string());
  }
  long tries = 0, small = 0, collision = 0, stand = 0;
  for (long i = 0; i < count; ++i) {
    const mujoco::GeneratedUnimal b = mujoco::generate_unimal(std::uint64_t(seed), int(i), cfg);
    write_whole(dir / "xml" / (b.name + ".xml"), b.xml);
    write_whole(dir / "metadata" / (b.name + ".json"), b.metadata);
    tries += b.tries;
    small += b.refused_small;
    collision += b.refused_collision;
    stand += b.refused_stand;
    std::printf("%s: %zu limbs, accepted at try %d\n", (dir / "xml" / (b.name + ".xml")).string().c_str(),
                b.design.limbs.size(), b.tries);
  }
  std::printf("%ld bodies in %s: %ld designs drawn, refused %ld that touched themselves at rest, "
              "%ld that could not stand, %ld that grew too few limbs\n",
              count, dir.string().c_str(), tries, collision, stand, small);
  return 0;
}

}  // namespace odm::examples
