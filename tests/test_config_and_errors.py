"""Bad input gets a clear error that names what was wrong."""

import numpy as np
import pytest

from wbc import Gaussian, SoftConstraint
from wbc.config import load_config, solver_config
from wbc.errors import (
    ConfigError,
    CovarianceError,
    InputError,
    NonFiniteError,
    ShapeError,
    UnknownNameError,
    WbcError,
)
from wbc.solvers import make_solver


def test_gaussian_rejects_bad_shapes_nan_and_non_psd():
    with pytest.raises(ShapeError, match="mean"):
        Gaussian(np.zeros((2, 2)), np.eye(2))
    with pytest.raises(ShapeError, match=r"\(3, 3\)"):
        Gaussian(np.zeros(3), np.eye(2))
    with pytest.raises(NonFiniteError, match="NaN or inf"):
        Gaussian([0.0, np.nan], np.eye(2))
    with pytest.raises(NonFiniteError):
        Gaussian([0.0, 0.0], [[1.0, np.inf], [np.inf, 1.0]])
    with pytest.raises(CovarianceError, match="not symmetric"):
        Gaussian([0.0, 0.0], [[1.0, 0.5], [0.0, 1.0]])
    with pytest.raises(CovarianceError, match="not positive semi-definite"):
        Gaussian([0.0, 0.0], [[1.0, 2.0], [2.0, 1.0]])
    # PSD but singular is fine, and so are a diagonal and a scalar.
    Gaussian([0.0, 0.0], [[1.0, 1.0], [1.0, 1.0]])
    np.testing.assert_array_equal(Gaussian([0, 0], [1, 2]).cov, np.diag([1.0, 2.0]))
    np.testing.assert_array_equal(Gaussian([0, 0], 3).cov, 3 * np.eye(2))


def test_soft_constraint_checks_names_the_task():
    with pytest.raises(ShapeError, match="'ee'.*3 rows but b has 2"):
        SoftConstraint(np.ones((3, 4)), np.ones(2), np.eye(3), name="ee")
    with pytest.raises(CovarianceError, match="'ee'"):
        SoftConstraint(np.ones((2, 4)), np.ones(2), -np.eye(2), name="ee")
    with pytest.raises(NonFiniteError, match="'ee': b"):
        SoftConstraint(np.ones((2, 4)), [1.0, np.nan], np.eye(2), name="ee")
    assert SoftConstraint(np.ones((2, 4)), np.ones(2), 0.0).hard


def test_errors_are_builtin_subclasses_too():
    assert issubclass(ShapeError, ValueError) and issubclass(ShapeError, WbcError)
    assert issubclass(UnknownNameError, KeyError)


def test_mismatched_constraint_and_prior():
    prior = Gaussian(np.zeros(3), np.eye(3))
    c = SoftConstraint(np.ones((1, 4)), [1.0], [[1.0]], "wide")
    for name in ["bayes", "strict", "damped"]:
        with pytest.raises(ShapeError, match="'wide' has A with 4 columns but the prior is over 3"):
            make_solver(name).solve(prior, [c])
    with pytest.raises(InputError, match="SoftConstraint"):
        make_solver("bayes").solve(prior, [(np.ones((1, 3)), [1.0])])


def test_unknown_solver_and_option_list_valid_ones():
    with pytest.raises(UnknownNameError, match=r"valid: bayes, damped, hqp, (placo, )?qp, strict"):
        make_solver("newton")
    with pytest.raises(ConfigError, match="valid options: backend, cond_threshold, covariance, demand_threshold, kernel, max_iter, rcond, residual_rtol, tolerance"):
        make_solver("bayes", lamda=1.0)
    with pytest.raises(ConfigError, match="covariance must be one of"):
        make_solver("bayes", covariance="joint")
    with pytest.raises(ConfigError, match="lam must be a positive number"):
        make_solver("damped", lam=-1.0)
    with pytest.raises(ConfigError, match="weighting must be one of"):
        make_solver("strict", weighting="inertia")


def test_every_builtin_backend_takes_limits_and_one_that_does_not_says_so():
    from wbc.solvers import BUILTIN, limit_backends
    from wbc.solvers.bayes import BayesSolver

    assert sorted(limit_backends()) == sorted(BUILTIN)

    class NoLimits(BayesSolver):
        name = "no_limits"
        accepts_limits = False

        def solve(self, prior, constraints, **per_step):
            self._reject(per_step)
            return super().solve(prior, constraints)

    prior = Gaussian(np.zeros(2), np.eye(2))
    with pytest.raises(ConfigError, match=r"limits need a backend that accepts them \(wbc.solvers.limit_backends\(\)"):
        NoLimits().solve(prior, [], lb=-np.ones(2))


