// The session's window over GLFW and OpenGL 1.1 (a textured quad): session_window.h.
#include "vasculab/scenarios/session_window.h"

#include <GLFW/glfw3.h>

#include <cstdio>

#include "vasculab/common/error.h"
#include "vasculab/haptics/glfw_devices.h"

namespace vasculab {

struct SessionWindow::Impl {
  GlfwUser glfw{"run"};
  GLFWwindow* window = nullptr;
  GLuint texture = 0;
};

SessionWindow::SessionWindow(const SessionFluoro& fluoro, const std::string& title, int pixels)
    : impl_(std::make_unique<Impl>()), fluoro_(fluoro), title_(title) {
  glfwDefaultWindowHints();
  glfwWindowHint(GLFW_CONTEXT_VERSION_MAJOR, 1);
  glfwWindowHint(GLFW_CONTEXT_VERSION_MINOR, 1);
  impl_->window = glfwCreateWindow(pixels, pixels, title_.c_str(), nullptr, nullptr);
  if (!impl_->window)
    throw RuntimeError("run: the session's window could not be opened (no OpenGL on this display?); run with --headless");
  glfwMakeContextCurrent(impl_->window);
  glfwSwapInterval(0);  // never wait for the screen: the session paces itself
  glGenTextures(1, &impl_->texture);
  glBindTexture(GL_TEXTURE_2D, impl_->texture);
  glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MIN_FILTER, GL_LINEAR);
  glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MAG_FILTER, GL_LINEAR);
  glPixelStorei(GL_UNPACK_ALIGNMENT, 1);
  glClearColor(0.f, 0.f, 0.f, 1.f);
  glClear(GL_COLOR_BUFFER_BIT);
  glfwSwapBuffers(impl_->window);
}

SessionWindow::~SessionWindow() {
  if (impl_->window) {
    glfwMakeContextCurrent(impl_->window);
    glDeleteTextures(1, &impl_->texture);
    glfwDestroyWindow(impl_->window);
  }
}

void SessionWindow::on_step(const SessionModel& m, const SessionControls& /*controls*/, const SessionState& s) {
  if (s.time_s - last_draw_s_ < 0.016 - 1e-9) return;
  last_draw_s_ = s.time_s;
  glfwPollEvents();
  if (glfwWindowShouldClose(impl_->window) == GLFW_TRUE || glfwGetKey(impl_->window, GLFW_KEY_ESCAPE) == GLFW_PRESS) {
    closed_ = true;
    return;
  }
  // the title: time, fluoroscopy, goals
  char status[256];
  std::snprintf(status, sizeof status, "%s   t %.1f s   %s   goals %d/%zu", title_.c_str(), s.time_s, s.fluoro_on ? "FLUORO" : "hold",
                s.goals_done, m.goal_target.size());
  glfwSetWindowTitle(impl_->window, status);
  glfwMakeContextCurrent(impl_->window);
  if (fluoro_.frames_rendered() != last_rendered_ && !fluoro_.last_frame().empty()) {
    last_rendered_ = fluoro_.frames_rendered();
    glBindTexture(GL_TEXTURE_2D, impl_->texture);
    glTexImage2D(GL_TEXTURE_2D, 0, GL_LUMINANCE, fluoro_.width(), fluoro_.height(), 0, GL_LUMINANCE, GL_UNSIGNED_BYTE,
                 fluoro_.last_frame().data());
    ++shown_;
  }
  int w = 0, h = 0;
  glfwGetFramebufferSize(impl_->window, &w, &h);
  glViewport(0, 0, w, h);
  glClear(GL_COLOR_BUFFER_BIT);
  if (last_rendered_ >= 0) {
    // the image's row 0 at the top
    glEnable(GL_TEXTURE_2D);
    glBindTexture(GL_TEXTURE_2D, impl_->texture);
    glBegin(GL_QUADS);
    glTexCoord2f(0.f, 1.f);
    glVertex2f(-1.f, -1.f);
    glTexCoord2f(1.f, 1.f);
    glVertex2f(1.f, -1.f);
    glTexCoord2f(1.f, 0.f);
    glVertex2f(1.f, 1.f);
    glTexCoord2f(0.f, 0.f);
    glVertex2f(-1.f, 1.f);
    glEnd();
    glDisable(GL_TEXTURE_2D);
  }
  glfwSwapBuffers(impl_->window);
}

}  // namespace vasculab
