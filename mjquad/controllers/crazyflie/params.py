"""The Crazyflie firmware's constants, release 2025.12.1 (the NanoBench flights' firmware), each beside the
file of github.com/bitcraze/crazyflie-firmware it comes from (paths relative to the repository's root).

Read for this module (the release's sources as found in the public repository; where the repository's
history holds several versions of a file, the one the flights agree with, as measured in the notes):

- ``src/platform/interface/platform_defaults_cf2.h``: the PID gains, limits and thrust base of the cf2
  platform (the Crazyflie 2.x), the battery-compensation polynomials per propeller type and CF_MASS;
- ``src/platform/interface/platform_defaults.h``: the filter defaults (D-term and attitude low-pass filters);
- ``src/modules/interface/stabilizer_types.h``: the loop rates;
- ``src/utils/interface/pid.h``: the PID object's default integral and output limits;
- ``src/modules/src/controller/position_controller_pid.c``: velocity and angle limits, their overheads, the
  thrust scale;
- ``src/modules/src/controller/controller_mellinger.c``: the Mellinger gains and its force-to-PWM scale
  ``massThrust`` = 132000 (the version with that scale: the Mellinger flights hover 0.11 m below their
  setpoint, which that scale with CF_MASS = 0.029 kg explains and the later UINT16_MAX / (4 THRUST_MAX)
  scale does not);
- ``src/modules/src/stabilizer.c``: the battery voltage's low-pass filter;
- ``src/drivers/src/motors.c``: the battery compensation (motor voltage from the cubic fit, divided by the
  supply voltage);
- ``src/modules/src/power_distribution_quadrotor.c``: the idle thrust.

Units are the firmware's: degrees and degrees per second for angles and rates, its "PWM" thrust units
(0..65535) for thrust and the int16 range for the roll, pitch and yaw outputs.
"""
from __future__ import annotations

from dataclasses import dataclass, field

#: Integral limit of a PID that sets none (src/utils/interface/pid.h: DEFAULT_PID_INTEGRATION_LIMIT).
DEFAULT_PID_INTEGRATION_LIMIT = 5000.0
UINT16_MAX = 65535.0
INT16_MAX = 32767.0
#: m/s^2 (src/modules/interface/physicalConstants.h: GRAVITY_MAGNITUDE)
GRAVITY_MAGNITUDE = 9.81

#: Loop rates, Hz (src/modules/interface/stabilizer_types.h: RATE_MAIN_LOOP, ATTITUDE_RATE, POSITION_RATE)
MAIN_RATE = 1000
ATTITUDE_RATE = 500
POSITION_RATE = 100


@dataclass(frozen=True)
class PidGains:
    """One firmware PID (src/utils/src/pid.c): gains, integral limit (0: none), output limit (0: none), and
    the D-term low-pass filter's cutoff in Hz (None: off)."""
    kp: float
    ki: float
    kd: float
    kff: float = 0.0
    i_limit: float = DEFAULT_PID_INTEGRATION_LIMIT
    output_limit: float = 0.0
    d_filter_cutoff: float | None = None


# position_controller_pid.c: rLimit = pLimit = PID_VEL_ROLL_MAX = PID_VEL_PITCH_MAX (platform_defaults_cf2.h),
# rpLimitOverhead = velMaxOverhead = 1.10, x/y/zVelMax = PID_POS_VEL_X/Y/Z_MAX = 1 m/s, thrustScale = 1000
_ANGLE_LIMIT = 20.0
_OVERHEAD = 1.10
_VEL_MAX = 1.0
_THRUST_SCALE = 1000.0
# platform_defaults.h: PID_POS_XY_FILT_CUTOFF = PID_POS_Z_FILT_CUTOFF = PID_VEL_XY_FILT_CUTOFF =
# PID_VEL_Z_FILT_CUTOFF = 20 Hz, all enabled (PID_*_FILT_ENABLE true); they filter the D term only
# (CONFIG_CONTROLLER_PID_FILTER_ALL is off by default), and every position and velocity kd is 0.
_POS_VEL_FILTER = 20.0


