// Headless pictures of a MuJoCo body: MuJoCo's own renderer (mjv_/mjr_) drawing into an OSMesa
// (Mesa's software OpenGL) context, so no display, X server or GPU is needed (docs/design/0065).
//
//   OffscreenRenderer r(env.model(), 640, 480, "");   // "" = the tracking camera on the torso
//   const std::vector<unsigned char>& rgb = r.render(env.data());   // rows top first
//
// Needs ODM_MUJOCO_OSMESA (OSMesa found at configure time). The camera: a named camera of the
// model, or by default a free camera that tracks the first body under the world (the torso of
// every Gymnasium and Unimal body) from the side, at a distance set by the model's extent.
#pragma once

#include <GL/osmesa.h>
#include <mujoco/mujoco.h>

#include <algorithm>
#include <cmath>
#include <memory>
#include <string>
#include <vector>

#include "odm/core/error.hpp"

namespace odm::mujoco {

class OffscreenRenderer {
 public:
  OffscreenRenderer(const mjModel* model, int width, int height, const std::string& camera)
      : width_(width), height_(height) {
    if (width < 16 || height < 16 || width > 4096 || height > 4096)
      throw ValueError("render: the image is " + std::to_string(width) + " x " + std::to_string(height) +
                       "; width and height must be in [16, 4096]");
    // A private copy of the model: its offscreen buffer size is the image size.
    model_.reset(mj_copyModel(nullptr, model));
    if (!model_) throw IoError("render: could not copy the MuJoCo model (out of memory?)");
    model_->vis.global.offwidth = width;
    model_->vis.global.offheight = height;
    mjv_defaultCamera(&camera_);
    if (camera.empty()) {
      camera_.type = mjCAMERA_TRACKING;
      camera_.trackbodyid = model_->nbody > 1 ? 1 : 0;
      track_ = true;  // its distance is set by the body's size at the first picture
      camera_.azimuth = 90;  // from -y: a planar body's +x runs to the right
      camera_.elevation = -15;
    } else {
      const int id = mj_name2id(model_.get(), mjOBJ_CAMERA, camera.c_str());
      if (id < 0) {
        std::string known;
        for (int c = 0; c < model_->ncam; ++c)
          known += std::string(c ? ", " : "") + mj_id2name(model_.get(), mjOBJ_CAMERA, c);
        throw ValueError("--camera: the body has no camera '" + camera + "' (" +
                         (known.empty() ? "it has no cameras at all" : "its cameras: " + known) +
                         "); leave --camera out for the tracking camera");
      }
      camera_.type = mjCAMERA_FIXED;
      camera_.fixedcamid = id;
    }
    gl_ = OSMesaCreateContextExt(OSMESA_RGBA, 24, 8, 0, nullptr);
    if (gl_ == nullptr)
      throw IoError("render: no OpenGL context: OSMesa could not create one (is Mesa's libOSMesa installed?)");
    buffer_.resize(std::size_t(width) * std::size_t(height) * 4);
    if (!OSMesaMakeCurrent(gl_, buffer_.data(), GL_UNSIGNED_BYTE, width, height)) {
      OSMesaDestroyContext(gl_);
      throw IoError("render: no OpenGL context: OSMesaMakeCurrent failed");
    }
    mjv_defaultOption(&option_);
    mjv_defaultScene(&scene_);
    mjr_defaultContext(&context_);
    mjv_makeScene(model_.get(), &scene_, 2000);
    mjr_makeContext(model_.get(), &context_, mjFONTSCALE_100);
    mjr_setBuffer(mjFB_OFFSCREEN, &context_);
    if (context_.currentBuffer != mjFB_OFFSCREEN) {
      release();
      throw IoError("render: no OpenGL context: MuJoCo's offscreen buffer is not available");
    }
    flipped_.resize(std::size_t(width) * std::size_t(height) * 3);
    rgb_.resize(flipped_.size());
  }
  OffscreenRenderer(const OffscreenRenderer&) = delete;
  OffscreenRenderer& operator=(const OffscreenRenderer&) = delete;
  ~OffscreenRenderer() { release(); }

