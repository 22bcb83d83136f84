// Loading an MJCF file into a shared, read-only mjModel.
//
// mj_loadXML reports every problem (missing file, bad XML, unknown attribute, compile error)
// through its error buffer, so loading needs no handler; we turn a failure into odm::ValueError
// naming the file. The model is shared by every environment copy (mj_step only reads it); each
// copy owns its own mjData.
#pragma once

#include <mujoco/mujoco.h>

#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <memory>
#include <sstream>
#include <string>

#include "odm/core/error.hpp"
#include "odm_mujoco/handlers.hpp"

namespace odm::mujoco {

using ModelPtr = std::shared_ptr<const mjModel>;

struct DataDeleter {
  void operator()(mjData* d) const { mj_deleteData(d); }
};
using DataPtr = std::unique_ptr<mjData, DataDeleter>;

namespace detail {
inline ModelPtr own(mjModel* m) {
  return ModelPtr(m, [](const mjModel* p) { mj_deleteModel(const_cast<mjModel*>(p)); });
}
inline void check_loaded(const mjModel* m, const std::string& what, const char* error) {
  if (!m) {
    std::string msg = error;
    while (!msg.empty() && (msg.back() == '\n' || msg.back() == ' ')) msg.pop_back();
    throw ValueError("odm::mujoco: cannot load MJCF " + what + ": " + msg);
  }
}

// Limits on what a compiled model may ask for. A negative or huge timestep compiles, but every
// episode then lasts one step; a huge njmax or nstack compiles too, then mj_makeData asks for
// gigabytes. Both are refused here, naming the value and the allowed range.
constexpr double kMaxTimestep = 0.1;                    // s; the bodies here use 0.002-0.01
constexpr double kMaxDataBytes = 1024.0 * 1024 * 1024;  // one mjData's stack (nstack doubles)
inline std::string number(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.6g", v);
  return buf;
}
inline ModelPtr checked(mjModel* raw, const std::string& what) {
  ModelPtr m = own(raw);
  const double dt = m->opt.timestep;
  if (!(dt > 0 && dt <= kMaxTimestep))
    throw ValueError("odm::mujoco: MJCF " + what + ": option timestep = " + number(dt) +
                     " s is out of range: must be in (0, " + number(kMaxTimestep) + "]");
  const double bytes = double(m->nstack) * sizeof(mjtNum);
  if (m->njmax < 0 || m->nconmax < 0 || m->nstack < 0 || bytes > kMaxDataBytes)
    throw ValueError("odm::mujoco: MJCF " + what + ": size njmax = " + std::to_string(m->njmax) +
                     ", nconmax = " + std::to_string(m->nconmax) + " give a stack of " +
                     std::to_string(m->nstack) + " values (" + number(bytes / 1048576) +
                     " MB) per simulation: must be at most " + number(kMaxDataBytes / 1048576) +
                     " MB");
  return m;
}
}  // namespace detail

// Loads an MJCF file. Throws ValueError naming the file when it is missing, does not compile, or
// asks for a timestep or sizes out of range (detail::checked).
inline ModelPtr load_model(const std::filesystem::path& file) {
  install_handlers();
  if (!std::filesystem::is_regular_file(file))
    throw ValueError("odm::mujoco: cannot load MJCF '" + file.string() + "': no such file");
  char error[1024] = "";
  mjModel* m = mj_loadXML(file.string().c_str(), nullptr, error, sizeof error);
  detail::check_loaded(m, "'" + file.string() + "'", error);
  return detail::checked(m, "'" + file.string() + "'");
}

// Loads MJCF text held in memory (through MuJoCo's virtual file system); `name` is used in
// messages. Files the text includes must also be in memory, so this suits self-contained MJCF.
inline ModelPtr load_model_from_string(const std::string& xml, const std::string& name) {
  install_handlers();
  // mjVFS holds 2000 file names inline (about 2 MB): on the heap, once per load.
  auto vfs = std::make_unique<mjVFS>();
  mj_defaultVFS(vfs.get());
  const std::string file = "odm_model.xml";
  if (mj_makeEmptyFileVFS(vfs.get(), file.c_str(), int(xml.size())) != 0)
    throw ValueError("odm::mujoco: cannot load MJCF '" + name + "': virtual file system full");
  const int slot = mj_findFileVFS(vfs.get(), file.c_str());
  std::memcpy(vfs->filedata[slot], xml.data(), xml.size());
  char error[1024] = "";
  mjModel* m = mj_loadXML(file.c_str(), vfs.get(), error, sizeof error);
  mj_deleteVFS(vfs.get());
  detail::check_loaded(m, "'" + name + "'", error);
  return detail::checked(m, "'" + name + "'");
}

inline std::string read_text_file(const std::filesystem::path& file) {
  std::ifstream in(file, std::ios::binary);
  if (!in) throw ValueError("odm::mujoco: cannot read '" + file.string() + "': no such file");
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

inline std::string body_name(const mjModel* m, int body) {
  const char* n = mj_id2name(m, mjOBJ_BODY, body);
  return n ? n : "body" + std::to_string(body);
}
inline std::string joint_name(const mjModel* m, int joint) {
  const char* n = mj_id2name(m, mjOBJ_JOINT, joint);
  return n ? n : "joint" + std::to_string(joint);
}

}  // namespace odm::mujoco