@dataclass(frozen=True)
class CfPidParams:
    """The cascaded PID controller (controller_pid.c with position_controller_pid.c and
    attitude_pid_controller.c) with the cf2 platform's defaults (platform_defaults_cf2.h unless noted).

    Position (m -> m/s, 100 Hz) and velocity (m/s -> deg of roll/pitch, or thrust / thrust_scale, 100 Hz);
    attitude (deg -> deg/s, 500 Hz) and rate (deg/s -> int16 output, 500 Hz). Output limits are the ones
    position_controller_pid.c sets before each update: the position PIDs' xVelMax * 1.1 (z: max(zVelMax,
    0.5) * 1.1), vx/vy: pLimit/rLimit * 1.1, vz: UINT16_MAX / 2 / thrust_scale.
    """
    roll_rate: PidGains = PidGains(250.0, 500.0, 2.5, i_limit=33.3)        # PID_ROLL_RATE_*
    pitch_rate: PidGains = PidGains(250.0, 500.0, 2.5, i_limit=33.3)       # PID_PITCH_RATE_*
    yaw_rate: PidGains = PidGains(120.0, 16.7, 0.0, i_limit=166.7)         # PID_YAW_RATE_*
    roll: PidGains = PidGains(6.0, 3.0, 0.0, i_limit=20.0)                 # PID_ROLL_*
    pitch: PidGains = PidGains(6.0, 3.0, 0.0, i_limit=20.0)                # PID_PITCH_*
    yaw: PidGains = PidGains(6.0, 1.0, 0.35, i_limit=360.0)                # PID_YAW_*
    vx: PidGains = PidGains(25.0, 1.0, 0.0, output_limit=_ANGLE_LIMIT * _OVERHEAD,
                            d_filter_cutoff=_POS_VEL_FILTER)                # PID_VEL_X_*
    vy: PidGains = PidGains(25.0, 1.0, 0.0, output_limit=_ANGLE_LIMIT * _OVERHEAD,
                            d_filter_cutoff=_POS_VEL_FILTER)                # PID_VEL_Y_*
    vz: PidGains = PidGains(25.0, 15.0, 0.0, output_limit=UINT16_MAX / 2 / _THRUST_SCALE,
                            d_filter_cutoff=_POS_VEL_FILTER)                # PID_VEL_Z_*
    x: PidGains = PidGains(2.0, 0.0, 0.0, output_limit=_VEL_MAX * _OVERHEAD,
                           d_filter_cutoff=_POS_VEL_FILTER)                 # PID_POS_X_*
    y: PidGains = PidGains(2.0, 0.0, 0.0, output_limit=_VEL_MAX * _OVERHEAD,
                           d_filter_cutoff=_POS_VEL_FILTER)                 # PID_POS_Y_*
    z: PidGains = PidGains(2.0, 0.5, 0.0, output_limit=max(_VEL_MAX, 0.5) * _OVERHEAD,
                           d_filter_cutoff=_POS_VEL_FILTER)                 # PID_POS_Z_*
    #: deg, the roll and pitch the velocity loop may ask for (PID_VEL_ROLL_MAX, PID_VEL_PITCH_MAX)
    roll_limit: float = _ANGLE_LIMIT
    pitch_limit: float = _ANGLE_LIMIT
    #: thrust units (PID_VEL_THRUST_BASE, PID_VEL_THRUST_MIN); thrust = vz output * thrust_scale + base
    thrust_base: float = 36000.0
    thrust_min: float = 20000.0
    thrust_scale: float = _THRUST_SCALE                                    # position_controller_pid.c
    #: attitude and rate low-pass filters (platform_defaults.h: ATTITUDE_LPF_ENABLE and
    #: ATTITUDE_RATE_LPF_ENABLE false; cutoffs ATTITUDE_LPF_CUTOFF_FREQ 15 Hz, *_RATE_LPF_CUTOFF_FREQ 30 Hz)
    attitude_filter: float | None = None
    rate_filter: float | None = None
    #: deg; 0 lets a yaw-rate setpoint move the yaw setpoint without bound (platform_defaults.h YAW_MAX_DELTA)
    yaw_max_delta: float = 0.0


@dataclass(frozen=True)
class MellingerParams:
    """The Mellinger controller (controller_mellinger.c's defaults). Position gains in N/m, N/(m/s),
    N/(m s); attitude gains in thrust units; mass in kg (CF_MASS, platform_defaults_cf2.h)."""
    mass: float = 0.029
    mass_thrust: float = 132000.0          # thrust units per N ("massThrust")
    kp_xy: float = 0.4
    kd_xy: float = 0.2
    ki_xy: float = 0.05
    i_range_xy: float = 2.0
    kp_z: float = 1.25
    kd_z: float = 0.4
    ki_z: float = 0.05
    i_range_z: float = 0.4
    kR_xy: float = 70000.0
    kw_xy: float = 20000.0
    ki_m_xy: float = 0.0
    i_range_m_xy: float = 1.0
    kR_z: float = 60000.0
    kw_z: float = 12000.0
    ki_m_z: float = 500.0
    i_range_m_z: float = 1500.0
    kd_omega_rp: float = 200.0
    #: the moments' clamp before the int16 outputs
    moment_limit: float = 32000.0