  int width() const { return width_; }
  // Takes over what a task rewrites in its model per episode (Unimal VT and obstacles: geom
  // places and sizes, height-field heights) from `source`, the model this renderer was made
  // from, and sends the height fields to the GPU again (mjr_makeContext sent them once).
  void follow_world(const mjModel* source) {
    if (source->ngeom != model_->ngeom || source->nhfielddata != model_->nhfielddata)
      throw ValueError("render: follow_world: another model than the one this renderer drew");
    std::copy_n(source->geom_pos, 3 * source->ngeom, model_->geom_pos);
    std::copy_n(source->geom_size, 3 * source->ngeom, model_->geom_size);
    std::copy_n(source->geom_rbound, source->ngeom, model_->geom_rbound);
    std::copy_n(source->hfield_data, source->nhfielddata, model_->hfield_data);
    OSMesaMakeCurrent(gl_, buffer_.data(), GL_UNSIGNED_BYTE, width_, height_);
    for (int h = 0; h < model_->nhfield; ++h) mjr_uploadHField(model_.get(), &context_, h);
  }
  int height() const { return height_; }

  // The picture of data's current state (positions as the last mj_step or mj_forward left them).
  // The buffer is reused: the reference stays valid until the next call.
  const std::vector<unsigned char>& render(mjData* data) {
    OSMesaMakeCurrent(gl_, buffer_.data(), GL_UNSIGNED_BYTE, width_, height_);
    if (track_ && !distance_set_) frame_body(data);
    mjv_updateScene(model_.get(), data, &option_, nullptr, &camera_, mjCAT_ALL, &scene_);
    const mjrRect viewport = {0, 0, width_, height_};
    mjr_render(viewport, &scene_, &context_);
    mjr_readPixels(flipped_.data(), nullptr, viewport, &context_);
    const std::size_t row = std::size_t(width_) * 3;  // OpenGL's rows run bottom up
    for (int y = 0; y < height_; ++y)
      std::copy_n(flipped_.data() + std::size_t(height_ - 1 - y) * row, row, rgb_.data() + std::size_t(y) * row);
    return rgb_;
  }

 private:
  struct FreeModel {
    void operator()(mjModel* m) const { mj_deleteModel(m); }
  };
  // The tracking camera's distance: 2.5 times the body's radius around the tracked body (geoms
  // not on the world body; the model's own extent counts the floor).
  void frame_body(const mjData* d) {
    const mjtNum* centre = d->xpos + 3 * camera_.trackbodyid;
    double radius = 0.1;
    for (int g = 0; g < model_->ngeom; ++g) {
      if (model_->geom_bodyid[g] == 0) continue;  // the world's: floors, terrain, obstacles
      const mjtNum* p = d->geom_xpos + 3 * g;
      const double r = std::sqrt((p[0] - centre[0]) * (p[0] - centre[0]) + (p[1] - centre[1]) * (p[1] - centre[1]) +
                                 (p[2] - centre[2]) * (p[2] - centre[2])) + model_->geom_rbound[g];
      radius = std::max(radius, r);
    }
    camera_.distance = 2.5 * radius;
    distance_set_ = true;
  }
  void release() {
    if (gl_ == nullptr) return;
    mjr_freeContext(&context_);
    mjv_freeScene(&scene_);
    OSMesaDestroyContext(gl_);
    gl_ = nullptr;
  }
  int width_, height_;
  std::unique_ptr<mjModel, FreeModel> model_;
  OSMesaContext gl_ = nullptr;
  bool track_ = false, distance_set_ = false;
  std::vector<unsigned char> buffer_, flipped_, rgb_;
  mjvCamera camera_;
  mjvOption option_;
  mjvScene scene_;
  mjrContext context_;
};

}  // namespace odm::mujoco
