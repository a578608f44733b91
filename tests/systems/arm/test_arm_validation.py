"""Bad parameters of the arm systems and the resolvers raise errors naming them (issue #12 item 3)."""

import numpy as np
import pytest

from powerassist.diagrams.arm_batch import simulate_settling
from powerassist.diagrams.arm_closed_loop import make_arm_diagram, settling, simulate_arms
from powerassist.systems.arm.arm_controllers import OperationalSpacePdController
from powerassist.systems.arm.arm_kinematics import NEAR_SINGULAR_SIN_TOL
from powerassist.systems.arm.biarticular_transmission import BiarticularTransmission
from powerassist.systems.arm.muscle_model import MuscleModel
from powerassist.systems.arm.two_link_arm_plant import TwoLinkArmPlant
from powerassist.systems.redundancy import resolution as rr

UNIT = rr.MuscleLimits.symmetric()


@pytest.mark.parametrize("tau_max", [0.0, -0.5, np.nan, np.inf], ids=["0", "neg", "nan", "inf"])
def test_make_arm_diagram_refuses_a_bad_actuator_limit(tau_max):
    with pytest.raises(ValueError, match=r"tau_max \[Nm\].*must be"):
        make_arm_diagram("infinity_norm", limit_mode="loop", tau_max=tau_max)


def test_tau_max_per_arm_must_match_the_ensemble():
    with pytest.raises(ValueError, match=r"one number or one per arm \(3\); got 2"):
        OperationalSpacePdController("two_norm", tau_max=[0.5, 0.6], num_arms=3)


@pytest.mark.parametrize("n", [2.5, 0, -1, True, "2"], ids=["2.5", "0", "-1", "True", "str"])
@pytest.mark.parametrize(
    "make",
    [
        lambda n: make_arm_diagram("pdc", n),
        lambda n: TwoLinkArmPlant(num_arms=n),
        lambda n: BiarticularTransmission(n),
        lambda n: MuscleModel(UNIT, n),
        lambda n: OperationalSpacePdController("two_norm", num_arms=n),
    ],
    ids=["diagram", "plant", "transmission", "muscles", "controller"],
)
def test_num_arms_must_be_a_positive_integer(make, n):
    with pytest.raises(ValueError, match=r"num_arms must be an integer >= 1; got"):
        make(n)


def test_plant_and_diagram_must_agree_on_the_ensemble():
    with pytest.raises(ValueError, match=r"plant holds 2 arm\(s\), the diagram num_arms = 3"):
        make_arm_diagram("nlpdc", 3, plant=TwoLinkArmPlant(num_arms=2))


@pytest.mark.parametrize("bad", [{"gains": (39.5, -1.0)}, {"gains": (np.nan, 8.9)}])
def test_controller_gains_are_checked(bad):
    with pytest.raises(ValueError, match=r"gains \(P \[1/s\^2\], D \[1/s\]\) must be"):
        make_arm_diagram("nlpdc", **bad)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"t_final": -1.0}, r"t_final \[s\] must be > 0"),
        ({"t_final": np.nan}, r"t_final \[s\] must be finite"),
        ({"accuracy": 0.0}, r"accuracy must be > 0"),
    ],
)
def test_simulate_arms_checks_before_drake(kwargs, match):
    # Drake would raise SystemExit on a negative duration (CONVENTIONS pitfalls)
    args = {"t_final": 1.0, **kwargs}
    with pytest.raises(ValueError, match=match):
        simulate_arms(make_arm_diagram("nlpdc"), np.radians([0, 30.0]), [1.5, 0.6], **args)


def test_settling_checks_its_band():
    run = simulate_arms(make_arm_diagram("nlpdc"), np.radians([0, 30.0]), [1.5, 0.6], 0.01)
    with pytest.raises(ValueError, match=r"settling: \(dist \[m\], band, dt \[s\]\) must be > 0"):
        settling(run, 0.0)


def test_simulate_settling_checks_its_arguments():
    q0 = np.radians([0.0, 20.0])
    with pytest.raises(ValueError, match=r"\(t_final \[s\], dist \[m\], .* must be > 0"):
        simulate_settling("pdc", q0, [1.5, 0.6], -1.0, 0.01)  # t_final
    with pytest.raises(ValueError, match=r"\(t_final \[s\], dist \[m\], .* must be finite"):
        simulate_settling("pdc", q0, [1.5, 0.6], 1.0, np.nan)


@pytest.mark.parametrize("scale", [1e80, 1e-85, 1e300, 1e-300])
def test_two_norm_and_infinity_norm_scale_free_limits(scale):
    # tau^4 overflowed above ~1e77 Nm and underflowed below ~1e-82 Nm (NaN)
    T = np.array([[0.7, -1.9], [1.0, 1.0]])
    w = np.array([1.0, 2.0, 1.5])
    np.testing.assert_allclose(rr.two_norm_torques(T, w * scale), rr.two_norm_torques(T, w))
    np.testing.assert_allclose(
        rr.infinity_norm_torques(T, w * scale), rr.infinity_norm_torques(T, w)
    )


@pytest.mark.parametrize("method", rr.METHODS)
def test_huge_joint_angles_are_refused(method):
    # max_force returned inf/NaN at theta1 = 1e300 (theta1 + theta2 lost theta2)
    with pytest.raises(ValueError, match=r"joint_position .* must lie in \[-1e\+06, 1e\+06\] rad"):
        rr.max_force(method, 0.3, [1e300, 0.5], UNIT)


def test_pdc_refuses_near_singular_configurations():
    # issue #12: at theta2 = 2e-9 rad PDC gave ~1e9 N where the exact methods give ~3.4 N
    q = [0.0, 2e-9]
    with pytest.raises(
        ValueError, match=r"PDC: singular arm configuration .* < 0.001; PDC's force"
    ):
        rr.max_force("pdc", 0.3, q, UNIT)
    exact = [rr.max_force(m, 0.3, q, UNIT).magnitude for m in ("nlpdc", "infinity_norm", "lp")]
    np.testing.assert_allclose(exact, exact[0], rtol=1e-6)
    # just above the threshold PDC answers (and is far off, which the threshold documents)
    q_ok = [0.0, 1.01 * NEAR_SINGULAR_SIN_TOL]
    ratio = (
        rr.max_force("pdc", 0.3, q_ok, UNIT).magnitude
        / rr.max_force("nlpdc", 0.3, q_ok, UNIT).magnitude
    )
    assert np.isfinite(ratio)


def test_nonredundant_parts_check_their_parameters():
    from powerassist.systems.arm.nonredundant_arm import (
        TipForceDisturbance,
        cubic_path,
        saturate,
    )

    with pytest.raises(
        ValueError, match=r"saturate: tau_max \(two actuator limits\) \[Nm\] must be > 0"
    ):
        saturate([1.0, 1.0], "mono-bi", (1.0, -1.0))
    with pytest.raises(ValueError, match=r"cubic_path: tf \[s\] must be > 0"):
        cubic_path(1.0, 1.0, 1.8, 0.0)
    with pytest.raises(ValueError, match=r"t_on 3.5 s must be <= t_off 3.0 s"):
        TipForceDisturbance([0.0, 3.5], 3.5, 3.0, (1.0, 1.0))
