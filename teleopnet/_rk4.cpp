// teleopnet._rk4: the RK4 step of teleopnet.arm.Arm in C++, an optional speed-up.
//
// teleopnet/arm.py (Arm._rk4) is the reference and the readable source of the integrator; this
// file repeats its float operations one for one, in the same order, so that both give the same
// bits (tests/test_native_rk4.py checks it). Compiled with -ffp-contract=off (no fused
// multiply-add) and calling the aba instantiation exported by libpinocchio_default.so (the
// extern template declarations that PINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION enables), not a copy
// compiled here (pin.aba's Python binding runs its own copy of that code, instantiated for VectorXd
// in the same pin build; the test shows the two give the same bits). The pin.Model reaches C++
// through model.saveToString() (Boost text archive, doubles printed with 17 digits: exact); the
// extension holds its own Model and Data.
//
// ABI: the Model built here is passed to libpinocchio_default.so's aba, so this file must be
// compiled against the headers of the same pin release that is imported at run time (arm.py
// compares PINOCCHIO_VERSION with pinocchio.__version__ and uses Python otherwise) and with the
// library's vector width (SSE2: Eigen's alignment, hence the layout of Model and Data, depends on
// it; hence the #error below).

#if defined(__AVX__)
#error "teleopnet._rk4 must be compiled without AVX (the pin wheel is built for baseline x86-64)"
#endif
#ifndef PINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION
#error "define PINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION to call libpinocchio_default.so's aba"
#endif

#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <pinocchio/multibody.hpp>
#include <pinocchio/serialization.hpp>

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <string>

namespace py = pybind11;

namespace
{
  using Vec = Eigen::VectorXd;
  using CRef = Eigen::Ref<const Vec>;
  using Array = py::array_t<double, py::array::c_style | py::array::forcecast>;

  class Rk4
  {
  public:
    explicit Rk4(const std::string & archive)
    {
      model_.loadFromString(archive);
      for (pinocchio::JointIndex j = 1; j < static_cast<pinocchio::JointIndex>(model_.njoints); ++j)
        if (model_.joints[j].nq() != 1 || model_.joints[j].nv() != 1)
          throw std::invalid_argument("teleopnet._rk4: only 1-DOF joints (nq == nv)");
      data_ = pinocchio::Data(model_);
      n_ = model_.nv;
      for (Vec * w : {&a1_, &a2_, &a3_, &hv_, &v2_, &v3_, &v4_, &qs_})
        w->setZero(n_);
    }

    int nq() const { return static_cast<int>(n_); }

    // One classical RK4 step of M q̈ + C q̇ + g = τ with τ held; see Arm._rk4 for the stages
    // and the combination (the same operations, element by element, in the same order).
    py::tuple step(const Array & q_in, const Array & v_in, const Array & tau_in, double dt)
    {
      const double * q = vec(q_in, "q");
      const double * v = vec(v_in, "v");
      const double * tau = vec(tau_in, "tau");
      const Eigen::Index n = n_;
      const CRef Q(Eigen::Map<const Vec>(q, n)), V(Eigen::Map<const Vec>(v, n));
      const CRef T(Eigen::Map<const Vec>(tau, n));
      const double h = 0.5 * dt;

      a1_ = aba(Q, V, T);
      for (Eigen::Index i = 0; i < n; ++i)
      {
        hv_[i] = h * v[i];
        v2_[i] = h * a1_[i] + v[i];
        qs_[i] = q[i] + hv_[i];
      }
      a2_ = aba(qs_, v2_, T); // stage 2 at (q + h v, v + h a1)
      for (Eigen::Index i = 0; i < n; ++i)
      {
        v3_[i] = h * a2_[i] + v[i];
        qs_[i] = h * v2_[i] + q[i];
      }
      a3_ = aba(qs_, v3_, T); // stage 3 at (q + h v2, v + h a2)
      for (Eigen::Index i = 0; i < n; ++i)
      {
        qs_[i] = dt * v3_[i] + q[i];
        v4_[i] = dt * a3_[i] + v[i];
      }
      const Vec & a4 = aba(qs_, v4_, T); // stage 4 at (q + dt v3, v + dt a3)

      Array q_out(n), v_out(n);
      double * qo = q_out.mutable_data();
      double * vo = v_out.mutable_data();
      const double cv = dt / 6.0, cq = dt * dt / 6.0;
      for (Eigen::Index i = 0; i < n; ++i)
      {
        const double s = (a1_[i] + a2_[i]) + a3_[i];           // a1 + a2 + a3
        vo[i] = ((((a2_[i] + a3_[i]) + s) + a4[i]) * cv) + v[i]; // v + dt/6 (a1+2a2+2a3+a4)
        qo[i] = ((s * cq) + (hv_[i] * 2.0)) + q[i];              // q + dt v + dt²/6 (a1+a2+a3)
      }
      return py::make_tuple(std::move(q_out), std::move(v_out));
    }

