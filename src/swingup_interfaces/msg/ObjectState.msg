# State of the pinched bar and the pivot, published by the simulator once per control step.
# Angles follow the paper: phi from the upward vertical, positive about the world +y axis
# (the arm moves in the world x-z plane), phi = theta + psi.

uint8 STICK=0    # no relative rotation: the jaws hold the bar (Karnopp stick band)
uint8 SLIP=1     # the bar rotates in the jaws; kinetic torsional friction acts
uint8 CLAMPED=2  # stuck with at least Algorithm 1's clamp force |tau_t|/gamma

std_msgs/Header header        # stamp: sim time of this state; frame_id: world
uint64 step                   # control step since the last reset; a command answers it
uint32 episode                # reset counter: commands for an older episode are ignored
float64 theta                 # rad, bar angle relative to the gripper axis, (-pi, pi]
float64 theta_dot             # rad/s
float64 phi                   # rad, absolute bar angle from the upward vertical, (-pi, pi]
float64 phi_dot               # rad/s
float64 psi                   # rad, gripper pitch from the upward vertical
float64 theta_goal            # rad, goal angle of the current episode (NaN if none)
float64 energy                # J, eq. (12), zero hanging straight down
float64 energy_goal           # J, E_d = E(theta_goal + psi, 0) (NaN if no goal)
uint8 contact                 # STICK, SLIP or CLAMPED
float64 friction_torque       # N m, total of both jaws on the bar
float64 holding_torque        # N m, |tau_t|: the torque the jaws must cancel to hold (eq. 6)
float64 normal_force          # N, actual per jaw (each of the two jaws presses this much):
                              # the gripper's output after its delay, lag and rate limit
float64 normal_force_command  # N, commanded per jaw (the last command, clipped to the range)
float64 pivot_position        # m, horizontal pivot position (world x)
float64 pivot_velocity        # m/s, horizontal
float64 pivot_acceleration    # m/s^2, horizontal, realised by the arm
float64 pivot_reaction        # N, force the grip transmits to the bar (eq. 10)
bool linear_slip              # the grip could not hold the bar against the pivot reaction
uint32 linear_slip_count      # control steps with linear_slip since the reset
bool safe_stop                # the simulator's safe state: commands lost, bar clamped, arm braked