def test_config_file_selects_the_backend(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text('[solver]\nname = "damped"\nlam = 0.5\n')
    cfg = load_config(p)["solver"]
    assert cfg.name == "damped" and cfg.options == {"lam": 0.5}
    assert cfg.make().config["lam"] == 0.5


@pytest.mark.parametrize(
    "text, match",
    [
        ('[solver]\nname = "bayes"\nlam = 0.5\n', "unknown key 'lam' for solver 'bayes'"),
        ('[solver]\nname = "bayes"\ncovariance = 3\n', "covariance must be of type str"),
        ('[solver]\nname = "newton"\n', "unknown solver 'newton'; valid: bayes"),
        ('[solvers]\nname = "bayes"\n', "unknown section or key 'solvers'"),
        ('[solver]\nname = "damped"\nlam = "big"\n', "lam must be of type float"),
        ('[solver\nname = "x"', "not valid TOML"),
    ],
)
def test_config_file_errors_name_the_key(tmp_path, text, match):
    p = tmp_path / "c.toml"
    p.write_text(text)
    with pytest.raises(ConfigError, match=match):
        load_config(p)


def test_missing_config_file(tmp_path):
    with pytest.raises(ConfigError, match="does not exist"):
        load_config(tmp_path / "nope.toml")


def test_solver_config_accepts_ints_for_floats():
    assert solver_config({"name": "damped", "lam": 1}).options["lam"] == 1


def test_non_numeric_and_complex_arrays_are_refused_by_name():
    with pytest.raises(InputError, match="'ee': A must be an array of numbers"):
        SoftConstraint([["a", 1.0]], [1.0], [[1.0]], name="ee")
    with pytest.raises(InputError, match="must be real"):
        Gaussian(np.zeros(2) + 1j, np.eye(2))
    with pytest.raises(InputError, match="array of numbers"):
        SoftConstraint([[1.0, 2.0], [1.0]], [1.0, 2.0], np.eye(2))


def test_constraints_must_be_a_list_not_a_generator_or_a_single_task():
    prior = Gaussian(np.zeros(3), np.eye(3))
    c = SoftConstraint(np.eye(3)[:1], [1.0], 0.0, "x")
    for bad in [(x for x in [c]), c, None]:
        with pytest.raises(InputError, match="list or tuple"):
            make_solver("bayes").solve(prior, bad)


def test_a_constraint_does_not_alias_the_callers_arrays():
    A, b, cov = np.eye(2), np.ones(2), np.zeros((2, 2))
    c = SoftConstraint(A, b, cov, "alias")
    g = Gaussian(b, np.eye(2))
    b[:] = np.nan
    cov[:] = 1.0
    assert np.isfinite(c.b).all() and c.hard and not c.cov.any() and np.isfinite(g.mean).all()


def test_numpy_scalars_are_accepted_as_options():
    assert make_solver("damped", lam=np.float32(0.1)).config["lam"] == pytest.approx(0.1)
    assert make_solver("bayes", cond_threshold=np.int64(1000)).config["cond_threshold"] == 1000


def test_config_file_that_cannot_be_read(tmp_path):
    with pytest.raises(ConfigError, match="cannot be read"):
        load_config(tmp_path)
    p = tmp_path / "bin.toml"
    p.write_bytes(b"\xff\xfe[solver]")
    with pytest.raises(ConfigError, match="cannot be read"):
        load_config(p)


def test_register_refuses_to_replace_a_builtin_or_take_over_a_name(monkeypatch):
    from wbc import solvers

    monkeypatch.setattr(solvers, "SOLVERS", dict(solvers.SOLVERS))  # leave the registry as it was
    for name in solvers.BUILTIN:
        with pytest.raises(ConfigError, match=f"solver '{name}' is a built-in backend"):
            solvers.register(name, "my_pkg.solvers", "MySolver")
        assert solvers.SOLVERS[name] == solvers.BUILTIN[name]
    solvers.register("mine", "my_pkg.solvers", "MySolver")
    solvers.register("mine", "my_pkg.solvers", "MySolver")  # the same class again: a no-op
    with pytest.raises(ConfigError, match="already registered as my_pkg.solvers:MySolver"):
        solvers.register("mine", "other_pkg", "Other")
    with pytest.raises(ConfigError, match="absolute module path"):
        solvers.register("rel", ".bayes", "BayesSolver")
    with pytest.raises(ConfigError, match="three non-empty strings"):
        solvers.register("", "my_pkg", "X")


def test_limits_as_one_record_or_as_keywords():
    """``limits=Limits(...)`` and ``lb, ub, G, h`` give the same solve; both at once, or a wrong type, is refused."""
    from wbc import Limits
    from wbc.errors import InputError

    rng = np.random.default_rng(5)
    prior = Gaussian(rng.standard_normal(4), np.eye(4))
    c = SoftConstraint(rng.standard_normal((2, 4)), rng.standard_normal(2), 1e-2 * np.eye(2), "t")
    G, h = rng.standard_normal((1, 4)), np.array([0.1])
    for name in ("qp", "hqp"):
        solver = make_solver(name)
        a = solver.solve(prior, [c], lb=-0.2, ub=0.3, G=G, h=h)
        b = solver.solve(prior, [c], limits=Limits(np.full(4, -0.2), np.full(4, 0.3), G, h))
        np.testing.assert_array_equal(a.mean, b.mean)
        free = solver.solve(prior, [c]).mean
        assert Limits.checked(4, -0.2, 0.3, G, h).violation(free) > 1e-3  # the limits matter here
        with pytest.raises(InputError, match="not both"):
            solver.solve(prior, [c], lb=-0.2, limits=Limits(lb=np.full(4, -0.2)))
        with pytest.raises(InputError, match="limits must be a wbc.Limits"):
            solver.solve(prior, [c], limits=(-0.2, 0.3))


def test_config_file_sets_the_limits(tmp_path):
    from wbc.joint_limits import JointLimits

    p = tmp_path / "c.toml"
    p.write_text('[solver]\nname = "bayes"\n')
    assert load_config(p)["limits"] == "robot"  # the controller's default: the robot's own limits
    p.write_text('[limits]\non = false\n')
    assert load_config(p)["limits"] is None
    p.write_text('[limits]\nhorizon = 0.05\ntorque = false\nacceleration = 40\n')
    lim = load_config(p)["limits"]
    assert isinstance(lim, JointLimits) and lim.horizon == 0.05 and not lim.torque and lim.acceleration == 40
    assert lim.with_period(1e-3).dt == 1e-3 and lim.with_period(1e-3).horizon == 0.05


@pytest.mark.parametrize(
    "text, match",
    [
        ("[limits]\nhorizn = 0.05\n", "unknown key 'horizn'"),
        ('[limits]\ntorque = "yes"\n', "torque must be true or false"),
        ("[limits]\nhorizon = true\n", "horizon must be a number"),
        ("[limits]\nhorizon = -1.0\n", "horizon must be > 0"),
        ("limits = 3\n", r"\[limits\] must be a table"),
    ],
)
def test_bad_limits_in_a_config_file_are_named(tmp_path, text, match):
    p = tmp_path / "c.toml"
    p.write_text(text)
    with pytest.raises(ConfigError, match=match):
        load_config(p)


def test_config_file_sets_the_contact_formulation(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text('[solver]\nname = "qp"\n')
    assert load_config(p)["contacts"] == {}
    p.write_text('[solver]\nname = "qp"\n[contacts]\nformulation = "joint"\nforce_std = 500\ntorque_std = 31.6\n')
    kw = load_config(p)["contacts"]
    assert kw == {"contact_formulation": "joint", "force_std": 500, "torque_std": 31.6}
    import robots
    from robots.presets import icub_standing_configuration
    from tasks import PosturePrior
    from wbc.contacts import SurfaceContact
    from wbc.controller import WholeBodyController

    robot = robots.load("icub", floating_base=True)
    q = icub_standing_configuration(robot)
    feet = [SurfaceContact(f, mu=1.0, length=0.16, width=0.072) for f in ("l_sole", "r_sole")]
    ctl = WholeBodyController(robot, PosturePrior(q), [], load_config(p)["solver"].make(), contacts=feet, dt=1e-3, **kw)
    assert ctl.contact_formulation == "joint"
    # the torque cost trades a small downward CoM acceleration for smaller torques (as placo's: 2e-5 of m g)
    assert sum(ctl.step(q, np.zeros(robot.nv), 0.0).normal_forces.values()) == pytest.approx(robot.total_mass * 9.81,
                                                                                              rel=1e-4)


@pytest.mark.parametrize(
    "text, match",
    [
        ('[contacts]\nformulaton = "joint"\n', "unknown key 'formulaton'"),
        ('[contacts]\nformulation = "one_qp"\n', "'two_stage' or 'joint'"),
        ("[contacts]\nforce_std = -1\n", "force_std must be positive"),
        ('[contacts]\ntorque_std = "big"\n', "torque_std must be a number"),
    ],
)
def test_bad_contacts_in_a_config_file_are_named(tmp_path, text, match):
    p = tmp_path / "c.toml"
    p.write_text(text)
    with pytest.raises(ConfigError, match=match):
        load_config(p)