#: Motor voltage (V) -> thrust (N) per motor, c0 + c1 V + c2 V^2 + c3 V^3, and the thrust range (N) the
#: battery compensation maps: (c0, c1, c2, c3, THRUST_MIN, THRUST_MAX) per propeller type
#: (platform_defaults_cf2.h of 2025.12.1 under CONFIG_ENABLE_THRUST_BAT_COMPENSATED: "cf21plus" is
#: CONFIG_CRAZYFLIE_21_PLUS, the default 2.1+ propellers; "thrust-upgrade" CONFIG_CRAZYFLIE_THRUST_UPGRADE_KIT;
#: "legacy" CONFIG_CRAZYFLIE_LEGACY_PROPELLERS). There THRUST_MAX is 0.12 N (0.18 N with the upgrade kit) and
#: THRUST_MIN 0.0128 N, beside a comment citing PR 1526 and Bitcraze's blog post "Keeping thrust consistent as
#: the battery drains" (2025-10); the header before it had 0.1125 N and 0.02 N (0.1625 N and 0.03 N, and other
#: coefficients, for the upgrade kit). The "-before-1526" entries are that earlier table
#: (CONFIG_THRUST_BAT_COMPENSATION_TYPE 1, 2, else legacy): 34 of the 38 NanoBench PID flights' logged PWM
#: agree with 0.12 N, four with 0.1125 N (docs/guide/crazyflie_firmware.md, "The power path against the logs").
PROPELLERS = {
    "cf21plus": (-0.02476537915958403, 0.06523793527519485, -0.026792504967750107, 0.006776789303971145,
                 0.012817578393224994, 0.12),
    "thrust-upgrade": (0.006728127583707208, 0.01011557616217668, 0.010263198062061085, 0.0028358638322392503,
                       0.01922636758983749, 0.18),
    "legacy": (-0.014830744918356092, 0.04724465241828281, -0.01847364358025878, 0.005960923942142,
               0.012817578393224994, 0.12),
    "cf21plus-before-1526": (-0.02476537915958403, 0.06523793527519485, -0.026792504967750107,
                             0.006776789303971145, 0.02, 0.1125),
    "thrust-upgrade-before-1526": (-0.03978221591250353, 0.10979738851226176, -0.05545304285403245,
                                   0.016215002062640885, 0.03, 0.1625),
    "legacy-before-1526": (-0.014830744918356092, 0.04724465241828281, -0.01847364358025878, 0.005960923942142,
                           0.02, 0.1125),
}


@dataclass(frozen=True)
class PowerParams:
    """Power distribution and battery compensation.

    propellers: a key of :data:`PROPELLERS` ("cf21plus" by default: on 34 of the 38 NanoBench PID flights
    the thrust the firmware's own motor model gives for the logged PWM at the filtered logged voltage is the
    logged thrust command times THRUST_MAX / 65535 with THRUST_MAX = 0.1200 N to 0.05 % in each flight's
    median; the four others agree with "cf21plus-before-1526", 0.1125 N, to 0.1 %).  battery_compensation:
    CONFIG_ENABLE_THRUST_BAT_COMPENSATED (on by default on the supported
    platforms: the firmware's docs, "Battery Compensation").  supply_filter: the per-tick gain b of the
    supply voltage's low-pass filter at the 1 kHz main loop, and its start value supply_start in V
    (stabilizer.c batteryCompensation: b = 0.01, 4.2 V).  min_supply: V below which the compensation gives
    0 (motors.c).  idle_thrust: the lowest PWM of a running motor (power_distribution_quadrotor.c:
    DEFAULT_IDLE_THRUST 0 without CONFIG_MOTORS_DEFAULT_IDLE_THRUST).
    """
    propellers: str = "cf21plus"
    battery_compensation: bool = True
    supply_filter: float = 0.01
    supply_start: float = 4.2
    min_supply: float = 2.0
    idle_thrust: float = 0.0
    coefficients: tuple = field(init=False, repr=False)

    def __post_init__(self):
        from mjquad.errors import InputError
        if self.propellers not in PROPELLERS:
            raise InputError(f"unknown Crazyflie propeller type {self.propellers!r}; expected one of "
                             f"{', '.join(PROPELLERS)}")
        object.__setattr__(self, "coefficients", PROPELLERS[self.propellers])

    @property
    def thrust_min(self) -> float:
        return self.coefficients[4]

    @property
    def thrust_max(self) -> float:
        return self.coefficients[5]
