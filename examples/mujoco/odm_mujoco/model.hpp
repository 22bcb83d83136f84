// Loading an MJCF file into a shared, read-only mjModel.
//
// mj_loadXML reports every problem (missing file, bad XML, unknown attribute, compile error)
// through its error buffer, so loading needs no handler; we turn a failure into odm::ValueError
// naming the file. The model is shared by every environment copy (mj_step only reads it); each
// copy owns its own mjData.
#pragma once

#include <mujoco/mujoco.h>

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
}  // namespace detail

// Loads an MJCF file. Throws ValueError naming the file when it is missing or does not compile.
inline ModelPtr load_model(const std::filesystem::path& file) {
  install_handlers();
  if (!std::filesystem::is_regular_file(file))
    throw ValueError("odm::mujoco: cannot load MJCF '" + file.string() + "': no such file");
  char error[1024] = "";
  mjModel* m = mj_loadXML(file.string().c_str(), nullptr, error, sizeof error);
  detail::check_loaded(m, "'" + file.string() + "'", error);
  return detail::own(m);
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
  return detail::own(m);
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
