// BiTRRT for Python: a small pybind11 binding to OMPL's C++ BiTRRT (Debian libompl-dev, OMPL 1.5).
//
// The ompl 2.0.1 wheel has no BiTRRT binding (ompl/ompl#1442), so this module wraps the C++ planner for a
// real-vector joint space with a Python state-validity callback. Planning is reproducible for a given seed:
// the sampler's RNG is seeded locally, nearest neighbours are a linear scan, and the termination condition
// counts iterations (the wall-clock limit only guards against runaway calls).
#include <pybind11/functional.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <ompl/base/PlannerTerminationCondition.h>
#include <ompl/base/ProblemDefinition.h>
#include <ompl/base/SpaceInformation.h>
#include <ompl/base/spaces/RealVectorStateSpace.h>
#include <ompl/datastructures/NearestNeighborsLinear.h>
#include <ompl/geometric/PathGeometric.h>
#include <ompl/geometric/planners/rrt/BiTRRT.h>
#include <ompl/util/Console.h>

#include <chrono>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

namespace py = pybind11;
namespace ob = ompl::base;
namespace og = ompl::geometric;

namespace {

class SeededSampler : public ob::RealVectorStateSampler {
public:
    SeededSampler(const ob::StateSpace *space, std::uint_fast32_t seed) : ob::RealVectorStateSampler(space) {
        rng_.setLocalSeed(seed);
    }
};

// BiTRRT tries to connect its trees only when they are within connectionRange_, which OMPL sets to ten
// motion-checking segments; a fine checking resolution then makes that range tiny. This subclass lets the
// caller set it (MoveIt's defaults for a UR arm give about 1.5 rad). Everything else is OMPL's BiTRRT.
class BiTRRTWithRange : public og::BiTRRT {
public:
    BiTRRTWithRange(const ob::SpaceInformationPtr &si, double connection_range)
        : og::BiTRRT(si), connection_range_(connection_range) {}
    void setup() override {
        og::BiTRRT::setup();
        if (connection_range_ > 0) connectionRange_ = connection_range_;
    }

private:
    double connection_range_;
};

std::vector<double> to_vector(const ob::State *state, unsigned int dim) {
    const auto *values = state->as<ob::RealVectorStateSpace::StateType>()->values;
    return std::vector<double>(values, values + dim);
}

py::dict plan(const std::vector<double> &lower, const std::vector<double> &upper, const std::vector<double> &start,
              const std::vector<double> &goal, const std::function<bool(const std::vector<double> &)> &is_valid,
              unsigned int max_iterations, double timeout, double range, double resolution, unsigned int seed,
              double connection_range) {
    const auto dim = static_cast<unsigned int>(lower.size());
    if (dim == 0 || upper.size() != dim || start.size() != dim || goal.size() != dim)
        throw std::invalid_argument("expected lower, upper, start and goal of one non-zero length, got " +
                                    std::to_string(lower.size()) + ", " + std::to_string(upper.size()) + ", " +
                                    std::to_string(start.size()) + ", " + std::to_string(goal.size()));
    auto space = std::make_shared<ob::RealVectorStateSpace>(dim);
    ob::RealVectorBounds bounds(dim);
    for (unsigned int i = 0; i < dim; ++i) {
        if (!(lower[i] < upper[i]))
            throw std::invalid_argument("expected lower < upper on axis " + std::to_string(i));
        bounds.setLow(i, lower[i]);
        bounds.setHigh(i, upper[i]);
    }
    space->setBounds(bounds);
    space->setStateSamplerAllocator(
        [seed](const ob::StateSpace *s) { return std::make_shared<SeededSampler>(s, seed); });

    auto si = std::make_shared<ob::SpaceInformation>(space);
    std::unique_ptr<py::error_already_set> callback_error;
    si->setStateValidityChecker([&](const ob::State *state) {
        if (callback_error) return false;
        try {
            return is_valid(to_vector(state, dim));
        } catch (py::error_already_set &e) {
            callback_error = std::make_unique<py::error_already_set>(std::move(e));
            return false;
        }
    });
    si->setStateValidityCheckingResolution(resolution);
    si->setup();

    ob::ScopedState<> s(space), g(space);
    for (unsigned int i = 0; i < dim; ++i) {
        s[i] = start[i];
        g[i] = goal[i];
    }
    auto pdef = std::make_shared<ob::ProblemDefinition>(si);
    pdef->setStartAndGoalStates(s, g);

    auto planner = std::make_shared<BiTRRTWithRange>(si, connection_range);
    planner->setNearestNeighbors<ompl::NearestNeighborsLinear>();
    if (range > 0) planner->setRange(range);
    planner->setProblemDefinition(pdef);  // solve() runs setup() once

    unsigned int iterations = 0;
    const auto t0 = std::chrono::steady_clock::now();
    const auto deadline = t0 + std::chrono::duration<double>(timeout);
    ob::PlannerTerminationCondition ptc([&] {
        return ++iterations > max_iterations || std::chrono::steady_clock::now() > deadline ||
               static_cast<bool>(callback_error);
    });
    const ob::PlannerStatus status = planner->solve(ptc);
    const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if (callback_error) throw *callback_error;

    py::dict out;
    const bool exact = status == ob::PlannerStatus::EXACT_SOLUTION;
    std::vector<std::vector<double>> path;
    if (exact) {
        auto *geo = pdef->getSolutionPath()->as<og::PathGeometric>();
        for (const ob::State *state : geo->getStates()) path.push_back(to_vector(state, dim));
    }
    out["solved"] = exact;
    out["status"] = status.asString();
    out["path"] = path;
    out["iterations"] = iterations - 1;
    out["seconds"] = seconds;
    return out;
}

}  // namespace

PYBIND11_MODULE(_bitrrt, m) {
    m.doc() = "OMPL 1.5 BiTRRT for a real-vector space with a Python validity callback";
    ompl::msg::setLogLevel(ompl::msg::LOG_WARN);
    m.def("plan", &plan, py::arg("lower"), py::arg("upper"), py::arg("start"), py::arg("goal"), py::arg("is_valid"),
          py::arg("max_iterations") = 20000, py::arg("timeout") = 5.0, py::arg("range") = 0.0,
          py::arg("resolution") = 0.01, py::arg("seed") = 0, py::arg("connection_range") = 0.0,
          "Plan start -> goal; returns {solved, status, path, iterations, seconds}. A path exists only when solved "
          "(an exact solution); iterations bound the search so that a seed gives the same answer. range and "
          "connection_range <= 0 keep OMPL's defaults.");
}