    // u += g(q) in place: Arm.add_gravity's Python path (the same Pinocchio function, then one
    // addition per element as NumPy's in-place +=), without the bindings' copy of g into a
    // new array. u must be the caller's own float64 (nq,) array: a converted copy would be
    // updated instead, so anything else is refused (the caller then takes the Python path).
    void add_gravity(py::array & u_in, const Array & q_in)
    {
      if (!py::isinstance<py::array_t<double>>(u_in) || u_in.ndim() != 1 || u_in.shape(0) != n_
          || !(u_in.flags() & py::array::c_style) || !u_in.writeable())
        throw py::value_error("u must be a writable float64 array of shape (nq,)");
      double * u = static_cast<double *>(u_in.mutable_data());
      const CRef Q(Eigen::Map<const Vec>(vec(q_in, "q"), n_));
      const Vec & g = pinocchio::computeGeneralizedGravity<
        double, 0, pinocchio::JointCollectionDefaultTpl, CRef>(model_, data_, Q);
      for (Eigen::Index i = 0; i < n_; ++i)
        u[i] += g[i];
    }

  private:
    const Vec & aba(const CRef & q, const CRef & v, const CRef & tau)
    {
      // explicit template arguments: the instantiation libpinocchio_default.so exports
      return pinocchio::aba<double, 0, pinocchio::JointCollectionDefaultTpl, CRef, CRef, CRef>(
        model_, data_, q, v, tau, pinocchio::Convention::LOCAL);
    }

    const double * vec(const Array & a, const char * what) const
    {
      if (a.ndim() != 1 || a.shape(0) != n_)
        throw py::value_error(std::string(what) + " must have shape (nq,)");
      return a.data();
    }

    pinocchio::Model model_;
    pinocchio::Data data_;
    Eigen::Index n_ = 0;
    Vec a1_, a2_, a3_, hv_, v2_, v3_, v4_, qs_;
  };
} // namespace

PYBIND11_MODULE(_rk4, m)
{
  m.doc() = "RK4 step and gravity of teleopnet.arm.Arm over libpinocchio_default (optional, see arm.py)";
  m.attr("PINOCCHIO_VERSION") = PINOCCHIO_VERSION;
  m.attr("EIGEN_VERSION") = std::to_string(EIGEN_WORLD_VERSION) + "."
                            + std::to_string(EIGEN_MAJOR_VERSION) + "."
                            + std::to_string(EIGEN_MINOR_VERSION);
  py::class_<Rk4>(m, "Rk4")
    .def(py::init<const std::string &>(), py::arg("archive"))
    .def_property_readonly("nq", &Rk4::nq)
    .def("step", &Rk4::step, py::arg("q"), py::arg("v"), py::arg("tau"), py::arg("dt"))
    .def("add_gravity", &Rk4::add_gravity, py::arg("u"), py::arg("q"));
}
