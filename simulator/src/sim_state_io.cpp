// SimState to bytes and back (sim_state_io.h).
#include "vasculab/simulator/sim_state_io.h"

#include <cstring>
#include <type_traits>

#include "vasculab/common/error.h"
#include "vasculab/common/hash.h"

namespace vasculab {

namespace {

const char kMagic[] = "vasculab-simstate 2\n";
constexpr size_t kMagicSize = sizeof(kMagic) - 1;
constexpr size_t kHashSize = 64;  // hex SHA-256

// a contact slot's fields (Slot is const when writing)
template <class Io, class Slot>
void slot_fields(Io& io, Slot& sl) {
  io.value(sl.active);
  io.value(sl.sliding);
  io.vec(sl.anchor_mm);
  io.vec(sl.normal);
  io.value(sl.normal_force_N);
  io.value(sl.clearance_mm);
  io.vec(sl.queried_at_mm);
  io.value(sl.gap_mm);
  io.vec(sl.friction_force_N);
}

// a coaxial link's fields
template <class Io, class Link>
void link_fields(Io& io, Link& l) {
  io.value(l.inside);
  io.value(l.edge);
  io.value(l.t);
  io.vec(l.axis);
  io.value(l.anchored);
  io.value(l.anchor_s_mm);
  io.value(l.anchor_edge);
  io.value(l.anchor_t);
  io.value(l.sliding);
  io.value(l.normal_force_N);
  io.value(l.friction_force_N);
}

// one pass over every field, for writing and for reading (the same order both ways)
template <class Io>
void fields(Io& io, SimState& s) {
  io.value(s.time_s);
  io.value(s.steps);
  StepStats& st = s.stats;
  io.value(st.newton_iterations);
  io.value(st.residual_N);
  io.value(st.unconverged_steps);
  io.value(st.solver_failures);
  io.value(st.rate_limited_steps);
  io.value(st.pool_full_steps);
  io.value(st.coaxial_fallback_steps);
  io.value(st.contacts);
  io.value(st.coaxial_contacts);
  io.value(st.wall_events);
  io.value(st.max_wall_force_N);
  io.value(s.contact_count);
  io.count(s.contact_count, s.contacts.size(), "contacts");
  for (int c = 0; c < s.contact_count; ++c) {
    RodContact& k = s.contacts[c];
    io.value(k.rod);
    io.value(k.with);
    io.value(k.s_mm);
    io.vec(k.point_mm);
    io.vec(k.normal);
    io.value(k.normal_force_N);
    io.vec(k.friction_force_N);
    io.value(k.sliding);
  }
  for (RodState& r : s.rods) {
    io.value(r.n);
    io.nodes(r);
    const int n = r.n, size = 4 * n - 1;
    io.value(r.depth_mm);
    io.value(r.roll_rad);
    io.value(r.has_history);
    io.value(r.lm_shift);
    for (Eigen::VectorXd* v : {&r.q, &r.q_prev, &r.v, &r.q_old, &r.v_old}) io.array(v->data(), size);
    io.list(r.frames.tangent, n - 1);
    io.list(r.frames.d1, n - 1);
    io.list(r.frames.twist, n - 2);
    io.list(r.rest.edge_length_mm, n - 1);
    io.list(r.rest.ea_N, n - 1);
    io.list(r.rest.kappa_bar, n - 2);
    io.list(r.rest.ei_Nmm2, n - 2);
    io.list(r.rest.gj_Nmm2, n - 2);
    io.list(r.rest.twist_bar, n - 2);
    io.list(r.node_s_mm, n);
    io.list(r.node_mass, n);
    io.list(r.angle_inertia, n - 1);
    io.list(r.node_drag, n);
    io.list(r.slots, 2 * n);
    io.list(r.links, 2 * n);
    io.value(r.axial_force_N);
    io.value(r.torque_Nmm);
    io.vec(r.tip_mm);
    io.vec(r.tip_direction);
  }
}

struct Writer {
  std::string out;
  template <class T>
  void value(const T& v) {
    static_assert(std::is_trivially_copyable<T>::value, "plain values only");
    out.append(reinterpret_cast<const char*>(&v), sizeof v);
  }
  template <class V>
  void vec(const V& v) {
    for (int k = 0; k < v.size(); ++k) value(v[k]);
  }
  void array(const double* p, int count) { out.append(reinterpret_cast<const char*>(p), sizeof(double) * count); }
  void count(int, size_t, const char*) {}
  void nodes(const RodState&) {}
  void item(const ContactSlot& sl) { slot_fields(*this, sl); }
  void item(const CoaxialLink& l) { link_fields(*this, l); }
  void item(const Eigen::Vector3d& v) { vec(v); }
  void item(const Eigen::Vector2d& v) { vec(v); }
  void item(double v) { value(v); }
  template <class T>
  void list(const std::vector<T>& v, int count) {
    for (int k = 0; k < count; ++k) item(v[k]);
  }
};

struct Reader {
  const std::string& in;
  size_t at;
  size_t end;
  const InstrumentModel& model;
  size_t rod = 0;
  void need(size_t bytes) {
    if (end - at < bytes) throw InputError("state", "is truncated: it ends at byte " + std::to_string(end) + " inside a field");
  }
  template <class T>
  void value(T& v) {
    need(sizeof v);
    std::memcpy(&v, in.data() + at, sizeof v);
    at += sizeof v;
  }
  template <class V>
  void vec(V& v) {
    for (int k = 0; k < v.size(); ++k) value(v[k]);
  }
  void array(double* p, int count) {
    need(sizeof(double) * count);
    std::memcpy(p, in.data() + at, sizeof(double) * count);
    at += sizeof(double) * count;
  }
  void count(int c, size_t capacity, const char* what) {
    if (c < 0 || static_cast<size_t>(c) > capacity)
      throw InputError("state", std::string("holds ") + std::to_string(c) + " " + what + ": this model has room for " +
                                    std::to_string(capacity));
  }
  void nodes(RodState& r) {
    const int cap = model.rods[rod++].capacity_nodes;
    if (r.n < 3 || r.n > cap)
      throw InputError("state", "instrument " + std::to_string(rod - 1) + " has " + std::to_string(r.n) +
                                    " nodes: this model's pool holds 3 to " + std::to_string(cap));
  }
  void item(ContactSlot& sl) { slot_fields(*this, sl); }
  void item(CoaxialLink& l) { link_fields(*this, l); }
  void item(Eigen::Vector3d& v) { vec(v); }
  void item(Eigen::Vector2d& v) { vec(v); }
  void item(double& v) { value(v); }
  template <class T>
  void list(std::vector<T>& v, int count) {
    v.resize(static_cast<size_t>(count));  // within the capacity init_state reserved
    for (int k = 0; k < count; ++k) item(v[k]);
  }
};

}  // namespace

std::string save_state(const SimState& state) {
  Writer w;
  w.out.assign(kMagic, kMagicSize);
  const int rods = static_cast<int>(state.rods.size());
  w.value(rods);
  fields(w, const_cast<SimState&>(state));  // the writer only reads
  w.out += sha256_hex(w.out);
  return w.out;
}

void restore_state(const InstrumentModel& model, const std::string& bytes, SimState& state) {
  if (bytes.size() < kMagicSize + kHashSize || bytes.compare(0, kMagicSize, kMagic) != 0)
    throw InputError("state", "is not a saved simulation state (it does not start with \"vasculab-simstate 2\")");
  const size_t end = bytes.size() - kHashSize;
  if (sha256_hex(bytes.substr(0, end)) != bytes.substr(end))
    throw InputError("state", "is corrupted: its SHA-256 does not match its contents");
  if (state.rods.size() != model.rods.size())
    throw InputError("state", "the state to restore into was not made for this model (" + std::to_string(state.rods.size()) +
                                  " rods, the model has " + std::to_string(model.rods.size()) + ")");
  Reader r{bytes, kMagicSize, end, model};
  int rods = 0;
  r.value(rods);
  if (rods != static_cast<int>(model.rods.size()))
    throw InputError("state", "holds " + std::to_string(rods) + " instruments: this model has " + std::to_string(model.rods.size()));
  SimState restored = state;  // all or nothing
  fields(r, restored);
  if (r.at != end) throw InputError("state", "has " + std::to_string(end - r.at) + " bytes left over after its last field");
  state = restored;  // copy-assignment keeps the capacity init_state gave state's buffers
}

}  // namespace vasculab
